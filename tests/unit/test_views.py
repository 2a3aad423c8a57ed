"""The dashboard at any N: one common step, lines under 160 characters, a table that fits 24 rows."""

import io

import numpy as np
import pytest
from rich.console import Console

from protocol.reference import consensus_error, simulate
from supervisor.runfolder.result import COLLAPSE_ABOVE
from supervisor.view.dashboard import LINE_MAX, View


def _tel(step: int, x, **counts) -> dict:
    base = {"events": 0, "late": 0, "gaps": 0, "refetched": 0, "overruns": 0, "rejected": {}}
    return {"step": step, "x": list(x), **base, **counts}


def test_consensus_error_is_of_one_common_step(paper):
    _, tr = simulate(paper)
    v = View(paper.N, paper.run.h, paper.run.T)
    v.alive.update(range(1, paper.N + 1))
    for s in (1535, 1540, 1545):
        for i in range(1, paper.N + 1):
            if i == 6 and s == 1545:
                continue  # agent 6 lags one telemetry instant behind
            v.update(i, _tel(s, tr.x[s, i - 1]))
    assert v.common[0] == 1540
    assert v.consensus_error() == pytest.approx(float(consensus_error(tr.x[1540])), rel=1e-12)
    # what mixing each agent's latest state would give: visibly different
    mixed = np.array([tr.x[1545, i] for i in range(5)] + [tr.x[1540, 5]])
    assert abs(float(consensus_error(mixed)) - v.consensus_error()) > 1e-6
    v.update(6, _tel(1545, tr.x[1545, 5]))
    assert v.common[0] == 1545
    assert v.consensus_error() == pytest.approx(float(consensus_error(tr.x[1545])), rel=1e-12)
    assert "err@15.45" in v.line()


def _busy_view(N: int, rng, big: bool) -> View:
    v = View(N, 0.01, 200.0, clock=iter(np.arange(0.0, 1e6, 7.3)).__next__)
    v.alive.update(range(1, N + 1))
    for i in range(1, N + 1):
        hi = 10**7 if big else 50
        v.update(i, _tel(int(rng.integers(0, 20000)), rng.normal(size=2),
                         events=int(rng.integers(0, hi)), late=int(rng.integers(0, hi)),
                         gaps=int(rng.integers(0, hi)), refetched=int(rng.integers(0, hi)),
                         overruns=int(rng.integers(0, hi)), rejected={"bad": int(rng.integers(0, hi))}))
    v.alive.discard(N)  # one lost agent
    return v


@pytest.mark.parametrize("N", [1, 6, 30, 100, 1000])
@pytest.mark.parametrize("big", [False, True])
def test_plain_line_stays_under_160_characters(N, big):
    rng = np.random.default_rng(N)
    line = _busy_view(N, rng, big).line()
    assert len(line) < LINE_MAX, line
    assert f"alive {N - 1}/{N}" in line and "eta" in line and "events" in line


@pytest.mark.parametrize("width", [80, 120])
def test_table_fits_24_rows_at_100_agents(width):
    rng = np.random.default_rng(0)
    v = _busy_view(100, rng, big=False)
    con = Console(file=io.StringIO(), width=width, force_terminal=False)
    con.print(v.table())
    text = con.file.getvalue()
    assert len(text.splitlines()) <= 24, text
    assert "alive 99/100" in text and "all 100" in text and "eta" in text and "…" not in text
    # the lost agent and the agent with the most overruns are among the rows
    worst = max(range(1, 101), key=lambda i: v.counts["overruns"][i])
    assert 100 in v.rows() and worst in v.rows()
    assert f"\n│ {worst:>7} │" in text or f"│ {worst:>7} │" in text


def test_table_shows_every_agent_up_to_the_collapse():
    v = View(COLLAPSE_ABOVE, 0.01, 20.0)
    assert v.rows() == list(range(1, COLLAPSE_ABOVE + 1))


def test_progress_and_eta_from_the_clock():
    now = [100.0]
    v = View(2, 0.01, 20.0, clock=lambda: now[0])
    v.update(1, _tel(0, [0, 0]))
    v.update(2, _tel(0, [0, 0]))
    now[0] = 105.0
    for i in (1, 2):
        v.update(i, _tel(500, [1, 1]))  # t = 5 s of 20 after 5 s of wall time
    assert "wall 5.0s eta 15.0s" in v.progress()
    assert " 25%" in v.progress() and "[##" in v.progress()


def test_consensus_figure_shows_a_network_equal_to_its_reference():
    """The network's line is not hidden under the reference's when they are equal."""
    from supervisor.runfolder.figures import consensus_figure

    t = np.arange(5) * 0.1
    err = np.exp(-t)
    fig = consensus_figure({"network": (t, err), "reference": (t, err.copy()),
                            "other": (t, 2 * err)}, "title")
    lines = fig.axes[0].get_lines()
    assert [ln.get_linestyle() for ln in lines] == ["-", "--", ":"]
    assert lines[0].get_linewidth() > lines[1].get_linewidth()
    assert [ln.get_label() for ln in lines] == ["network", "reference (identical to network)", "other"]
