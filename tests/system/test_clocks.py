"""Clock offsets are measured at start; one beyond the tolerance refuses the start."""

import json
import re
import subprocess
import sys

import pytest

from transport.config import free_port
from tests.lib.runs import REPO, SCENARIOS, assert_gone

pytestmark = pytest.mark.slow


def _agents(run: str, endpoint: str, offsets: dict[int, float]) -> list[subprocess.Popen]:
    scenario = str(SCENARIOS / "paper.toml")
    return [subprocess.Popen([sys.executable, "-m", "agent", scenario, "--id", str(i), "--run", run,
                              "-e", endpoint, "--clock-offset", str(offsets.get(i, 0.0))],
                             cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            for i in range(1, 7)]


def test_an_agent_clock_off_by_more_than_the_tolerance_refuses_the_start(tmp_path):
    port, run = free_port(), "clocks1"
    endpoint = f"tcp/127.0.0.1:{port}"
    out = tmp_path / "run"
    sup = subprocess.Popen([sys.executable, "-m", "supervisor", "run", str(SCENARIOS / "paper.toml"),
                            "--external", "--run-id", run, "-l", endpoint, "--scale", "4",
                            "--out", str(out)], cwd=REPO, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    agents = _agents(run, endpoint, {3: 0.05})
    try:
        _, err = sup.communicate(timeout=90)
        assert sup.returncode == 3, err
        for a in agents:  # they were told to stop
            assert a.wait(timeout=30) == 0
    finally:
        for p in [sup, *agents]:
            p.kill()
    m = re.search(r"agent 3 on host \S+: clock offset ([+-][\d.]+) ms", err)
    assert m and abs(float(m.group(1)) - 50.0) < 1.0, err
    assert "agent 1 " not in err and "agent 2 " not in err
    s = json.loads((out / "summary.json").read_text())
    assert "agent 3" in s["refused"] and not s["final_step"]  # never started
    clocks = s["clocks"]
    assert abs(clocks["3"]["offset"] - 0.05) < clocks["3"]["rtt"] / 2 + 1e-3
    # the others share this machine's clock: their offsets are within their round trips
    for i in ("1", "2", "4", "5", "6"):
        if i in clocks:
            assert abs(clocks[i]["offset"]) <= clocks[i]["rtt"] / 2 + 1e-4, clocks[i]
    assert "Start refused" in (out / "report.md").read_text()
    assert_gone([a.pid for a in agents])
