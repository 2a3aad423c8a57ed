"""Opening the agent's Zenoh session from the standard flags."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import zenoh

from transport.settings import client_credentials, parse_credentials, tls
from transport.config import make_config as transport_config


def make_config(mode: str | None, connect: list[str], listen: list[str], config_file: str | None,
                cfg: list[str], extra: Sequence[tuple[str, str]] = ()) -> zenoh.Config:
    """A client of the given router by default; ``-c`` file first, then the flags."""
    return transport_config(mode or "client", connect, listen, config_file, cfg, extra)


def security(credentials: str | None, ca: str | None, cert: str | None,
             key: str | None) -> tuple[list[tuple[str, str]], str | None]:
    """Settings from ``--credentials FILE`` and the TLS files, and the credentials' user."""
    pairs = tls(ca, cert, key)
    user = None
    if credentials:
        try:
            text = Path(credentials).read_text()
        except OSError as exc:
            raise ValueError(f"--credentials: expected a readable 'user:password' file, "
                             f"found {credentials!r} ({exc.strerror})") from None
        user, password = parse_credentials(text, "--credentials")
        pairs += client_credentials(user, password)
    return pairs, user
