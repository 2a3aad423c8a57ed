"""Join-time checks and the endings before the start: each writes the run folder."""

import json
import subprocess
import sys

import pytest

from protocol.fingerprint import fingerprint
from protocol.scenario import load
from transport.config import free_port
from tests.lib.runs import LIMITS, REPO, SCENARIOS, jsonl_has, odd_agent_out, wait_for

pytestmark = pytest.mark.slow
PAPER = SCENARIOS / "paper.toml"


def test_join_timeout_writes_the_run_folder_and_exits_5(tmp_path):
    out = tmp_path / "run"
    res = subprocess.run([sys.executable, "-m", "supervisor", "run", str(PAPER), "--external",
                          "--join-timeout", "1", "--out", str(out)], cwd=REPO, capture_output=True,
                         text=True, timeout=LIMITS.command)
    assert res.returncode == 5, res.stderr
    err = res.stderr.strip()
    assert "\n" not in err and "Traceback" not in err and "missing [1, 2, 3, 4, 5, 6]" in err, err
    s = json.loads((out / "summary.json").read_text())
    assert s["ending"] == "join_timeout" and s["exit_code"] == 5
    assert "Not started" in (out / "report.md").read_text()


@pytest.mark.parametrize("differs", ["run", "rule"])
def test_an_agent_with_another_scenario_is_refused_by_name_with_both_hashes(tmp_path, differs):
    """Agent 3 runs T = 10 (the [run] section differs) or rule zero-input: the refusal says which."""
    other = tmp_path / "paper-T10.toml"
    other.write_text(PAPER.read_text().replace("T = 20.0", "T = 10.0"))
    third = {"run": ([str(other)], load(other)),
             "rule": ([str(PAPER), "--rule", "zero-input"], load(PAPER).with_rule("zero-input"))}
    argv3, sc3 = third[differs]
    ours, theirs = fingerprint(load(PAPER)), fingerprint(sc3)
    assert ours != theirs
    out = tmp_path / "run"
    code, err, codes = odd_agent_out(PAPER, argv3, "join1", out)
    assert code == 3, err
    assert "agent 3" in err and ours in err and theirs in err and "Traceback" not in err, err
    said = {"run": "its [run];", "rule": "its rule zero-input (not predictor);"}[differs]
    assert said in err, err
    assert codes == [0] * 6  # every agent stopped by the supervisor, none left waiting
    # and each agent's own output says the start was refused, not only "stopped"
    said3 = (out.parent / "agent-3.out").read_text()
    assert "the supervisor stopped the run: start refused" in said3, said3
    s = json.loads((out / "summary.json").read_text())
    assert s["ending"] == "refused" and "agent 3" in s["refused"]


def test_a_stop_ends_agents_at_once_whatever_the_step_length(tmp_path):
    """Scale 0.001: one step is 10 s of wall time. SIGTERM to the supervisor right after the
    start: its stop must wake every agent out of its wait, not at the next boundary."""
    import signal
    import time

    port, run, out = free_port(), "longstep1", tmp_path / "run"
    endpoint = f"tcp/127.0.0.1:{port}"
    sup = subprocess.Popen([sys.executable, "-m", "supervisor", "run", str(PAPER), "--scale", "0.001",
                            "--run-id", run, "-l", endpoint, "--out", str(out)], cwd=REPO,
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        # the supervisor's lifecycle says when the start went out (a subscriber to the control
        # key, declared after the launch, could miss a start that forked agents make in 0.1 s)
        life = out / "lifecycle.jsonl"
        for agent in range(1, 7):
            wait_for(jsonl_has(life, agent=agent, to="running"), LIMITS.start, f"agent {agent} running")
        time.sleep(1.0)  # into the first 10 s step: every agent is waiting for its deadline
        sent = time.monotonic()
        sup.send_signal(signal.SIGTERM)
        _, err = sup.communicate(timeout=LIMITS.event)
        took = time.monotonic() - sent
    finally:
        sup.kill()
    summary = json.loads((out / "summary.json").read_text())
    stamps = {}  # seconds on the supervisor's log clock
    for line in (out / "log.txt").read_text().splitlines():
        t = float(line[1:line.index("s]")])
        if "interrupted (SIGTERM)" in line:
            stamps["stop"] = t
        elif ": summary at step" in line:
            stamps["last summary"] = t
    stopped_in = stamps["last summary"] - stamps["stop"]
    print(f"\nstep of 10 s: every summary {stopped_in:.3f} s after the stop, supervisor exited "
          f"{took:.2f} s after SIGTERM, agents {summary['agent_status']}")
    assert stopped_in < 1.0
    assert sup.returncode == 143, err  # the exit itself waits for the report (timed elsewhere)
    assert summary["agent_status"] == ["stopped"] * 6 and summary["steps_done"] == [0] * 6


def test_an_agent_started_by_hand_says_it_waits_for_its_router(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"  # nobody listens
    agent = subprocess.Popen([sys.executable, "-m", "agent", str(PAPER), "--id", "1", "--run", "w1",
                              "-e", endpoint], cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        line = agent.stdout.readline()  # the first line comes after 5 s of waiting
        assert agent.poll() is None  # still waiting, as documented for agents started by hand
    finally:
        agent.terminate()
        agent.wait(timeout=LIMITS.event)
    assert line.strip() == f"etcnet agent 1: waiting for the router at {endpoint}: 5 s", line
