"""End-to-end runs with real agent processes over real Zenoh sessions."""

import json
import re
import signal
import subprocess
import sys
import time

import pytest

from tests.lib.runs import (LIMITS, REPO, SCENARIOS, agent_pids, assert_equal_to_reference, assert_gone,
                            etcnet, jsonl_has, lines, telemetry_past, wait_for)

pytestmark = pytest.mark.slow


def _run(tmp_path, scenario="paper.toml", *extra, timeout=LIMITS.run):
    out = tmp_path / "run"
    res = etcnet("run", str(SCENARIOS / scenario), "--scale", "4", "--out", str(out), *extra,
                 timeout=timeout)
    assert res.returncode == 0, res.stdout + res.stderr
    return out, json.loads((out / "summary.json").read_text())


@pytest.mark.parametrize("scenario", ["paper.toml", "disturbed.toml"])
def test_network_run_equals_reference_and_leaves_no_process(tmp_path, scenario):
    out, s = _run(tmp_path, scenario)
    assert_equal_to_reference(s)
    assert s["messages"] == s["events_total"] + 6
    assert s["agents_lost"] == [] and s["rejected"] == {}
    pids = agent_pids(out)
    assert len(pids) == 6
    assert_gone(pids.values())
    events = lines(out / "events.jsonl")
    assert len(events) == s["events_total"] + 6
    for name in ("report.md", "states.png", "errors.png", "raster.png", "consensus.png",
                 "telemetry.jsonl", "dashboard.log"):
        assert (out / name).exists(), name


def test_rt_priority_run_equals_reference(tmp_path):
    # etcnet run --rt-priority: the records' path under SCHED_FIFO (every agent's transport
    # threads, the supervisor's Zenoh threads), same results
    out, s = _run(tmp_path, "paper.toml", "--rt-priority", "5")
    assert_equal_to_reference(s)
    assert s["agents_lost"] == []
    for i in range(1, 7):
        log = (out / "agents" / f"agent-{i}.log").read_text()
        assert re.search(r"real-time phase: [1-9]\d* transport threads under SCHED_FIFO at "
                         r"priority 5, the sender at 4", log), log
    assert re.search(r"[1-9]\d* Zenoh threads under SCHED_FIFO at priority 5",
                     (out / "log.txt").read_text())


def test_rt_priority_is_refused_for_external_agents(tmp_path):
    res = etcnet("run", "--external", "--rt-priority", "5", "--out", str(tmp_path / "run"), timeout=60)
    assert res.returncode == 2
    assert "--rt-priority: only for the agents this supervisor starts" in res.stderr, res.stderr


def test_predictor_zoh_network_equals_reference(tmp_path):
    out, s = _run(tmp_path, "paper.toml", "--rule", "predictor-zoh")
    assert_equal_to_reference(s)
    assert s["events_total"] == 0


def _start(tmp_path, *extra):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "supervisor", "run", str(SCENARIOS / "paper.toml"),
                             "--scale", "4", "--out", str(out), *extra], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return out, proc


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_mid_run_stops_everyone_and_writes_the_run_folder(tmp_path, sig):
    out, proc = _start(tmp_path)
    try:
        wait_for(telemetry_past(out, 400), LIMITS.start, "telemetry past step 400")
        pids = agent_pids(out)
        sent = time.monotonic()
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=LIMITS.event)
        took = time.monotonic() - sent
    finally:
        proc.kill()
    print(f"\n{sig.name}: supervisor exited {took:.2f} s after the signal, code {proc.returncode}")
    assert took < 10.0 and proc.returncode == 128 + sig
    s = json.loads((out / "summary.json").read_text())
    assert (s["ending"], s["signal"], s["interrupted"]) == ("interrupted", sig.name, True)
    assert 390 <= s["final_step"] < 2000  # one agent past 400, the others within a step or two
    assert s["agents_lost"] == [] and s["agent_status"] == ["stopped"] * 6, s["agent_status"]
    report = (out / "report.md").read_text()
    assert f"Interrupted** ({sig.name})" in report and "| lost |" not in report
    # held against the reference at the step it stopped at, not at T
    at = s["reference_at_stop"]
    assert at["step"] == s["final_step"] and sum(at["events"]) <= s["reference"]["events_total"]
    assert f"consensus error at the last step {at['step']}" in report, report
    assert f"reference at that step {at['consensus_error']:.6e}" in report
    assert err.strip().count("\n") == 0 and "Traceback" not in err and sig.name in err, err
    recorded = [json.loads(x) for x in lines(out / "events.jsonl")]
    assert len(recorded) >= 6  # at least every t = 0 record
    assert sum(1 for r in recorded if r["step"] > 0) == s["events_total"]
    assert_gone(pids.values())


def test_kill_9_of_one_agent_is_logged_within_a_second(tmp_path):
    out, proc = _start(tmp_path)
    try:
        wait_for(telemetry_past(out, 200), LIMITS.start, "telemetry past step 200")
        pids = agent_pids(out)
        killed = time.monotonic()
        import os
        os.kill(pids[6], signal.SIGKILL)
        wait_for(jsonl_has(out / "lifecycle.jsonl", agent=6, to="lost"), LIMITS.event,
                 "agent 6 lost in the supervisor's lifecycle.jsonl", poll=0.005)
        noticed = time.monotonic() - killed
        print(f"\nkill -9 of agent 6: AGENT LOST logged {noticed:.3f} s after the kill")
        assert noticed < 1.0, noticed
        proc.wait(timeout=LIMITS.run)
        assert proc.returncode == 4  # reached T with an agent lost
    finally:
        proc.kill()
    s = json.loads((out / "summary.json").read_text())
    assert s["agents_lost"] == [6] and s["ending"] == "lost"
    assert "lost" in (out / "report.md").read_text()
    assert s["steps_done"][:5] == [2000] * 5
    assert_gone(pids.values())


def test_predictor_rebase_network_with_noise_equals_reference(tmp_path):
    out, s = _run(tmp_path, "disturbed.toml", "--rule", "predictor-rebase")
    assert s["rule"] == "predictor-rebase" and s["events_total"] > 0
    assert_equal_to_reference(s)
