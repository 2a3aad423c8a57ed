"""The endings not covered elsewhere: an agent dead before the start, an unexpected exception.

Each writes ``summary.json`` and ``report.md`` saying how the run ended, prints one line on
stderr (the traceback only with ``--debug``), exits with the README's code and leaves no agent.
"""

import json
import os
import subprocess
import sys

import pytest

from transport.settings import agent_user
from supervisor.credentials import make_secrets
from tests.lib.runs import LIMITS, REPO, SCENARIOS, agent_pids, assert_gone

pytestmark = pytest.mark.slow
PAPER = str(SCENARIOS / "paper.toml")


def _etcnet_run(out, *extra, env=None):
    return subprocess.run([sys.executable, "-m", "supervisor", "run", PAPER, "--scale", "4",
                           "--out", str(out), *extra], cwd=REPO, capture_output=True, text=True,
                          timeout=LIMITS.run, env={**os.environ, **(env or {})})


def _one_line(err: str) -> str:
    err = err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    return err


def test_an_agent_dead_before_the_start_ends_agent_died_exit_5(tmp_path):
    """A stale credentials folder without agent 3's file: agent 3 exits at once (it cannot
    read its credentials), the five others have joined or are joining."""
    secrets = make_secrets(tmp_path / "secrets", 6)
    secrets.cred(agent_user(3)).unlink()
    out = tmp_path / "run"
    res = _etcnet_run(out, "--secure", str(secrets.folder))
    err = _one_line(res.stderr)
    print(f"\nagent dead before the start: exit {res.returncode}: {err}")
    assert res.returncode == 5, (res.returncode, err)
    assert "an agent process exited before the start" in err and "{3: " in err, err
    s = json.loads((out / "summary.json").read_text())
    assert (s["ending"], s["exit_code"]) == ("agent_died", 5)
    assert s["agent_status"][2] == "died" and s["agent_lifecycle"][2] == "died", s["agent_status"]
    assert "lost" not in s["agent_status"], s["agent_status"]  # the others were stopped
    report = (out / "report.md").read_text()
    assert "**Not started: an agent process exited before the start**" in report
    assert "Exit code 5." in report
    pids = agent_pids(out)
    assert len(pids) == 6
    assert_gone(pids.values())


@pytest.mark.parametrize("debug", [False, True], ids=["plain", "debug"])
def test_an_unexpected_exception_ends_error_exit_1(tmp_path, debug):
    """The documented test hook ETCNET_TEST_FAULT=monitor raises inside the supervisor once
    the run has started."""
    out = tmp_path / "run"
    res = _etcnet_run(out, *(["--debug"] if debug else []), env={"ETCNET_TEST_FAULT": "monitor"})
    assert res.returncode == 1, res.stderr
    first, *rest = res.stderr.strip().splitlines()
    assert first == ("etcnet: Ended by an unexpected error: RuntimeError: injected fault "
                     "(ETCNET_TEST_FAULT=monitor)"), res.stderr
    if debug:
        assert rest and rest[0].startswith("Traceback") and "injected fault" in rest[-1], rest
    else:
        assert rest == [], res.stderr
    s = json.loads((out / "summary.json").read_text())
    assert (s["ending"], s["exit_code"]) == ("error", 1)
    assert "RuntimeError: injected fault" in s["ending_detail"]
    assert s["agents_lost"] == [] and s["agent_status"] == ["stopped"] * 6, s["agent_status"]
    report = (out / "report.md").read_text()
    assert "**Ended by an unexpected error**: RuntimeError: injected fault" in report
    assert "Traceback" in (out / "log.txt").read_text()  # always in the log
    pids = agent_pids(out)
    assert len(pids) == 6
    assert_gone(pids.values())
