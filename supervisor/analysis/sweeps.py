"""``etcnet sweep``: reference runs over rules, a threshold grid and seeds; Pareto curves.

The error metric: for each run, the RMS of the consensus error ``||delta(t)||``
(``delta_i = x_i - x_1`` stacked over i = 2..N) over the steps of a window
``[t_a, t_b]`` (default the second half of the run, where the transient is over and
the noise sets the error); a grid point pools its seeds as the RMS over the seeds.
The ``periodic`` rule (every agent publishes every step) gives the noise floor, and
each rule is compared at multiples of it, read off its Pareto envelope over the grid.

A rule of the ``periodic`` family in ``--rules`` (``periodic``, ``periodic(prediction=sampled)``)
is the time-triggered baseline tuned to the same error (Antunes and Hespanha): its grid is
``--periods``, every agent sending every p steps at its own phase, in place of the thresholds.
Any rule ``--rule`` takes may be swept, a user's own included (docs/rules.md).
"""

from __future__ import annotations

import csv
import itertools
import multiprocessing
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Mapping, Sequence

import numpy as np

from protocol import ruleload
from protocol.errors import EtcnetError
from protocol.reference import consensus_error, simulate
from protocol.rules import join_spec, split_spec
from protocol.scenario import Scenario
from supervisor.analysis import pareto
from supervisor.runfolder.files import label

DEFAULT_RULES = ("zero-input", "predictor", "predictor-zoh", "predictor-rebase", "periodic")
DEFAULT_LEVELS = (1.14, 1.26, 1.5)
DEFAULT_C0 = (0.0025, 0.004, 0.006, 0.01, 0.015, 0.025, 0.04, 0.06)
# the periodic family's grid: every step up to past the instability of the paper's example
DEFAULT_PERIODS = (1, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20)
FIELDS = ("rule", "c0", "c1", "alpha", "period", "seed", "events", "rms_error", "final_error",
          "seconds")


class SweepError(EtcnetError):
    """A sweep flag out of shape, named."""


@dataclass(frozen=True)
class Job:
    """One reference run of the sweep."""

    rule: str  # the rule as --rules names it (a family of the table)
    c0: float
    c1: float
    alpha: float
    seed: int
    period: int | None = None  # a periodic rule's period (None: a rule of the threshold grid)

    @property
    def spec(self) -> str:
        """The rule to run: ``rule`` with this job's period."""
        if self.period is None:
            return self.rule
        name, params = split_spec(self.rule)
        return join_spec(name, {**params, "period": self.period})


def periodic_family(rule: str) -> bool:
    """Whether ``rule`` (a --rules item) is swept over periods rather than thresholds."""
    return split_spec(rule)[0] == pareto.FLOOR_RULE


@dataclass(frozen=True, eq=False)
class Sweep:
    """What to run: the scenario (gain resolved), the rules, the grid, the seeds, the window,
    and the periods of the periodic family."""

    scenario: Scenario
    rules: tuple[str, ...]
    c0: tuple[float, ...]
    c1: tuple[float, ...]
    alpha: tuple[float, ...]
    seeds: tuple[int, ...]
    window: tuple[float, float]
    periods: tuple[int, ...] = (1,)

    def jobs(self) -> list[Job]:
        """``periodic`` every step once per seed (the floor), a rule of the periodic family at
        each period, every other rule on the threshold grid."""
        tr = self.scenario.trigger
        floor = [Job(pareto.FLOOR_RULE, tr.c0, tr.c1, tr.alpha, s, 1) for s in self.seeds]
        # the floor runs first, or where periodic is listed (the rows, and tables, in that order)
        out = [] if pareto.FLOOR_RULE in self.rules else floor
        for rule in self.rules:
            if periodic_family(rule):
                fixed = split_spec(rule)[1].get("period")
                out += floor if rule == pareto.FLOOR_RULE else []
                out += [Job(rule, tr.c0, tr.c1, tr.alpha, s, p)
                        for p in ((fixed,) if fixed else self.periods) for s in self.seeds
                        if (rule, p) != (pareto.FLOOR_RULE, 1)]
            else:
                out += [Job(rule, *g, s) for g in itertools.product(self.c0, self.c1, self.alpha)
                        for s in self.seeds]
        return out


def window_rms(err: np.ndarray, h: float, window: tuple[float, float]) -> float:
    """RMS of one value per step (index s is t = s h) over the steps with t in the window."""
    t = np.arange(len(err)) * h
    inside = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    return float(np.sqrt(np.mean(np.square(err[inside]))))


def run_job(scenario: Scenario, window: tuple[float, float], job: Job) -> dict:
    """One reference run; the CSV row of it."""
    start = time.perf_counter()
    sc = scenario.with_rule(job.spec).replace(
        trigger={"c0": job.c0, "c1": job.c1, "alpha": job.alpha}, run={"seed": job.seed})
    summary, trace = simulate(sc)
    err = consensus_error(trace.x)
    return {"rule": job.rule, "c0": job.c0, "c1": job.c1, "alpha": job.alpha, "period": job.period,
            "seed": job.seed,
            "events": summary["events_total"], "rms_error": window_rms(err, sc.run.h, window),
            "final_error": float(err[-1]), "seconds": time.perf_counter() - start}


_WORKER: tuple[Scenario, tuple[float, float]] | None = None


def _init_worker(scenario: Scenario, window: tuple[float, float]) -> None:
    global _WORKER
    _WORKER = (scenario, window)


def _work(job: Job) -> dict:
    assert _WORKER is not None
    return run_job(*_WORKER, job)


def execute(sweep: Sweep, processes: int | None = None, progress: bool | None = None) -> list[dict]:
    """Every run of ``sweep`` on ``processes`` worker processes (all cores by default);
    a progress bar when stderr is a terminal. Rows come back in job order."""
    jobs = sweep.jobs()
    processes = processes or len(os.sched_getaffinity(0))
    if not all(ruleload.importable(split_spec(r)[0]) for r in sweep.rules):
        processes = 1  # a rule class of this process only (a notebook's): no worker finds it
    show = sys.stderr.isatty() if progress is None else progress
    if processes == 1:
        results = (run_job(sweep.scenario, sweep.window, j) for j in jobs)
        return _collect(results, len(jobs), show)
    # forkserver, not fork: a fork of a process that holds Zenoh's threads (the test process,
    # a supervisor) can inherit a lock held by one of them and hang for ever
    ctx = multiprocessing.get_context("forkserver")
    with ctx.Pool(processes, _init_worker, (sweep.scenario, sweep.window)) as pool:
        rows = _collect(pool.imap_unordered(_work, jobs), len(jobs), show)
    order = {j: k for k, j in enumerate(jobs)}
    return sorted(rows, key=lambda r: order[Job(r["rule"], r["c0"], r["c1"], r["alpha"], r["seed"],
                                                r["period"])])


def _collect(results: Iterator[dict], total: int, show: bool) -> list[dict]:
    if not show:
        return list(results)
    from rich.console import Console
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                               TimeElapsedColumn, TimeRemainingColumn)

    rows = []
    with Progress(TextColumn("sweep"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TimeRemainingColumn(), console=Console(stderr=True)) as bar:
        task = bar.add_task("runs", total=total)
        for row in results:
            rows.append(row)
            bar.advance(task)
    return rows


def write_csv(rows: Sequence[Mapping], path: Path) -> Path:
    """Every run, one line each (``FIELDS``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow({k: r[k] for k in FIELDS})
    return path


def read_csv(path: Path) -> list[dict]:
    """Rows written by :func:`write_csv`."""
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def write_outputs(sweep: Sweep, rows: Sequence[Mapping], out: Path, levels: Sequence[float],
                  baseline: str, seconds: float) -> str:
    """``runs.csv``, ``pareto.png`` (every rule), ``pareto-<rule>.png``, ``table.md``;
    returns the table's Markdown."""
    sc = sweep.scenario
    write_csv(rows, out / "runs.csv")
    pts = pareto.points(rows)
    where = (f"`{sc.name}`, sigma = {sc.run.sigma:g}, T = {sc.run.T:g} s, h = {sc.run.h:g} s, "
             f"seeds {_span(sweep.seeds)}")
    pareto.figure(pts, out / "pareto.png", f"{sc.name}: events against error", levels)
    for rule in sweep.rules:
        if rule in pareto.families(pts):
            pareto.figure(pts, out / f"pareto-{label(rule)}.png", f"{sc.name}: {rule}", levels, [rule])
    floor = pareto.noise_floor(pts)
    periodic = [r for r in sweep.rules if periodic_family(r)]
    periods = f"; periods (steps) {list(sweep.periods)} for {', '.join(periodic)}" if periodic else ""
    text = (f"Sweep of {where}; c0 in {list(sweep.c0)}, c1 in {list(sweep.c1)}, alpha in "
            f"{list(sweep.alpha)}{periods}; {len(rows)} runs in {seconds:.0f} s.\n\n"
            f"Error: RMS of `||delta(t)||` over t in [{sweep.window[0]:g}, {sweep.window[1]:g}] s, "
            f"pooled over the seeds; noise floor (`periodic`) {floor:.4g}. Events after t = 0, "
            f"mean over the seeds, read off each rule's Pareto envelope over the grid (log-linear "
            f"interpolation); ratio = `{baseline}` / rule.\n\n" + pareto.table(pts, levels, baseline))
    (out / "table.md").write_text(text)
    return text


def _span(seeds: Sequence[int]) -> str:
    s = list(seeds)
    return f"{s[0]}-{s[-1]}" if s == list(range(s[0], s[-1] + 1)) and len(s) > 1 else ",".join(map(str, s))
