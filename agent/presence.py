"""Liveliness an agent watches: its in-neighbours (come back: refetch) and the supervisor."""

from __future__ import annotations

from typing import Callable

from protocol.wire import keys
class Watch:
    """What the liveliness items of the inbound queue say of neighbours and the supervisor.

    Parameters
    ----------
    neighbours : list of int
        1-based ids whose token coming back (after a router outage, a restart) is reported.
    monotonic : callable
        The runtime's clock.
    """

    def __init__(self, neighbours: list[int], monotonic: Callable[[], float]) -> None:
        self.neighbours = set(neighbours)
        self.monotonic = monotonic
        self.seen: set[int] = set()
        self.sup_gone_at: float | None = None
        self.outages = 0

    def on_agent(self, key: str, put: bool) -> int | None:
        """A neighbour whose token appeared again, or None."""
        parsed = keys.parse_agent_key(key)
        if parsed is None or parsed[1] not in self.neighbours or not put:
            return None
        back = parsed[1] in self.seen
        self.seen.add(parsed[1])
        return parsed[1] if back else None

    def on_supervisor(self, put: bool) -> None:
        if put:
            self.sup_gone_at = None
        elif self.sup_gone_at is None:
            self.sup_gone_at = self.monotonic()
            self.outages += 1

    def supervisor_deadline(self, grace: float) -> float | None:
        """Monotonic time at which the supervisor has been gone ``grace`` s (None: it is here)."""
        return None if self.sup_gone_at is None else self.sup_gone_at + grace

