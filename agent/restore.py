"""Crash and rejoin: what a checkpoint holds, and an agent set back to one.

A checkpoint is written every :data:`~agent.options.CHECKPOINT_EVERY` steps and at the boundary
after each own record sent, by a thread; each record is noted at once before it is sent
(agent/checkpoint.py). A restored agent coasts its plant over the time it was down, asks every
in-neighbour for what it sent meanwhile and, once its fresh session is matched, announces itself
with a fresh record (agent/runtime.py).
"""

from __future__ import annotations

import time
from agent import checkpoint
from agent.state import AgentState
from protocol.core import AgentCore


def snapshot(st: AgentState) -> None:
    """Submit the agent's state to its checkpoint writer (its thread writes it)."""
    clock, book, out, began = st.clock, st.book, st.out, time.perf_counter()
    st.ckpt.submit({
        "agent": st.id, "run": st.run, "t0": st.t0, "scale": st.scale,
        "core": st.core.state(), "inbox": st.inbox.state(),
        "sent_log": list(out.sent_log.records), "sent": out.sent,
        "x_log": book.x_log, "e_log": book.e_log, "restarts": book.restarts,
        "pub_wall": out.pub_wall, "recv_wall": book.recv_wall,
        "clock": st.clock_before if clock is None else {
            "overruns": clock.overruns, "max_lag": clock.max_lag,
            "overrun_steps": clock.overrun_steps}}, now=False)
    book.ckpt_s.append(time.perf_counter() - began)


def load_into(st: AgentState, wall: float) -> int:
    """Set ``st`` to its checkpoint and coast to the wall-clock instant ``wall``; ask every
    in-neighbour for what it sent meanwhile; return the step it was checkpointed at."""
    d = checkpoint.load(st.ckpt.path, st.id, st.run)
    st.core = core = AgentCore.restore(st.model, st.id, d["core"])
    st.missing_initial = set()
    st.inbox.restore(d["inbox"])
    out, book = st.out, st.book
    out.sent_log.records.extend(d["sent_log"])
    out.sent, out.pub_wall = d["sent"], d["pub_wall"]
    noted = checkpoint.last_sent(st.ckpt.path, st.run)
    if noted is not None and noted[0] > core.seq:
        # it died between sending a record and the checkpoint after it: go on after that
        # record's number, and keep it to answer a refetch
        core.seq = noted[0]
        out.sent_log.add(*noted)
    book.x_log, book.e_log, book.restarts, book.recv_wall = d["x_log"], d["e_log"], d["restarts"], d["recv_wall"]
    st.t0, st.scale, st.clock_before = d["t0"], d["scale"], d["clock"]
    book.step(core)
    h, S = st.model.h, st.steps
    now = int((wall - st.t0) * st.scale / h)
    restored = core.s
    while core.s < min(now, S):
        core.coast(1)
        book.step(core)
    for j in (j + 1 for j in core.in_nb):
        st.refetch.ask(j, st.inbox.last_seq.get(j, -1) + 1)
    return restored
