"""Refetch of lost records from an in-neighbour's ``latest`` queryable.

Queries are issued on events only (a sequence gap, a neighbour's liveliness token coming
back, a restart): every ``get`` costs memory on the querying side (docs/design.md section 8), so none
is issued in a polling loop. Replies arrive on the agent's inbound queue like any record.
"""

from __future__ import annotations

from collections import deque
from typing import Callable

from protocol.wire.messages import MAX_GAP

RETRY_S = 0.2


class SentLog:
    """The last :data:`MAX_GAP` encoded records of this agent, by sequence number."""

    def __init__(self) -> None:
        self.records: deque[tuple[int, bytes]] = deque(maxlen=MAX_GAP)

    def add(self, seq: int, payload: bytes) -> None:
        self.records.append((seq, payload))

    def since(self, first: int | None) -> list[bytes]:
        if not self.records:
            return []
        if first is None:
            return [self.records[-1][1]]
        return [p for s, p in self.records if s >= first]


class Refetcher:
    """At most one outstanding query per in-neighbour, retried after :data:`RETRY_S`.

    Parameters
    ----------
    fetch : callable
        ``fetch(agent, first)`` sends the query; its replies and its end come back on the
        agent's inbound queue (``fetched``, ``fetch_done``).
    monotonic : callable
        The runtime's clock.
    """

    def __init__(self, fetch: Callable[[int, int | None], None], monotonic: Callable[[], float]) -> None:
        self.fetch, self.monotonic = fetch, monotonic
        self.pending: set[int] = set()
        self.not_before: dict[int, float] = {}
        self.queries = 0

    def ask(self, agent: int, first: int | None) -> None:
        """Query ``agent`` for its records from ``first`` (None: its newest), unless a query
        to it is still out or was sent less than :data:`RETRY_S` ago."""
        now = self.monotonic()
        if agent in self.pending or now < self.not_before.get(agent, 0.0):
            return
        self.pending.add(agent)
        self.not_before[agent] = now + RETRY_S
        self.queries += 1
        self.fetch(agent, first)

    def done(self, agent: int) -> None:
        """Every reply of the query to ``agent`` is in (or it timed out)."""
        self.pending.discard(agent)
