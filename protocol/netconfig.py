"""Zenoh session settings as plain data (no zenoh import): the defaults and the flags.

``agent`` and ``supervisor`` turn these pairs into a ``zenoh.Config`` with
``insert_json5``. Multicast scouting is always off: endpoints are explicit.
"""

from __future__ import annotations

import json
from typing import Sequence

LEASE_MS = 1000


def settings(mode: str, connect: Sequence[str] = (), listen: Sequence[str] = (),
             cfg: Sequence[str] = ()) -> list[tuple[str, str]]:
    """``(key, json5 value)`` pairs for ``zenoh.Config.insert_json5``.

    Parameters
    ----------
    mode : str
        ``router``, ``peer`` or ``client``.
    connect, listen : sequence of str
        Endpoints such as ``tcp/127.0.0.1:7447``.
    cfg : sequence of str
        Extra ``KEY:VALUE`` entries (the ``--cfg`` flag), applied last.
    """
    pairs = [("mode", json.dumps(mode)),
             ("scouting/multicast/enabled", "false"),
             ("transport/link/tx/lease", str(LEASE_MS))]
    if mode == "router":
        pairs.append(("scouting/delay", "0"))
    if connect:
        pairs.append(("connect/endpoints", json.dumps(list(connect))))
        # a client started before its router waits for it instead of failing at once
        pairs.append(("connect/timeout_ms", "-1"))
    if listen:
        pairs.append(("listen/endpoints", json.dumps(list(listen))))
    for entry in cfg:
        key, sep, value = entry.partition(":")
        if not sep or not key:
            raise ValueError(f"--cfg: expected KEY:VALUE, found {entry!r}")
        pairs.append((key, value))
    return pairs
