"""Liveliness queries: who holds a token now."""

from __future__ import annotations

import zenoh

QUERY_TIMEOUT_S = 2.0


def live_tokens(session: zenoh.Session, key: str, timeout: float = QUERY_TIMEOUT_S) -> list[str]:
    """Key expressions of the tokens alive on ``key`` (a wildcard is fine)."""
    replies = session.liveliness().get(key, timeout=timeout)
    return [str(r.ok.key_expr) for r in replies if r.ok is not None]
