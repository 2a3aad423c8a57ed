# One image for every etcnet role: router, supervisor, agent.
FROM python:3.11-slim
WORKDIR /etcnet
COPY pyproject.toml README.md ./
COPY protocol ./protocol
COPY agent ./agent
COPY supervisor ./supervisor
COPY scenarios ./scenarios
RUN python -m venv /venv && /venv/bin/pip install --no-cache-dir -e .
ENV PATH=/venv/bin:$PATH PYTHONUNBUFFERED=1
ENTRYPOINT []
