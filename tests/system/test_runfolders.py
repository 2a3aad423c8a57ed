"""Run folders: no run written over another, reports that render, views of 100 agents, progress bars."""

import csv
import json
import os
import pty
import subprocess
import sys

import pytest
from markdown_it import MarkdownIt

from devkit.graphs import random_scenario_text
from supervisor.runfolder.files import fresh_folder
from tests.lib.runs import REPO, SCENARIOS, etcnet


def _tables(markdown: str) -> list[list[list[str]]]:
    """Every table of a Markdown text as rows of cell texts, as markdown-it renders them."""
    tokens = MarkdownIt("commonmark").enable("table").parse(markdown)
    tables, row, cell = [], None, None
    for tok in tokens:
        if tok.type == "table_open":
            tables.append([])
        elif tok.type == "tr_open":
            row = []
        elif tok.type in ("th_open", "td_open"):
            cell = []
        elif tok.type == "inline" and cell is not None:
            cell.append(tok.content)
        elif tok.type in ("th_close", "td_close"):
            row.append("".join(cell))
            cell = None
        elif tok.type == "tr_close":
            tables[-1].append(row)
    return tables


def test_run_refuses_an_existing_run_folder(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    (out / "log.txt").write_text("[   0.000s] run old\n")
    res = etcnet("run", str(SCENARIOS / "paper.toml"), "--out", str(out))
    assert res.returncode == 2
    assert f"--out {out}: the folder already holds files" in res.stderr and "--overwrite" in res.stderr
    assert (out / "log.txt").read_text() == "[   0.000s] run old\n"  # untouched
    other = tmp_path / "photos"
    other.mkdir()
    (other / "cat.jpg").write_bytes(b"\xff\xd8")
    res = etcnet("run", str(SCENARIOS / "paper.toml"), "--out", str(other), "--overwrite")
    assert res.returncode == 2 and "holds something else" in res.stderr
    assert (other / "cat.jpg").exists()


def test_overwrite_empties_only_etcnet_output(tmp_path):
    out = tmp_path / "run"
    (out / "agents").mkdir(parents=True)
    (out / "events.jsonl").write_text('{"agent": 1}\n')
    (out / "agents" / "agent-1.log").write_text("old\n")
    assert fresh_folder(out, overwrite=True) == out
    assert list(out.iterdir()) == []
    assert fresh_folder(tmp_path / "new" / "deeper", overwrite=False).is_dir()


@pytest.mark.slow
def test_reproduce_writes_a_fresh_folder_and_tables_that_render(tmp_path):
    tracked = (REPO / "docs" / "reproduce" / "report.md").read_text()
    res = subprocess.run([sys.executable, "-m", "supervisor", "reproduce"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert (REPO / "docs" / "reproduce" / "report.md").read_text() == tracked
    made = list((tmp_path / "runs").glob("*-reproduce/report.md"))
    assert len(made) == 1
    assert res.stdout.strip() == f"wrote {made[0].relative_to(tmp_path)}"  # no bar on a pipe
    table = json.loads((made[0].parent / "table.json").read_text())["variants"]
    tables = _tables(made[0].read_text())   # the events table first, then the disturbed one
    assert tables and all(len(r) == len(t[0]) for t in tables for r in t)
    rows = tables[0]
    head = rows[0]
    assert head[:2] == ["agent", "zero-input"]
    err = next(r for r in rows if "δ(T)" in r[0])
    for key, cell in zip(head[1:], err[1:]):
        if key in table:  # the paper's columns have no error
            assert float(cell) == pytest.approx(table[key]["consensus_error_final"], rel=1e-2)
    total = next(r for r in rows if r[0] == "total")
    assert [int(c) for c in total[1:len(table) + 1]] == [v["events_total"] for v in table.values()]


@pytest.fixture(scope="module")
def hundred(tmp_path_factory):
    from tests.lib.synthetic import write_run

    return write_run(tmp_path_factory.mktemp("n100") / "run", N=100, T=5.0)


@pytest.mark.slow
def test_hundred_agents_report_collapses_with_the_full_table_beside(hundred):
    summary = json.loads((hundred / "summary.json").read_text())
    tables = _tables((hundred / "report.md").read_text())
    rows = tables[0]
    assert rows[0][:2] == ["agent", "events"] and all(len(r) == 12 for r in rows)
    assert len(rows) == 1 + 5 + 1 + 5 and rows[6][0] == "90 more"
    shown = [int(r[0]) for r in rows[1:6] + rows[7:]]
    ev = summary["events"]
    # without late records or overruns, worst is most events: the five busiest, then the five idlest
    assert sorted((ev[i - 1] for i in shown[:5]), reverse=True) == sorted(ev, reverse=True)[:5]
    assert sorted(ev[i - 1] for i in shown[5:]) == sorted(ev)[:5]
    with (hundred / "agents.csv").open() as f:
        full = list(csv.DictReader(f))
    assert [int(r["events"]) for r in full] == ev and len(full) == 100
    for name in ("errors.png", "states.png", "raster.png", "run.mcap"):
        assert (hundred / name).stat().st_size > 10_000, name


@pytest.mark.slow
def test_hundred_agents_replay_lines_stay_short(hundred, tmp_path):
    res = etcnet("replay", str(hundred), "--out", str(tmp_path / "again"))
    assert res.returncode == 0, res.stderr
    dash = (tmp_path / "again" / "dashboard.log").read_text().splitlines()
    assert len(dash) >= 5 and max(len(line) for line in dash) < 160
    assert "alive 100/100" in dash[-1] and "err@5.00" in dash[-1]


@pytest.mark.slow
def test_progress_bar_on_a_terminal_only(tmp_path):
    sc = tmp_path / "big.toml"
    sc.write_text(random_scenario_text(30, 20.0))  # 30 agents x 2000 steps: a long simulation
    argv = [sys.executable, "-m", "supervisor", "simulate", str(sc), "--rule", "zero-input"]
    piped = subprocess.run(argv, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert piped.returncode == 0 and piped.stdout.startswith("random30 [zero-input")
    assert "simulate random30" not in piped.stdout + piped.stderr
    parent, child = pty.openpty()
    proc = subprocess.Popen(argv, cwd=REPO, stdout=child, stderr=child,
                            env={**os.environ, "COLUMNS": "100"})
    os.close(child)
    seen = b""
    while True:
        try:
            chunk = os.read(parent, 4096)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        seen += chunk
    assert proc.wait(timeout=300) == 0
    os.close(parent)
    text = seen.decode(errors="replace")
    assert "simulate random30 (N = 30)" in text and "2000/2000" in text
