"""Join-time checks and the endings before the start: each writes the run folder."""

import json
import subprocess
import sys

import pytest

from protocol.fingerprint import fingerprint
from protocol.scenario import load
from supervisor.session import free_port
from tests.conftest import LIMITS, REPO, SCENARIOS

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


def test_an_agent_with_another_scenario_is_refused_by_name_with_both_hashes(tmp_path):
    other = tmp_path / "paper-T10.toml"
    other.write_text(PAPER.read_text().replace("T = 20.0", "T = 10.0"))
    ours, theirs = fingerprint(load(PAPER)), fingerprint(load(other))
    assert ours != theirs
    port, run, out = free_port(), "join1", tmp_path / "run"
    endpoint = f"tcp/127.0.0.1:{port}"
    sup = subprocess.Popen([sys.executable, "-m", "supervisor", "run", str(PAPER), "--external",
                            "--run-id", run, "-l", endpoint, "--out", str(out), "--scale", "4"],
                           cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    agents = [subprocess.Popen([sys.executable, "-m", "agent", str(other if i == 3 else PAPER),
                                "--id", str(i), "--run", run, "-e", endpoint], cwd=REPO,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
              for i in range(1, 7)]
    try:
        _, err = sup.communicate(timeout=LIMITS.run)
        codes = [a.wait(timeout=LIMITS.event) for a in agents]
    finally:
        for p in [sup, *agents]:
            p.kill()
    assert sup.returncode == 3, err
    assert "agent 3" in err and ours in err and theirs in err and "Traceback" not in err, err
    assert codes == [0] * 6  # every agent stopped by the supervisor, none left waiting
    s = json.loads((out / "summary.json").read_text())
    assert s["ending"] == "refused" and "agent 3" in s["refused"]
