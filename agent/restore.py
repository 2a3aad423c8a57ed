"""Crash and rejoin: what a checkpoint holds, and an agent set back to one.

A checkpoint is written every :data:`~agent.options.CHECKPOINT_EVERY` steps by a thread, and at
once before every own record is sent (agent/checkpoint.py). A restored agent coasts its plant
over the time it was down, asks every in-neighbour for what it sent meanwhile and, once its
fresh session is matched, announces itself with a fresh record (agent/runtime.py).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from agent import checkpoint
from protocol.core import AgentCore

if TYPE_CHECKING:
    from agent.runtime import AgentRuntime


def snapshot(rt: AgentRuntime, now: bool) -> None:
    """Submit the runtime's state to its checkpoint writer (written at once if ``now``)."""
    clock, book, out, began = rt.clock, rt.book, rt.out, time.perf_counter()
    rt.ckpt.submit({
        "agent": rt.id, "run": rt.run, "t0": rt.t0, "scale": rt.scale,
        "core": rt.core.state(), "inbox": rt.inbox.state(),
        "sent_log": list(out.sent_log.records), "sent": out.sent,
        "x_log": book.x_log, "e_log": book.e_log, "restarts": book.restarts,
        "pub_wall": out.pub_wall, "recv_wall": book.recv_wall,
        "clock": rt.clock_before if clock is None else {
            "overruns": clock.overruns, "max_lag": clock.max_lag,
            "overrun_steps": clock.overrun_steps}}, now)
    book.ckpt_s.append(time.perf_counter() - began)


def load_into(rt: AgentRuntime) -> int:
    """Set ``rt`` to its checkpoint and coast to now; return the step it was checkpointed at."""
    d = checkpoint.load(rt.ckpt.path, rt.id, rt.run)
    rt.core = core = AgentCore.restore(rt.model, rt.id, d["core"])
    rt.missing_initial = set()
    rt.inbox.restore(d["inbox"])
    out, book = rt.out, rt.book
    out.sent_log.records.extend(d["sent_log"])
    out.sent, out.pub_wall = d["sent"], d["pub_wall"]
    book.x_log, book.e_log, book.restarts, book.recv_wall = d["x_log"], d["e_log"], d["restarts"], d["recv_wall"]
    rt.t0, rt.scale, rt.clock_before = d["t0"], d["scale"], d["clock"]
    book.step(core)
    h, S = rt.sc.run.h, rt.sc.run.steps
    now = int((rt.now() - rt.t0) * rt.scale / h)
    restored = core.s
    while core.s < min(now, S):
        core.coast(1)
        book.step(core)
    for j in rt.neighbours:
        rt.refetch.ask(j, rt.inbox.last_seq.get(j, -1) + 1)
    return restored
