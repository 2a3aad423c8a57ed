"""The fork server's lines: one JSON object per line between supervisor/run/launcher.py and
agent/forkserver.py (a pipe each way, never the network).

To the server: ``spawn`` (an agent's command line and log file). From it: ``ready`` once it
has imported what agents share, ``spawned`` (the pid) or ``failed`` for each spawn, in the
order asked, and ``exited`` with the exit code of each agent it reaped (negative: the signal),
always after that agent's ``spawned``.
"""

from __future__ import annotations

import json

KINDS = ("spawn", "ready", "spawned", "failed", "exited")


def _line(kind: str, **fields) -> bytes:
    return (json.dumps({"kind": kind, **fields}) + "\n").encode()


def spawn(agent: int, argv: list[str], log: str) -> bytes:
    return _line("spawn", agent=agent, argv=argv, log=log)


def ready(pid: int) -> bytes:
    return _line("ready", pid=pid)


def spawned(agent: int, pid: int) -> bytes:
    return _line("spawned", agent=agent, pid=pid)


def failed(agent: int, error: str) -> bytes:
    return _line("failed", agent=agent, error=error)


def exited(pid: int, code: int) -> bytes:
    return _line("exited", pid=pid, code=code)


def decode(line: bytes) -> dict:
    """One line as a dict with ``kind``; ValueError naming what is wrong with it."""
    try:
        msg = json.loads(line)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ValueError(f"fork server line: expected one JSON object, found {line[:80]!r} ({exc})") from None
    if not isinstance(msg, dict) or msg.get("kind") not in KINDS:
        raise ValueError(f"fork server line: expected kind in {KINDS}, found {line[:80]!r}")
    return msg
