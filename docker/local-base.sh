#!/usr/bin/env bash
# Build a local base image for the etcnet Dockerfile where no image registry is reachable:
# Debian bookworm from debootstrap (root, about a minute), Python 3.11 from Debian's packages,
# this host's CA bundle and pip index (docker/base.Dockerfile). Does nothing when TAG exists,
# so the image is built once per machine and reused.
#
#   docker/local-base.sh [TAG]        (default etcnet-base:bookworm)
#   docker compose build --build-arg BASE=etcnet-base:bookworm   (or BASE=... in the environment)
set -euo pipefail
tag=${1:-etcnet-base:bookworm}
here=$(cd "$(dirname "$0")" && pwd)
if docker image inspect "$tag" >/dev/null 2>&1; then
  echo "local-base: $tag exists"
  exit 0
fi
# Debian's mirror as this host's apt knows it (deb822 sources or sources.list)
mirror=$(sed -n 's/^URIs: *\([^ ]*\).*/\1/p' /etc/apt/sources.list.d/debian.sources 2>/dev/null | head -n1)
[ -n "$mirror" ] || mirror=$(awk '$1 == "deb" && $2 ~ /^http/ {print $2; exit}' /etc/apt/sources.list 2>/dev/null)
[ -n "$mirror" ] || mirror=http://deb.debian.org/debian
# pip's index as this host's pip uses it (a file:// index of the host is of no use in a build)
index=${PIP_INDEX_URL:-$(python3 -m pip config get global.index-url 2>/dev/null || true)}
case "$index" in http://*|https://*) ;; *) index=https://pypi.org/simple ;; esac
ca=${SSL_CERT_FILE:-/etc/ssl/certs/ca-certificates.crt}
work=$(mktemp -d)
rootfs=etcnet-rootfs:$$
trap 'rm -rf "$work"; docker rmi "$rootfs" >/dev/null 2>&1 || true' EXIT
echo "local-base: debootstrap bookworm from $mirror"
debootstrap --variant=minbase bookworm "$work/rootfs" "$mirror" >"$work/debootstrap.log" 2>&1 \
  || { tail -n 20 "$work/debootstrap.log" >&2; exit 1; }
tar -C "$work/rootfs" -c . | docker import - "$rootfs" >/dev/null
rm -rf "$work/rootfs"
cp "$ca" "$work/host-ca.crt"
docker build -q -t "$tag" --build-arg ROOTFS="$rootfs" --build-arg PIP_INDEX_URL="$index" \
  -f "$here/base.Dockerfile" "$work"
echo "local-base: built $tag"
