"""The functions behind ``import etcnet``: thin over the modules the commands use."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from protocol import scenario as _scenario
from protocol.design import CheckReport, resolve_gain
from protocol.design import check as _check
from protocol.reference import Reference, consensus_error
from protocol.scenario import Scenario


def load(path: str | Path) -> Scenario:
    """A scenario file, checked (``ScenarioError`` names a bad field in one line).

    Change it with ``sc.with_rule("predictor-rebase")``, ``sc.with_rule(MyRule)``,
    ``sc.replace(trigger={"c0": 0.01}, run={"sigma": 0.01, "T": 10.0}, init="neighbors")``.
    """
    return _scenario.load(path)


def scenario(data: Mapping[str, Any], folder: str | Path | None = None) -> Scenario:
    """A scenario from a mapping shaped like the TOML file (``{"system": {"A": ...}, ...}``)."""
    return _scenario.from_mapping(data, None if folder is None else str(folder))


def check(sc: Scenario) -> CheckReport:
    """Assumption 1 and Theorem 1 of the paper (``etcnet check``); ``.ok``, ``.failures``."""
    return _check(sc)


@dataclass(frozen=True, eq=False)
class Result:
    """One run, simulated or read from a run folder; index s of an array is ``t_s = s h``.

    Attributes
    ----------
    scenario : Scenario
    t : ndarray (S+1,)
    x : ndarray (S+1, N, n)
        Plant states.
    error : ndarray (S+1, N)
        What each agent's trigger measured, ``||e_i||`` (or ``||K e_i|| / ||K||``).
    threshold : ndarray (S+1,) or None
        The threshold ``c0 + c1 exp(-alpha t)`` (None for a run folder).
    event_steps : list of ndarray
        Per agent, the steps of its events after t = 0.
    summary : dict
        What ``simulate --json`` prints, or a run folder's ``summary.json``.
    """

    scenario: Scenario
    t: np.ndarray
    x: np.ndarray
    error: np.ndarray
    threshold: np.ndarray | None
    event_steps: list[np.ndarray]
    summary: dict

    @property
    def events(self) -> np.ndarray:
        """Events after t = 0, per agent."""
        return np.array([len(s) for s in self.event_steps])

    @property
    def events_total(self) -> int:
        return int(self.events.sum())

    @property
    def consensus(self) -> np.ndarray:
        """``||delta(t)||`` at every step (``delta_i = x_i - x_1``)."""
        return consensus_error(self.x)


def simulate(sc: Scenario, latency: int = 0) -> Result:
    """The reference run of ``sc`` (``etcnet simulate``); ``latency`` delays every record by
    that many more steps (records applied late, corrected exactly)."""
    summary, trace = Reference(sc, latency).run()
    return Result(sc, trace.t, trace.x, trace.error_norm, trace.threshold,
                  [np.array(s, dtype=int) for s in trace.event_steps],
                  {"scenario": sc.name, "rule": sc.trigger.spec, "init": sc.init, **summary})


def read_run(path: str | Path) -> Result:
    """A run folder of ``etcnet run``; ``summary["reference"]`` is its reference's summary.

    States and errors cover the steps every agent reached.
    """
    from supervisor.runfolder.reader import load_run
    from supervisor.runfolder.result import common_states

    run = load_run(Path(path))
    x, e = common_states(run.scenario, run.summaries)
    if x is None:
        x, e = np.zeros((0, run.scenario.N, run.scenario.n)), np.zeros((0, run.scenario.N))
    steps = [np.array(run.summaries[i]["event_steps"] if i in run.summaries else [], dtype=int)
             for i in range(1, run.scenario.N + 1)]
    return Result(run.scenario, np.arange(x.shape[0]) * run.h, x, e, None, steps, run.summary)


@dataclass(frozen=True, eq=False)
class SweepResult:
    """The runs of a sweep and what ``etcnet sweep`` reads off them."""

    sweep: Any  # supervisor.analysis.sweeps.Sweep
    rows: list[dict]
    seconds: float

    @property
    def points(self) -> dict:
        """Per rule, each grid point with its seeds pooled (``supervisor.analysis.pareto.Point``)."""
        from supervisor.analysis import pareto

        return pareto.points(self.rows)

    @property
    def floor(self) -> float:
        """The noise floor: the error of ``periodic`` every step."""
        from supervisor.analysis import pareto

        return pareto.noise_floor(self.points)

    def matched(self, levels: Sequence[float] = (1.14, 1.26, 1.5)) -> dict[str, list[float | None]]:
        """Per rule, events needed at each multiple of the floor (None: not reached)."""
        from supervisor.analysis import pareto

        return pareto.matched(self.points, levels)

    def table(self, levels: Sequence[float] = (1.14, 1.26, 1.5), baseline: str | None = None) -> str:
        """The Markdown table of ``etcnet sweep`` (ratios against ``baseline``, default the
        first rule)."""
        from supervisor.analysis import pareto

        return pareto.table(self.points, levels, baseline or self.sweep.rules[0])

    def write(self, out: str | Path, levels: Sequence[float] = (1.14, 1.26, 1.5),
              baseline: str | None = None) -> str:
        """``runs.csv``, ``table.md`` and the Pareto figures in ``out``, as the command writes
        them; returns the table's text."""
        from supervisor.analysis.sweeps import write_outputs

        return write_outputs(self.sweep, self.rows, Path(out), levels,
                             baseline or self.sweep.rules[0], self.seconds)


def sweep(sc: Scenario, rules: Iterable[str] | None = None, c0: Iterable[float] | None = None,
          c1: Iterable[float] | None = None, alpha: Iterable[float] | None = None,
          seeds: Iterable[int] = range(20), periods: Iterable[int] | None = None,
          window: tuple[float, float] | None = None, processes: int | None = None) -> SweepResult:
    """Reference runs over rules, a threshold grid, periods and seeds (``etcnet sweep``).

    Defaults are the command's: its rules, c0 grid and periods, the scenario's c1 and alpha,
    seeds 0-19, the error window the second half of the run, every core.
    """
    import time

    from supervisor.analysis import sweeps as sw

    sc = resolve_gain(sc)
    rules = tuple(rules or sw.DEFAULT_RULES)
    for rule in rules:
        sc.with_rule(rule)  # each found and checked here, in one line, before any run
    T = sc.run.T
    plan = sw.Sweep(sc, rules, tuple(c0 or sw.DEFAULT_C0), tuple(c1 or (sc.trigger.c1,)),
                    tuple(alpha or (sc.trigger.alpha,)), tuple(seeds),
                    tuple(window or (T / 2, T)), tuple(periods or sw.DEFAULT_PERIODS))
    start = time.perf_counter()
    rows = sw.execute(plan, processes, progress=False)
    return SweepResult(plan, rows, time.perf_counter() - start)
