"""The real driver of an agent runtime: block on the inbound queue until its next deadline.

Nothing here polls: :meth:`agent.inbound.Inbound.get` blocks until an item arrives or the
runtime's next deadline passes, so a waiting agent costs nothing and a record is taken the
moment it arrives. The collector is off while the runtime runs its steps (nothing in the
loop makes reference cycles: a collector pause would only cost deadlines).
"""

from __future__ import annotations

import gc

from agent.inbound import Inbound
from agent.phase import Phase
from agent.runtime import AgentRuntime


def drive(rt: AgentRuntime, inbound: Inbound) -> None:
    """Run ``rt`` until it is stopped."""
    rt.begin()
    collecting = True
    try:
        while rt.phase is not Phase.STOPPED:
            item = inbound.get(rt.next_deadline())
            if item is not None:
                rt.take(item)
            else:
                rt.on_time(rt.clk.monotonic())
            if collecting and rt.phase is Phase.RUNNING:
                gc.collect()
                gc.disable()
                collecting = False
    finally:
        gc.enable()
