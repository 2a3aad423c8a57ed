# One image for every etcnet role: router, supervisor, agent.
# BASE: the official image where a registry is reachable; elsewhere a local one with Python 3.11
# and python3-venv (docker/local-base.sh builds it from Debian's packages).
ARG BASE=python:3.11-slim
FROM ${BASE}
WORKDIR /etcnet
# dependencies first, in a layer of their own: a change of the sources does not reinstall them
# (the install is editable, so the sources copied below are what runs)
COPY pyproject.toml ./
# (empty packages, named from pyproject.toml's find.include so that the list is written once)
RUN touch README.md && python -c "import os, tomllib; [os.makedirs(p) or open(p + '/__init__.py', 'w') \
    for p in (i.rstrip('*') for i in tomllib.load(open('pyproject.toml', 'rb'))['tool']['setuptools']['packages']['find']['include'])]" \
 && python -m venv /venv && /venv/bin/pip install --no-cache-dir -q -e .
COPY README.md ./
COPY protocol ./protocol
COPY transport ./transport
COPY agent ./agent
COPY supervisor ./supervisor
COPY etcnet ./etcnet
COPY scenarios ./scenarios
# a non-root user; /runs and /checkpoints are its own, so named volumes mounted there are too
RUN useradd --create-home --uid 10001 etcnet && mkdir /runs /checkpoints \
 && chown etcnet:etcnet /runs /checkpoints
USER etcnet
ENV PATH=/venv/bin:$PATH PYTHONUNBUFFERED=1
ENTRYPOINT []
