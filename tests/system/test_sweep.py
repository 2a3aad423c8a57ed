"""``etcnet sweep``: the error metric, the Pareto envelope, the matched-error table, the CLI."""

import csv
import math

import numpy as np
import pytest

from protocol.reference import consensus_error, simulate
from protocol.scenario import load
from supervisor.analysis import pareto
from supervisor.analysis.sweeps import Job, Sweep, execute, run_job, window_rms
from supervisor.cli.commands.sweep import parse_seeds
from tests.lib.runs import SCENARIOS, etcnet


def _pt(rule, c0, events, err):
    return pareto.Point(rule, c0, 0.6, 0.4, 1, events, err, err)


def test_envelope_keeps_only_undominated_points():
    pts = [_pt("r", 1, 100, 0.5), _pt("r", 2, 80, 0.6), _pt("r", 3, 90, 0.7), _pt("r", 4, 40, 0.9)]
    env = pareto.envelope(pts)
    assert env == [(0.5, 100), (0.6, 80), (0.9, 40)]      # (0.7, 90) is dominated by (0.6, 80)


def test_events_at_interpolates_log_events_linearly_in_error():
    env = [(1.0, 400.0), (2.0, 100.0)]
    assert pareto.events_at(env, 1.5) == pytest.approx(math.sqrt(400 * 100))
    assert pareto.events_at(env, 1.25) == pytest.approx(math.exp(0.75 * math.log(400) + 0.25 * math.log(100)))
    assert pareto.events_at(env, 2.0) == pytest.approx(100)
    assert pareto.events_at(env, 0.9) is None and pareto.events_at(env, 2.1) is None


def test_table_gives_events_at_multiples_of_the_floor_and_ratios():
    pts = {"periodic": [_pt("periodic", 0, 1000, 1.0)],
           "a": [_pt("a", 1, 400, 1.0), _pt("a", 2, 100, 2.0)],
           "b": [_pt("b", 1, 100, 1.0), _pt("b", 2, 50, 2.0)]}
    need = pareto.matched(pts, (1.5,))
    assert need["a"][0] == pytest.approx(200) and need["b"][0] == pytest.approx(math.sqrt(5000))
    md = pareto.table(pts, (1.5,), "a")
    assert f"| `b` | {math.sqrt(5000):.0f} ({200 / math.sqrt(5000):.2f}x) |" in md
    with pytest.raises(ValueError, match="--baseline"):
        pareto.table(pts, (1.5,), "c")


def test_window_rms_is_over_the_window_steps_only():
    err = np.array([100.0, 100.0, 3.0, 4.0, 100.0])
    assert window_rms(err, 0.5, (1.0, 1.5)) == pytest.approx(math.sqrt((9 + 16) / 2))


def test_run_job_measures_what_it_says():
    sc = load(SCENARIOS / "disturbed.toml").replace(run={"T": 4.0})
    row = run_job(sc, (2.0, 4.0), Job("predictor-rebase", 0.01, 0.05, 0.4, 3))
    summary, trace = simulate(sc.with_rule("predictor-rebase").replace(trigger={"c0": 0.01, "c1": 0.05}, run={"seed": 3}))
    err = consensus_error(trace.x)
    assert row["events"] == summary["events_total"] > 0
    assert row["rms_error"] == pytest.approx(np.sqrt(np.mean(err[200:] ** 2)), rel=1e-12)
    assert row["final_error"] == err[-1]


def test_parallel_sweep_equals_serial_one():
    sc = load(SCENARIOS / "disturbed.toml").replace(run={"T": 2.0})
    sw = Sweep(sc, ("zero-input", "predictor-rebase"), (0.005, 0.02), (0.6,), (0.4,), (0, 1), (1.0, 2.0))
    assert len(sw.jobs()) == 2 + 2 * 2 * 2
    strip = lambda rows: [{k: v for k, v in r.items() if k != "seconds"} for r in rows]  # noqa: E731
    assert strip(execute(sw, processes=2)) == strip(execute(sw, processes=1))


def test_seed_ranges():
    assert parse_seeds("0-3,7") == (0, 1, 2, 3, 7)


def test_cli_sweep_writes_every_run_figures_and_table(tmp_path):
    out = tmp_path / "sw"
    res = etcnet("sweep", str(SCENARIOS / "paper.toml"), "--sigma", "0.01", "--T", "3",
                 "--rules", "zero-input,predictor-rebase", "--c0", "0.004,0.01,0.03",
                 "--seeds", "0-1", "--jobs", "2", "--levels", "1.2", "--out", str(out))
    assert res.returncode == 0, res.stderr
    rows = list(csv.DictReader((out / "runs.csv").open()))
    assert len(rows) == 2 + 2 * 3 * 2
    per = [r for r in rows if r["rule"] == "periodic"]
    assert [int(r["events"]) for r in per] == [6 * 300] * 2
    for name in ("pareto.png", "pareto-zero-input.png", "pareto-predictor-rebase.png", "table.md"):
        assert (out / name).stat().st_size > 0, name
    table = (out / "table.md").read_text()
    assert "| `predictor-rebase` |" in table and "[1.5, 3] s" in table
    assert table in res.stdout + "\n"


def test_cli_sweep_help_names_the_metric_and_bad_flags_are_named():
    res = etcnet("sweep", "--help")
    assert res.returncode == 0 and "RMS of the consensus error" in res.stdout and "window" in res.stdout
    bad = etcnet("sweep", str(SCENARIOS / "paper.toml"), "--seeds", "x-2")
    assert bad.returncode == 2 and "--seeds" in bad.stderr
    bad = etcnet("sweep", str(SCENARIOS / "paper.toml"), "--sigma", "-1")
    assert bad.returncode == 2 and "--sigma" in bad.stderr
    bad = etcnet("sweep", str(SCENARIOS / "paper.toml"), "--window", "5,50")
    assert bad.returncode == 2 and "--window" in bad.stderr


def test_reproduce_adds_predictor_rebase_and_the_disturbed_pareto_figure(tmp_path):
    import json

    res = etcnet("reproduce", "--out", str(tmp_path), timeout=300)
    assert res.returncode == 0, res.stderr
    table = json.loads((tmp_path / "table.json").read_text())["variants"]
    assert table["predictor-rebase"]["events_total"] == 0
    assert table["predictor-rebase"]["consensus_error_final"] == table["predictor-zoh"]["consensus_error_final"]
    report = (tmp_path / "report.md").read_text()
    assert "predictor-rebase" in report and "## Under disturbance" in report
    assert (tmp_path / "pareto_disturbed.png").stat().st_size > 0
