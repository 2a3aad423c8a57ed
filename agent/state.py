"""The agent runtime's explicit state: what its reports and its checkpoint are made of.

The runtime (agent/runtime.py) owns one :class:`AgentState` and reads and writes its fields
under the same names; agent/reports.py makes telemetry and the summary from it, agent/restore.py
writes it to a checkpoint and sets it back from one. Neither of them sees the runtime.
"""

from __future__ import annotations

from array import array
from dataclasses import dataclass, field
from operator import attrgetter
from typing import Any

from protocol.core import AgentCore
from protocol.model import Model
from protocol.wire.messages import Inbox


class Logbook:
    """``x_i`` and ``||e_i||`` at every boundary, arrivals, restarts and checkpoint times."""

    def __init__(self, steps: int, core: AgentCore) -> None:
        # flat arrays of doubles, allocated whole: a step stores the core's x (floats for a small
        # n) and a float without a numpy call (protocol/stepmaths.py says why that matters) and
        # without a new object (a list of one x per step grows an agent by 1.2 MB a minute at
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


def _no_overruns() -> dict:
    return {"overruns": 0, "max_lag": 0.0, "overrun_steps": []}


@dataclass
class AgentState:
    """One agent's state between two transitions of its runtime.

    ``out`` is its ``agent.publishing.Publisher``, ``refetch`` its ``agent.refetch.Refetcher``,
    ``watch`` its ``agent.presence.Watch``, ``ckpt`` its ``agent.checkpoint.Writer`` (None
    without ``--checkpoint``), ``clock`` its ``agent.stepclock.RealTimeClock`` once started.
    """

    id: int
    run: str
    model: Model
    steps: int  # S, the run's last boundary
    core: AgentCore
    inbox: Inbox
    book: Logbook
    out: Any
    refetch: Any
    watch: Any
    ckpt: Any = None
    clock: Any = None
    # the overrun counters of a restored agent's clock until it runs again
    clock_before: dict = field(default_factory=_no_overruns)
    t0: float = 0.0
    scale: float = 0.0
    supervisor_lost: bool = False
    missing_initial: set[int] = field(default_factory=set)


class Field(property):
    """A runtime attribute that is a field of its :class:`AgentState` (``rt.core`` is
    ``rt.state.core``): the runtime reads and writes its state under the same names.

    A property whose getter is an ``attrgetter`` (C code, no Python frame): the runtime reads
    its fields a dozen times a boundary, and a Python ``__get__`` there was a seventh of an
    agent's CPU at 100 agents with records flowing (docs/performance.md)."""

    def __set_name__(self, owner: type, name: str) -> None:
        def put(rt: Any, value: Any) -> None:
            setattr(rt.state, name, value)
        # set once, when the owner class is made: a property's accessors are fixed by __init__
        property.__init__(self, attrgetter(f"state.{name}"), put)
