"""The supervisor's Zenoh session: an embedded router by default."""

from __future__ import annotations

import socket

from typing import Sequence

import zenoh

from protocol.netconfig import settings


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port nobody listens on now, so two runs can go side by side."""
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def make_config(mode: str, connect: list[str], listen: list[str], config_file: str | None,
                cfg: list[str], extra: Sequence[tuple[str, str]] = ()) -> zenoh.Config:
    """``-c`` file first, then the defaults and the flags."""
    conf = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    for key, value in settings(mode, connect, listen, cfg, extra):
        conf.insert_json5(key, value)
    return conf
