"""The supervisor's Zenoh session: an embedded router by default."""

from __future__ import annotations

import socket

from transport.config import make_config  # noqa: F401 - the supervisor's name for it


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port nobody listens on now, so two runs can go side by side."""
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


