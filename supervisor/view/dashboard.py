"""The live view: a rich table on a terminal, one plain line a second otherwise.

It reads at any N: beyond ``COLLAPSE_ABOVE`` agents the table shows only the few agents worth a
look (most events, overruns, late records, rejections; any not alive) and a row for all of them,
and the plain line carries totals and min/median/max instead of a per-agent list.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

from protocol.reference import consensus_error
from supervisor.runfolder.result import COLLAPSE_ABOVE

K_WORST = 3          # agents named per category (events, overruns, late, rejected)
MAX_ROWS = 12        # agent rows of a collapsed table (the summary row comes on top)
KEEP_STEPS = 256     # telemetry instants kept while waiting for a lagging agent
BAR = 10
LINE_MAX = 160       # a plain line stays under this many characters
COUNTERS = ("events", "late", "gaps", "refetched", "overruns", "rejected")
HEADERS = ("events", "late", "gaps", "refetch", "overrun", "reject")  # fit 80 columns


@dataclass
class View:
    """What the dashboard shows, updated by the supervisor's loop (or by a replay).

    ``clock`` gives wall seconds (monotonic); a replay passes its own to show the run's wall time.
    """

    N: int
    h: float
    T: float
    clock: Callable[[], float] = time.monotonic
    step: dict[int, int] = field(default_factory=dict)
    x: dict[int, list[float]] = field(default_factory=dict)
    counts: dict[str, dict[int, int]] = field(default_factory=lambda: {c: {} for c in COUNTERS})
    alive: set[int] = field(default_factory=set)
    wall0: float | None = None
    common: tuple[int, float] | None = None  # newest step every expected agent reported, its error
    _by_step: dict[int, dict[int, list[float]]] = field(default_factory=dict)

    def update(self, agent: int, tel: dict) -> None:
        if self.wall0 is None:
            self.wall0 = self.clock()
        self.step[agent] = tel["step"]
        self.x[agent] = tel["x"]
        for c in COUNTERS:
            v = tel[c]
            self.counts[c][agent] = sum(v.values()) if isinstance(v, dict) else v
        self._by_step.setdefault(tel["step"], {})[agent] = tel["x"]
        self._settle()

    def _settle(self) -> None:
        # the error of one common step: mixing each agent's latest state, whatever step it is
        # from, shows the lag of the slowest agent as disagreement
        expected = self.alive or set(range(1, self.N + 1))
        for s in sorted(self._by_step, reverse=True):
            states = self._by_step[s]
            if expected <= set(states):
                x = np.array([states[i] for i in sorted(states)])
                self.common = (s, float(consensus_error(x)))
                for old in [k for k in self._by_step if k <= s]:
                    del self._by_step[old]
                break
        while len(self._by_step) > KEEP_STEPS:
            del self._by_step[min(self._by_step)]

    # ---- what both forms show ------------------------------------------------------
    def sim_time(self) -> float:
        return min(self.step.values(), default=0) * self.h

    def consensus_error(self) -> float | None:
        return None if self.common is None else self.common[1]

    def progress(self) -> str:
        """``t= 12.30/20s [######....] 61% wall 3.1s eta 1.9s``."""
        t = self.sim_time()
        frac = min(max(t / self.T, 0.0), 1.0) if self.T > 0 else 1.0
        bar = "#" * round(frac * BAR) + "." * (BAR - round(frac * BAR))
        wall = 0.0 if self.wall0 is None else self.clock() - self.wall0
        eta = _secs(wall * (1 - frac) / frac) if frac > 0 else "?"
        return f"t={t:6.2f}/{self.T:g}s [{bar}] {frac:4.0%} wall {_secs(wall)} eta {eta}"

    def error_text(self) -> str:
        """The consensus error and the step it is from: ``err@15.40 3.400e-03``."""
        if self.common is None:
            return "err n/a"
        s, err = self.common
        return f"err@{s * self.h:.2f} {err:.3e}"

    def spread(self) -> str:
        """Events: total and per agent min/median/max, ``events 312 (1/3/30)``."""
        ev = [self.counts["events"].get(i, 0) for i in range(1, self.N + 1)]
        return f"events {_n(sum(ev))} ({_n(min(ev))}/{_n(int(np.median(ev)))}/{_n(max(ev))})"

    def worst(self, counter: str, k: int = K_WORST) -> list[int]:
        """The ``k`` agents with the largest nonzero ``counter``, largest first."""
        c = self.counts[counter]
        return sorted((i for i in c if c[i] > 0), key=lambda i: (-c[i], i))[:k]

    def line(self) -> str:
        """One plain line, under 160 characters at any N."""
        tot = " ".join(f"{label} {_n(sum(self.counts[c].values()))}" for c, label in
                       (("late", "late"), ("overruns", "ovr"), ("rejected", "rej")))
        busiest = ",".join(map(str, self.worst("events")))
        parts = [self.progress(), self.error_text(), self.spread(), tot,
                 f"alive {len(self.alive)}/{self.N}", f"top {busiest or '-'}"]
        for c, label in (("overruns", "ovr"), ("late", "late"), ("rejected", "rej")):
            if self.worst(c):  # who has them, when anyone does
                parts.append(f"{label}@{','.join(map(str, self.worst(c)))}")
        # gaps and refetches are in the table; past the budget the last parts go first
        while len(" ".join(parts)) >= LINE_MAX and len(parts) > 3:
            parts.pop()
        return " ".join(parts)[:LINE_MAX - 1]

    # ---- the terminal table -----------------------------------------------------------
    def rows(self) -> list[int]:
        """Agents shown: all up to COLLAPSE_ABOVE, else the worst of each kind and the dead."""
        ids = range(1, self.N + 1)
        if self.N <= COLLAPSE_ABOVE:
            return list(ids)
        # agents not alive first (they matter most), then the worst of each kind
        picked = [i for i in ids if i not in self.alive and self.step][:MAX_ROWS // 2]
        for c in ("overruns", "late", "rejected", "events"):
            picked += [i for i in self.worst(c) if i not in picked]
        return sorted(picked[:MAX_ROWS])

    def table(self) -> Group:
        err = self.error_text()
        t = Table(title=Text(f"etcnet  alive {len(self.alive)}/{self.N}  {err}"),
                  caption=Text(self.progress()))
        for col in ("agent", "alive", "step") + HEADERS:
            t.add_column(col, justify="right")
        for i in self.rows():
            t.add_row(str(i), "yes" if i in self.alive else "NO", str(self.step.get(i, "-")),
                      *(str(self.counts[c].get(i, 0)) for c in COUNTERS))
        if self.N > COLLAPSE_ABOVE:
            steps = list(self.step.values()) or [0]
            t.add_section()
            t.add_row(f"all {self.N}", f"{len(self.alive)}", f">={min(steps)}",
                      *(str(sum(self.counts[c].values())) for c in COUNTERS))
            note = (f"{self.spread()} min/med/max; rows: most overruns, late, rejected, "
                    f"events ({K_WORST} each), any not alive")
            return Group(t, Text(note, style="dim"))
        return Group(t)


def _n(v: int) -> str:
    """A count in at most 5 characters: 12345, 123k, 4.5M, 12M."""
    if v < 100_000:
        return str(v)
    if v < 999_500:
        return f"{v / 1e3:.0f}k"
    return f"{v / 1e6:.1f}M" if v < 9_950_000 else f"{v / 1e6:.0f}M"


def _secs(s: float) -> str:
    return f"{s:.1f}s" if s < 100 else f"{s:.0f}s"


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
