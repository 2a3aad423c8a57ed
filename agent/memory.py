"""The agent's link and queue in memory, on a fake clock: every phase without Zenoh or sleep.

:class:`FakeClock` moves only when the runtime waits with nothing to take; :class:`MemoryInbound`
hands over what a test queued, and then advances the clock to the wait's deadline; a wait
without a deadline and nothing queued is :class:`Idle` (the runtime would block forever).
"""

from __future__ import annotations

from collections import deque
from typing import Any

from agent.inbound import Item


class Idle(Exception):
    """The runtime waits for something that nothing will send."""


class FakeClock:
    """Wall and monotonic time that move only when told."""

    def __init__(self, wall: float = 1.8e9) -> None:
        self.t = 0.0
        self.wall0 = wall

    def time(self) -> float:
        return self.wall0 + self.t

    def monotonic(self) -> float:
        return self.t

    def advance_to(self, monotonic: float) -> None:
        self.t = max(self.t, monotonic)


class MemoryInbound:
    """The runtime's queue: items a test put, then time."""

    def __init__(self, clock: FakeClock) -> None:
        self.clock = clock
        self.items: deque[Item] = deque()

    def put(self, tag: str, agent: int | None = None, data: Any = None) -> None:
        self.items.append(Item(tag, agent, data))

    def get(self, until: float | None) -> Item | None:
        if self.items:
            return self.items.popleft()
        if until is None:
            raise Idle("nothing queued and no deadline")
        self.clock.advance_to(until)
        return None


class MemoryLink:
    """What the runtime sent: ``published[topic]`` payloads and ``fetches`` asked."""

    def __init__(self, put, clock_reply, neighbours: list[int]) -> None:
        self.put, self.clock_reply, self.neighbours = put, clock_reply, neighbours
        self.published: dict[str, list[bytes]] = {"event": [], "handshake": [], "status": []}
        self.fetches: list[tuple[int, int | None]] = []
        self.closed = False

    def publish(self, topic: str, payload: bytes) -> None:
        self.published[topic].append(payload)

    def matching(self) -> bool:
        return True

    def fetch(self, agent: int, first: int | None) -> None:
        self.fetches.append((agent, first))

    def close(self) -> None:
        self.closed = True
