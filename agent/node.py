"""One agent process: its runtime (agent/runtime.py) driven on the inbound queue, with signals."""

from __future__ import annotations

import signal
from typing import Any

from agent.stepclock import SYSTEM, Clock
from agent.driver import drive
from agent.inbound import Inbound
from agent.options import AgentOptions
from agent.runtime import AgentRuntime, Connect
from protocol.scenario import Scenario

__all__ = ["AgentNode", "AgentOptions"]


class AgentNode:
    """The runtime of one agent (its parameters: :class:`agent.runtime.AgentRuntime`), on
    its own blocking queue, with SIGTERM and SIGINT as stops."""

    def __init__(self, scenario: Scenario, opts: AgentOptions, connect: Connect,
                 clock: Clock = SYSTEM, inbound: Inbound | None = None) -> None:
        self.inbound = Inbound() if inbound is None else inbound
        self.rt = AgentRuntime(scenario, opts, connect, self.inbound.put, clock)

    def main(self) -> int:
        """Run every phase; always end with a summary to the supervisor."""
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, self._on_signal)
        drive(self.rt, self.inbound, self.rt.opts.rt_priority)
        return 0

    def _on_signal(self, signum: int, _frame: Any) -> None:
        self.rt.stopping = True
        self.inbound.put("signal")  # wakes the blocking wait at once

    def close(self) -> None:
        """Undeclare everything before the session closes (docs/design.md section 8: no hang at exit)."""
        self.rt.close()
