# The local base for the etcnet Dockerfile where no image registry is reachable (CI): Debian
# bookworm imported from debootstrap (ROOTFS), Python 3.11 from Debian's packages, and the
# CA bundle and pip index of the host that builds it, so pip inside later builds reaches the
# package registry as the host does. Built by docker/local-base.sh; the context is a temporary
# folder holding host-ca.crt.
ARG ROOTFS=etcnet-rootfs:bookworm
FROM ${ROOTFS}
ARG PIP_INDEX_URL=https://pypi.org/simple
COPY host-ca.crt /usr/local/share/ca-certificates/host-ca.crt
RUN apt-get update -q \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
    python3 python3-venv python-is-python3 ca-certificates \
 && update-ca-certificates \
 && rm -rf /var/lib/apt/lists/*
ENV PIP_INDEX_URL=${PIP_INDEX_URL} PIP_CERT=/etc/ssl/certs/ca-certificates.crt \
    SSL_CERT_FILE=/etc/ssl/certs/ca-certificates.crt PIP_DISABLE_PIP_VERSION_CHECK=1
CMD ["python3"]
