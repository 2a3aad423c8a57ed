"""What an agent reports, read off its state (agent/state.py): counters, telemetry samples, summary."""

from __future__ import annotations

from agent.state import AgentState
from protocol.wire.bodies import Summary, Telemetry


def counters(st: AgentState) -> dict:
    """The counters telemetry and the summary share."""
    c, clock, inbox = st.core.counters, st.clock, st.inbox
    return {"step": st.core.s, "events": c.events, "late": c.late, "stale": c.stale,
            "superseded": c.superseded, "overruns": clock.overruns if clock else 0,
            "rejected": dict(inbox.rejected), "gaps": inbox.gaps,
            "refetched": inbox.refetched, "unrecovered": inbox.unrecovered(),
            "queries": st.refetch.queries, "duplicates": inbox.duplicates,
            "supervisor_outages": st.watch.outages, "supervisor_lost": st.supervisor_lost}


def telemetry(st: AgentState, step: int) -> Telemetry:
    """The sample of ``step`` (a common telemetry step, at most a period ago: agent/runtime.py
    sends it at the agent's own lag after it); the counters are those of now."""
    book = st.book
    return Telemetry(**dict(counters(st), step=step), x=book.x(step),
                     e=float(book.e_log[step]), threshold=float(st.model.threshold(step)))


def summary(st: AgentState) -> Summary:
    """Everything the report needs from this agent, full precision."""
    clock, book, s = st.clock, st.book, st.core.s
    return Summary(**counters(st), event_steps=list(st.core.counters.event_steps),
                   x=book.x_log[:(s + 1) * book.n].tolist(), e=book.e_log[:s + 1].tolist(),
                   restarts=book.restarts, checkpoint_s=book.ckpt_s, sent=dict(st.out.sent),
                   max_lag=clock.max_lag if clock else 0.0,
                   overrun_steps=clock.overrun_steps if clock else [],
                   pub_wall=st.out.pub_wall, recv_wall=[list(r) for r in book.recv_wall],
                   scale=clock.scale if clock else None)
