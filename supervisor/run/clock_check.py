"""Clock offset of each agent, measured by query and reply before the start.

The supervisor queries an agent's ``clock`` queryable a few times; the agent answers with
its wall clock read on arrival. With send time ``t1`` and receipt ``t4``, the offset lies in
``clock - (t1 + t4) / 2 +- rtt / 2``; the reply with the shortest round trip bounds it best.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

from protocol.wire.bodies import ClockReply
from protocol.wire.messages import Inbox, Status

TRIES = 5
# one query: (receipt wall time, payload) of each reply of an agent
Query = Callable[[int], list[tuple[float, bytes]]]


@dataclass(frozen=True)
class ClockReading:
    """Offset (agent clock minus supervisor clock) and round trip, seconds."""

    agent: int
    host: str
    offset: float
    rtt: float

    def refused(self, tolerance: float) -> bool:
        """True if the offset is beyond ``tolerance`` even allowing for the round trip."""
        return abs(self.offset) - self.rtt / 2 > tolerance

    def describe(self) -> str:
        return (f"agent {self.agent} on host {self.host}: clock offset {self.offset * 1e3:+.3f} ms "
                f"(+- {self.rtt / 2 * 1e3:.3f} ms, round trip {self.rtt * 1e3:.3f} ms)")


def measure(query: Query, agent: int, inbox: Inbox, tries: int = TRIES) -> ClockReading | None:
    """The best of ``tries`` query/reply exchanges with one agent, or None if none answered."""
    best: ClockReading | None = None
    for _ in range(tries):
        t1 = time.time()
        for t4, payload in query(agent):
            msg = inbox.other(agent, payload, Status)
            if msg is None or not isinstance(msg.body, ClockReply):
                continue
            reading = ClockReading(agent, msg.body.host, msg.body.clock - (t1 + t4) / 2, t4 - t1)
            if best is None or reading.rtt < best.rtt:
                best = reading
    return best
