"""What an agent keeps for its report: states and errors per step, its counters, its summary."""

from __future__ import annotations

from array import array
from typing import TYPE_CHECKING

from protocol.bodies import Summary, Telemetry
from protocol.core import AgentCore

if TYPE_CHECKING:
    from agent.runtime import AgentRuntime


class Logbook:
    """``x_i`` and ``||e_i||`` at every boundary, arrivals, restarts and checkpoint times."""

    def __init__(self, steps: int, core: AgentCore) -> None:
        # flat arrays of doubles, allocated whole: a step stores the core's x (floats for a small
        # n) and a float without a numpy call (protocol/stepmaths.py says why that matters) and
        # without a new object (a list of one x per step grew an agent by 1.2 MB a minute at
        # scale 1: bench/soak.py); x of step s is x_log[s n:(s + 1) n]
        self.n = n = len(core.x)
        self.x_log = array("d", bytes(8 * n * (steps + 1)))
        self.x_log[:n] = array("d", core.x)
        self.e_log = array("d", bytes(8 * (steps + 1)))
        self.recv_wall: list[tuple[int, int, float, float]] = []  # agent, seq, arrived, taken
        self.restarts: list[dict] = []
        self.ckpt_s: list[float] = []

    def step(self, core: AgentCore) -> None:
        n, at = self.n, core.s * self.n
        self.x_log[at:at + n] = array("d", core.x)
        self.e_log[core.s] = core.error_norm

    def x(self, step: int) -> list[float]:
        """``x_i`` at boundary ``step``."""
        return self.x_log[step * self.n:(step + 1) * self.n].tolist()


def counters(rt: AgentRuntime) -> dict:
    """The counters telemetry and the summary share."""
    c, clock, inbox = rt.core.counters, rt.clock, rt.inbox
    return {"step": rt.core.s, "events": c.events, "late": c.late, "stale": c.stale,
            "superseded": c.superseded, "overruns": clock.overruns if clock else 0,
            "rejected": dict(inbox.rejected), "gaps": inbox.gaps,
            "refetched": inbox.refetched, "unrecovered": inbox.unrecovered(),
            "queries": rt.refetch.queries, "duplicates": inbox.duplicates,
            "supervisor_outages": rt.watch.outages, "supervisor_lost": rt.supervisor_lost}


def telemetry(rt: AgentRuntime, step: int) -> Telemetry:
    """The sample of ``step`` (a common telemetry step, at most a period ago: agent/runtime.py
    sends it at the agent's own lag after it); the counters are those of now."""
    book = rt.book
    return Telemetry(**dict(counters(rt), step=step), x=book.x(step),
                     e=float(book.e_log[step]), threshold=float(rt.model.threshold(step)))


def summary(rt: AgentRuntime) -> Summary:
    """Everything the report needs from this agent, full precision."""
    clock, book, s = rt.clock, rt.book, rt.core.s
    return Summary(**counters(rt), event_steps=list(rt.core.counters.event_steps),
                   x=book.x_log[:(s + 1) * book.n].tolist(), e=book.e_log[:s + 1].tolist(),
                   restarts=book.restarts, checkpoint_s=book.ckpt_s, sent=dict(rt.out.sent),
                   max_lag=clock.max_lag if clock else 0.0,
                   overrun_steps=clock.overrun_steps if clock else [],
                   pub_wall=rt.out.pub_wall, recv_wall=[list(r) for r in book.recv_wall],
                   scale=clock.scale if clock else None)
