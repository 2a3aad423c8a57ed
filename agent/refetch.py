"""Refetch of lost records from an in-neighbour's ``latest`` queryable.

Queries are issued on events only (a sequence gap, a neighbour's liveliness token coming
back, a restart): every ``get`` costs memory on the querying side (ZENOH-NOTES), so none
is issued in a polling loop. Replies are polled without blocking from the real-time loop.
"""

from __future__ import annotations

import time
from collections import deque

import zenoh

from protocol import keys
from protocol.messages import MAX_GAP

QUERY_TIMEOUT_S = 1.0
RETRY_S = 0.2


def selector(run: str, agent: int, first: int | None) -> str:
    """``.../agent/<j>/latest`` (the newest record) or ``...?from=K`` (every kept one >= K)."""
    key = keys.agent_key(run, agent, "latest")
    return key if first is None else f"{key}?from={first}"


def parse_from(query: zenoh.Query) -> int | None:
    """The ``from`` parameter of a query; ValueError names it if it is not an integer >= 0."""
    raw = query.parameters.get("from")
    if raw is None:
        return None
    if not raw.isdigit():
        raise ValueError(f"from: expected an integer >= 0, found {raw!r}")
    return int(raw)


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
    """At most one outstanding query per in-neighbour, retried after :data:`RETRY_S`."""

    def __init__(self, session: zenoh.Session, run: str) -> None:
        self.s, self.run = session, run
        self.pending: dict[int, zenoh.handlers.Handler] = {}
        self.not_before: dict[int, float] = {}
        self.queries = 0

    def ask(self, agent: int, first: int | None) -> None:
        """Query ``agent`` for its records from ``first`` (None: its newest), unless a query
        to it is still out or was sent less than :data:`RETRY_S` ago."""
        now = time.monotonic()
        if agent in self.pending or now < self.not_before.get(agent, 0.0):
            return
        self.pending[agent] = self.s.get(selector(self.run, agent, first), timeout=QUERY_TIMEOUT_S,
                                         consolidation=zenoh.ConsolidationMode.NONE)
        self.not_before[agent] = now + RETRY_S
        self.queries += 1

    def poll(self) -> list[tuple[int, bytes]]:
        """Replies that have arrived, as ``(agent, payload)``; finished queries are dropped."""
        out = []
        for agent, handler in list(self.pending.items()):
            while True:
                try:
                    reply = handler.try_recv()
                except zenoh.ZError:  # the channel is closed: every reply is in
                    del self.pending[agent]
                    break
                if reply is None:
                    break
                if reply.ok is not None:
                    out.append((agent, reply.ok.payload.to_bytes()))
        return out
