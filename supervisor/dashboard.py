"""The live view: a rich table on a terminal, one plain line a second otherwise."""

from __future__ import annotations

import sys
from dataclasses import dataclass, field

import numpy as np
from rich.console import Console
from rich.live import Live
from rich.table import Table


@dataclass
class View:
    """What the dashboard shows, updated by the supervisor's loop."""

    N: int
    h: float
    T: float
    step: dict[int, int] = field(default_factory=dict)
    x: dict[int, list[float]] = field(default_factory=dict)
    events: dict[int, int] = field(default_factory=dict)
    late: dict[int, int] = field(default_factory=dict)
    overruns: dict[int, int] = field(default_factory=dict)
    rejected: dict[int, int] = field(default_factory=dict)
    gaps: dict[int, int] = field(default_factory=dict)
    refetched: dict[int, int] = field(default_factory=dict)
    alive: set[int] = field(default_factory=set)

    def update(self, agent: int, tel: dict) -> None:
        self.step[agent] = tel["step"]
        self.x[agent] = tel["x"]
        self.events[agent] = tel["events"]
        self.late[agent] = tel["late"]
        self.overruns[agent] = tel["overruns"]
        self.rejected[agent] = sum(tel["rejected"].values())
        self.gaps[agent] = tel["gaps"]
        self.refetched[agent] = tel["refetched"]

    def sim_time(self) -> float:
        return min(self.step.values(), default=0) * self.h

    def consensus_error(self) -> float | None:
        if len(self.x) < self.N:
            return None
        x = np.array([self.x[i] for i in range(1, self.N + 1)])
        return float(np.linalg.norm(x[1:] - x[0]))

    def line(self) -> str:
        err = self.consensus_error()
        ids = range(1, self.N + 1)
        return (f"t={self.sim_time():7.2f}/{self.T:g}s err={'n/a' if err is None else f'{err:.3e}'} "
                f"events={[self.events.get(i, 0) for i in ids]} late={sum(self.late.values())} "
                f"gaps={sum(self.gaps.values())} refetched={sum(self.refetched.values())} "
                f"overruns={sum(self.overruns.values())} rejected={sum(self.rejected.values())} "
                f"alive={len(self.alive)}/{self.N}")

    def table(self) -> Table:
        err = self.consensus_error()
        t = Table(title=f"etcnet  t = {self.sim_time():.2f} / {self.T:g} s   ||delta|| = "
                        f"{'n/a' if err is None else f'{err:.3e}'}")
        for col in ("agent", "alive", "step", "events", "late", "gaps", "refetched", "overruns",
                    "rejected"):
            t.add_column(col, justify="right")
        for i in range(1, self.N + 1):
            t.add_row(str(i), "yes" if i in self.alive else "NO", str(self.step.get(i, "-")),
                      str(self.events.get(i, 0)), str(self.late.get(i, 0)),
                      str(self.gaps.get(i, 0)), str(self.refetched.get(i, 0)),
                      str(self.overruns.get(i, 0)), str(self.rejected.get(i, 0)))
        return t


class Dashboard:
    """Context manager: a rich Live table when stdout is a terminal, else plain lines."""

    def __init__(self, view: View) -> None:
        self.view = view
        self.live: Live | None = None

    def __enter__(self) -> "Dashboard":
        if sys.stdout.isatty():
            self.live = Live(self.view.table(), console=Console(), refresh_per_second=4)
            self.live.__enter__()
        return self

    def refresh(self) -> str:
        line = self.view.line()
        if self.live is not None:
            self.live.update(self.view.table())
        else:
            print(line, flush=True)
        return line

    def __exit__(self, *exc: object) -> None:
        if self.live is not None:
            self.live.__exit__(None, None, None)
