"""Opening the agent's Zenoh session from the standard flags."""

from __future__ import annotations

import zenoh

from protocol.netconfig import settings


def make_config(mode: str | None, connect: list[str], listen: list[str], config_file: str | None,
                cfg: list[str]) -> zenoh.Config:
    """A client of the given router by default; ``-c`` file first, then the flags."""
    conf = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    for key, value in settings(mode or "client", connect, listen, cfg):
        conf.insert_json5(key, value)
    return conf
