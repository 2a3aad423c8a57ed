"""The delivery figures of a run folder (bench/deliveries.py), read from real files: every
delivery held against its receiver's deadline, and the deliveries by the records stamped at
their step (``by_burst``)."""

from __future__ import annotations

import json
import shutil
from collections import Counter
from pathlib import Path

import pytest

from agent.runtime import phase_offset
from bench.deliveries import BURST_TOP, by_burst, deliveries

PAPER = Path(__file__).resolve().parents[2] / "scenarios" / "paper.toml"
T0, SCALE, STEP = 1000.0, 4.0, 0.01 / 4.0  # the paper's h = 0.01 at scale 4


def deadline(receiver: int, stamp: int) -> float:
    # delay 1: a record stamped s is due at its receiver's boundary s + 1, at the receiver's phase
    return T0 + (stamp + 1) * STEP + phase_offset(receiver, 6) * STEP


def run_folder(tmp_path: Path) -> Path:
    """Agents 1, 2 and 3 of the paper fire at step 10 together, agent 4 alone at step 20;
    agent 5 receives each of them (one of step 10 late by 1 ms), agent 6 agent 4's on time."""
    shutil.copy(PAPER, tmp_path / "scenario.toml")
    (tmp_path / "summary.json").write_text(json.dumps({"t0": T0, "scale": SCALE}))
    steps = {1: [10], 2: [10], 3: [10], 4: [20], 5: [], 6: []}
    # pub_wall by sequence number; 0 is the record of t = 0
    pub = {j: [T0] + [T0 + s * STEP + 1e-4 for s in st] for j, st in steps.items()}
    recv = {5: [[1, 1, deadline(5, 10) - 1e-3, 0], [2, 1, deadline(5, 10) + 1e-3, 0],
                [3, 1, deadline(5, 10) - 2e-3, 0], [4, 1, deadline(5, 20) - 1e-3, 0]],
            6: [[4, 1, deadline(6, 20) - 5e-4, 0]]}
    lines = [json.dumps({"agent": j, "event_steps": steps[j], "pub_wall": pub[j],
                         "recv_wall": recv.get(j, []), "late": int(j == 5)}) for j in steps]
    (tmp_path / "agent_summaries.jsonl").write_text("\n".join(lines) + "\n")
    return tmp_path


def test_deliveries_are_held_against_each_receivers_deadline(tmp_path):
    d = deliveries(run_folder(tmp_path))
    assert (d["events"], d["deliveries"], d["after_deadline"], d["late"]) == (4, 5, 1, 1)
    assert d["lateness"]["max"] == pytest.approx(1.0)
    assert d["lateness"]["p50"] == pytest.approx(-1.0)


def test_by_burst_puts_a_delivery_under_the_records_of_its_own_step(tmp_path):
    # three records of step 10 (one after its deadline), two deliveries of step 20's one
    assert deliveries(run_folder(tmp_path))["by_burst"] == {1: [2, 0], 3: [3, 1]}


def test_by_burst_counts_the_largest_bursts_together():
    per_step = Counter({5: BURST_TOP + 3, 6: BURST_TOP, 7: 1})
    found = by_burst([5, 6, 6, 7], [0.001, -0.001, 0.002, -0.003], per_step)
    assert found == {1: [1, 0], BURST_TOP: [3, 2]}
