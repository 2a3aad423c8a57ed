"""Faults: the supervisor killed, the router killed and restarted, an agent killed and restarted."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from tests.lib.runs import (LIMITS, REPO, SCENARIOS, agent_pids, assert_gone, jsonl_has,
                            telemetry_past, wait_for)

pytestmark = pytest.mark.slow


def _gone(pids) -> bool:
    try:
        assert_gone(pids)
    except AssertionError:
        return False
    return True


def test_sigkill_of_the_supervisor_stops_every_agent_it_launched_at_once(tmp_path, capsys):
    """The kernel tells a launched agent its parent died (PR_SET_PDEATHSIG): it stops at once,
    not after the liveliness grace, which is for a supervisor cut off by the network."""
    out, grace = tmp_path / "run", 5.0
    sup = subprocess.Popen([sys.executable, "-m", "supervisor", "run", str(SCENARIOS / "paper.toml"),
                            "--scale", "1", "--out", str(out), "--supervisor-grace", str(grace)],
                           cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    try:
        wait_for(telemetry_past(out, 100), LIMITS.start, "telemetry past step 100")
        pids = list(agent_pids(out).values())
        assert len(pids) == 6
        sup.send_signal(signal.SIGKILL)
        killed = time.monotonic()
        sup.wait(timeout=LIMITS.event)
        wait_for(lambda: _gone(pids), LIMITS.event, "every agent gone")
        took = time.monotonic() - killed
    finally:
        sup.kill()
        for pid in agent_pids(out).values():
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    with capsys.disabled():
        print(f"\nsupervisor SIGKILL: every agent gone after {took:.2f} s (grace {grace:g} s)")
    assert took < grace, f"agents stopped after {took:.2f} s, as late as the grace"
    logs = "".join(p.read_text() for p in (out / "agents").glob("*.log"))
    assert len(list((out / "agents").glob("*.log"))) == 6
    assert "Traceback" not in logs, logs[-2000:]


def _router(port: int) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-m", "supervisor", "router", "-l",
                             f"tcp/127.0.0.1:{port}"], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    # it prints its listening line once the session is open
    assert "listening" in proc.stdout.readline()
    return proc


def test_router_killed_and_restarted_every_gap_refetched(tmp_path, capsys):
    from transport.config import free_port

    port, out = free_port(), tmp_path / "run"
    routers = [_router(port)]
    sup = subprocess.Popen([sys.executable, "-m", "supervisor", "run", str(SCENARIOS / "paper.toml"),
                            "--scale", "1", "--out", str(out), "-e", f"tcp/127.0.0.1:{port}"],
                           cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    try:
        # the paper's example fires most of its events between t = 12 s and t = 19 s
        wait_for(telemetry_past(out, 1250), LIMITS.start, "telemetry past step 1250")
        routers[0].send_signal(signal.SIGKILL)
        routers[0].wait(timeout=LIMITS.event)
        wait_for(jsonl_has(out / "lifecycle.jsonl", router="lost"), LIMITS.event,
                 "the outage in the supervisor's lifecycle.jsonl")
        time.sleep(0.5)  # the outage itself: records published now are lost
        routers.append(_router(port))
        assert sup.wait(timeout=LIMITS.run) == 0
    finally:
        for p in [sup, *routers]:
            p.kill()
    s = json.loads((out / "summary.json").read_text())
    assert len(s["router_outages"]) == 1 and s["router_outages"][0]["seconds"] > 0.4
    assert s["agents_lost"] == [] and s["final_step"] == 2000
    assert sum(s["gaps"]) > 0, "no record was published during the outage: the test saw nothing"
    assert sum(s["unrecovered"]) == 0 and sum(s["refetched"]) == sum(s["gaps"])
    assert s["consensus_error_final"] < 1e-2
    report = (out / "report.md").read_text()
    assert "Router outage" in report and f"sequence gaps seen by receivers {sum(s['gaps'])}" in report
    for i in range(1, 7):  # each agent says so on its own output, as a hand-started one would
        said = (out / "agents" / f"agent-{i}.log").read_text()
        lost = said.find("router lost")
        assert lost >= 0 and "router here" in said[lost:], f"agent {i}: {said[-600:]}"
    with capsys.disabled():
        print(f"\nrouter outage {s['router_outages'][0]['seconds']:.2f} s: gaps {sum(s['gaps'])}, "
              f"refetched {sum(s['refetched'])}, late {sum(s['late_records'])}, final consensus error "
              f"{s['consensus_error_final']:.3e} (reference {s['reference']['consensus_error_final']:.3e})")


def test_kill_9_with_restart_agent_back_within_2_s_and_consensus(tmp_path, capsys):
    out = tmp_path / "run"
    sup = subprocess.Popen([sys.executable, "-m", "supervisor", "run", str(SCENARIOS / "paper.toml"),
                            "--scale", "1", "--out", str(out), "--restart"],
                           cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    try:
        wait_for(telemetry_past(out, 1250), LIMITS.start, "telemetry past step 1250")
        victim = agent_pids(out)[5]
        os.kill(victim, signal.SIGKILL)
        wait_for(jsonl_has(out / "lifecycle.jsonl", agent=5, **{"from": "restarting", "to": "running"}),
                 2.0, "agent 5 back (restarting -> running) within 2 s", poll=0.005)
        assert sup.wait(timeout=LIMITS.run) == 0
    finally:
        sup.kill()
    s = json.loads((out / "summary.json").read_text())
    assert s["final_step"] == 2000 and s["agents_lost"] == []
    (r,) = s["restarts"]
    assert r["agent"] == 5 and r["back_after_s"] < 2.0 and r["first_record_after_s"] < 2.0
    assert r["checkpoint_step"] <= r["resumed_step"]
    assert s["consensus_error_final"] < 1e-2
    # the others' records: none lost, not even those sent to agent 5 while it was down
    assert sum(s["unrecovered"]) == 0
    # its neighbours saw only records with new sequence numbers: nothing rejected anywhere
    assert s["rejected"] == {}
    assert all(s["steps_done"][i] == 2000 for i in range(6))
    assert "**Restart**: agent 5" in (out / "report.md").read_text()
    with capsys.disabled():
        print(f"\nrestart: agent 5 back after {r['back_after_s']:.3f} s, first record after "
              f"{r['first_record_after_s']:.3f} s; checkpoint step {r['checkpoint_step']}, resumed "
              f"at {r['resumed_step']}; final consensus error {s['consensus_error_final']:.3e} "
              f"(reference {s['reference']['consensus_error_final']:.3e})")
