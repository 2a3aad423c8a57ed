"""Liveliness an agent watches: its in-neighbours (come back: refetch) and the supervisor."""

from __future__ import annotations

import time

import zenoh

from protocol import keys


class Watch:
    """Liveliness subscribers (channels, no callbacks) on neighbours and the supervisor.

    Parameters
    ----------
    session : zenoh.Session
    run : str
    neighbours : list of int
        1-based ids whose token coming back (after a router outage, a restart) is reported.
    """

    def __init__(self, session: zenoh.Session, run: str, neighbours: list[int]) -> None:
        self.neighbours = set(neighbours)
        self.agents = session.liveliness().declare_subscriber(keys.all_agents(run, "alive"),
                                                              history=True)
        self.sup = session.liveliness().declare_subscriber(keys.supervisor_alive(run), history=True)
        self.seen: set[int] = set()
        self.sup_gone_at: float | None = None
        self.outages = 0

    def poll(self) -> list[int]:
        """Neighbours whose token appeared again since the last poll."""
        back = []
        while (sample := self.agents.try_recv()) is not None:
            parsed = keys.parse_agent_key(str(sample.key_expr))
            if parsed is None or parsed[1] not in self.neighbours:
                continue
            if sample.kind == zenoh.SampleKind.PUT:
                if parsed[1] in self.seen:
                    back.append(parsed[1])
                self.seen.add(parsed[1])
        while (sample := self.sup.try_recv()) is not None:
            if sample.kind == zenoh.SampleKind.PUT:
                self.sup_gone_at = None
            elif self.sup_gone_at is None:
                self.sup_gone_at = time.monotonic()
                self.outages += 1
        return back

    def supervisor_gone_for(self) -> float:
        """Seconds since the supervisor's token went (0 while it is there or never seen)."""
        return 0.0 if self.sup_gone_at is None else time.monotonic() - self.sup_gone_at

    def undeclare(self) -> None:
        self.agents.undeclare()
        self.sup.undeclare()
