"""In-memory bus of the reference simulator: records delivered after a latency in steps."""

from __future__ import annotations

from collections import defaultdict
from typing import Callable

from protocol.core import Record


class Bus:
    """Delivers each record to its out-neighbours ``latency`` boundaries after its stamp.

    ``latency = 0`` is the on-time network: the core's own ``delay`` decides the
    boundary a record is used at. A larger latency makes records late, which the
    core must correct exactly.
    """

    def __init__(self, out_neighbours: Callable[[int], tuple[int, ...]], latency: int = 0) -> None:
        self.out_neighbours = out_neighbours
        self.latency = latency
        self.queue: dict[int, list[tuple[int, Record]]] = defaultdict(list)
        self.sent = 0

    def publish(self, rec: Record) -> None:
        """Send ``rec`` to every agent that receives from its sender."""
        self.sent += 1
        for i in self.out_neighbours(rec.agent - 1):
            self.queue[rec.step + self.latency].append((i, rec))

    def due(self, step: int) -> list[tuple[int, Record]]:
        """(receiver index, record) pairs to hand over at boundary ``step``."""
        return self.queue.pop(step, [])
