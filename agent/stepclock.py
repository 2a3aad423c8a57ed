"""The real-time clock: ``t_sim = (wall - t0) * scale``; overruns counted, never absorbed."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Protocol

from protocol.wire.bodies import MAX_OVERRUN_STEPS


class Clock(Protocol):
    """Wall-clock and monotonic time, injected into the runtime (``devkit.memnet.FakeClock``
    in unit tests)."""

    def time(self) -> float: ...

    def monotonic(self) -> float: ...


SYSTEM: Clock = time  # the module has both functions


@dataclass
class RealTimeClock:
    """Deadlines ``t0 + s h / scale`` on the wall clock (plus an injected offset for tests).

    A boundary handled more than one step after its deadline is an overrun.
    """

    t0: float
    h: float
    scale: float
    offset: float = 0.0
    overruns: int = 0
    max_lag: float = 0.0
    overrun_steps: list[int] = field(default_factory=list)
    wall: Callable[[], float] = time.time
    step_wall: float = field(init=False)  # wall seconds per step

    def __post_init__(self) -> None:
        self.step_wall = self.h / self.scale

    def now(self) -> float:
        return self.wall() + self.offset

    def mark(self, step: int, now: float | None = None) -> float:
        """The boundary of ``step`` is handled now (``now``: :meth:`now` read by the caller):
        count an overrun; return the lag (s)."""
        lag = (self.now() if now is None else now) - (self.t0 + step * self.step_wall)
        if lag > self.step_wall:
            self.overruns += 1
            if len(self.overrun_steps) < MAX_OVERRUN_STEPS:
                self.overrun_steps.append(step)
        if lag > self.max_lag:
            self.max_lag = lag
        return lag
