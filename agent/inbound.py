"""Everything the agent receives, in arrival order, on one queue it blocks on.

Zenoh runs every callback of a session on one thread (docs/design.md section 8): a callback here only
puts a small tuple on a :class:`queue.SimpleQueue` and returns. The main thread blocks in
:meth:`Inbound.get` until something arrives or its deadline passes, so a waiting agent costs
nothing, and a record is taken in the moment it arrives. ``SimpleQueue.put`` is reentrant,
so a signal handler may put on it too (a stop then wakes the wait at once).
"""

from __future__ import annotations

import queue
import time
from typing import Any, NamedTuple


class Item(NamedTuple):
    """What arrived: ``tag`` (event, relay, control, query, alive, supervisor, matching,
    signal), the agent it concerns (or None), the data (bytes, a query, a flag) and, for a
    record, the wall time it entered this process (stamped in the link's handler)."""

    tag: str
    agent: int | None
    data: Any
    at: float = 0.0


class Inbound:
    """One blocking queue fed by Zenoh callbacks and signal handlers."""

    def __init__(self) -> None:
        self.q: queue.SimpleQueue[Item] = queue.SimpleQueue()

    def put(self, tag: str, agent: int | None = None, data: Any = None, at: float = 0.0) -> None:
        self.q.put(Item(tag, agent, data, at))

    def get(self, until: float | None) -> Item | None:
        """The next item, waiting at most until monotonic time ``until`` (None: no limit)."""
        if until is None:
            return self.q.get()
        left = until - time.monotonic()
        try:
            return self.q.get_nowait() if left <= 0 else self.q.get(timeout=left)
        except queue.Empty:
            return None
