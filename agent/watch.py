"""Liveliness an agent watches: its in-neighbours (come back: refetch) and the supervisor."""

from __future__ import annotations

import time

import zenoh

from agent.inbound import Inbound
from protocol import keys


def _liveliness(sample: zenoh.Sample) -> tuple[str, bool]:
    return str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT


class Watch:
    """Liveliness subscribers on neighbours and the supervisor, queued on ``inbound``.

    Parameters
    ----------
    session : zenoh.Session
    run : str
    neighbours : list of int
        1-based ids whose token coming back (after a router outage, a restart) is reported.
    inbound : Inbound
        Where the callbacks put ``alive`` and ``supervisor`` items.
    """

    def __init__(self, session: zenoh.Session, run: str, neighbours: list[int],
                 inbound: Inbound) -> None:
        self.neighbours = set(neighbours)
        self.agents = session.liveliness().declare_subscriber(
            keys.all_agents(run, "alive"), inbound.handler("alive", convert=_liveliness), history=True)
        self.sup = session.liveliness().declare_subscriber(
            keys.supervisor_alive(run), inbound.handler("supervisor", convert=_liveliness), history=True)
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
            self.sup_gone_at = time.monotonic()
            self.outages += 1

    def supervisor_deadline(self, grace: float) -> float | None:
        """Monotonic time at which the supervisor has been gone ``grace`` s (None: it is here)."""
        return None if self.sup_gone_at is None else self.sup_gone_at + grace

    def undeclare(self) -> None:
        self.agents.undeclare()
        self.sup.undeclare()
