"""The disturbed comparison of ``etcnet reproduce``: the rules' Pareto curves under noise.

On the paper's example it redraws the sweep of ``bench/rules_disturbed.py``
(``docs/sweep/paper/runs.csv``, 20 seeds) so that ``reproduce`` stays fast; on another
scenario, or when that file is missing, it runs a small sweep itself (4 seeds) and says so.
"""

from __future__ import annotations

from pathlib import Path

from protocol.design import resolve_gain
from protocol.scenario import Scenario
from supervisor.analysis import pareto
from supervisor.scenarios import PAPER, REPO
from supervisor.analysis.sweeps import DEFAULT_LEVELS, DEFAULT_RULES, Sweep, execute, read_csv

BENCH_CSV = REPO / "docs" / "sweep" / "paper" / "runs.csv"
SIGMA = 0.01
SMALL_SEEDS = (0, 1, 2, 3)
SMALL_C0 = (0.003, 0.006, 0.01, 0.017, 0.03, 0.05)


def _rows(base: Scenario, scenario_path: Path) -> tuple[list[dict], str]:
    if scenario_path.resolve() == PAPER.resolve() and BENCH_CSV.exists():
        rows = read_csv(BENCH_CSV)
        return rows, (f"redrawn from the sweep of `bench/rules_disturbed.py` "
                      f"(`docs/sweep/paper/runs.csv`, {len(rows)} runs)")
    sc = resolve_gain(base.replace(run={"sigma": SIGMA}))
    T = sc.run.T
    sw = Sweep(sc, DEFAULT_RULES, SMALL_C0, (sc.trigger.c1,), (sc.trigger.alpha,), SMALL_SEEDS,
               (T / 2, T))
    rows = execute(sw, progress=False)
    return rows, (f"a small sweep run here ({len(rows)} runs, seeds 0-3, c0 in {list(SMALL_C0)}); "
                  "`bench/rules_disturbed.py` has the 20-seed study")


def disturbed_section(out: Path, base: Scenario, scenario_path: Path) -> str:
    """Draw ``pareto_disturbed.png`` under ``out``; the report's section about it."""
    rows, source = _rows(base, scenario_path)
    pts = pareto.points(rows)
    png = pareto.figure(pts, out / "pareto_disturbed.png",
                        f"{base.name}, sigma = {SIGMA:g}: events against error", DEFAULT_LEVELS)
    return "\n".join([
        "", f"## Under disturbance (sigma = {SIGMA:g})", "",
        f"Each rule's events against the consensus error over a c0 grid, {source}. Error: RMS of "
        "`||delta(t)||` over the second half of the run, pooled over the seeds; the black line is "
        "the noise floor (`periodic`), the dotted ones 1.14x, 1.26x and 1.5x of it. "
        "`predictor-rebase` is outside the paper's Theorem 1: its evidence is this measurement "
        "(and no event after t = 0 without noise, above), not a proof.", "",
        pareto.table(pts, DEFAULT_LEVELS, "zero-input"),
        f"![Events against error under disturbance]({png.name})", ""])
