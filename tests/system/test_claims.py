"""Ids claimed at the join, with real processes: agents started with ``--id auto`` against an
external supervisor (``etcnet run --external``), as an orchestrator starts replicas.

The agents are forked by a fork server of the test's own (agent/forkserver.py through
supervisor/run/launcher.py), the cheap way to start 100 real agent processes at once; each is
a separate process with its own Zenoh session, as under ``docker compose --scale``.
"""

import json
import os
import re
import signal
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import pytest

from devkit.graphs import random_scenario_text
from supervisor.run.launcher import Launcher
from tests.lib.runs import (LIMITS, REPO, SCENARIOS, assert_equal_to_reference, assert_gone, etcnet,
                            jsonl_has, lines, telemetry_past, wait_for)
from transport.config import free_port

pytestmark = pytest.mark.slow
PAPER = str(SCENARIOS / "paper.toml")
GRANTED = re.compile(r"agent (\d+): id granted to \S+ pid (\d+)")


class Run:
    """An external supervisor on its own router and the agents the test forks for it."""

    def __init__(self, tmp: Path, run_id: str, scenario: str = PAPER, scale: str = "4") -> None:
        self.tmp, self.run_id, self.scenario, self.scale = tmp, run_id, scenario, scale
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.out = tmp / "run"
        self.launcher = Launcher(tmp / "agents")
        self.sup: subprocess.Popen | None = None
        self.router: subprocess.Popen | None = None
        self.slots = 0

    def route(self) -> None:
        """A router of its own (``etcnet router``), for agents that come before the supervisor."""
        self.router = subprocess.Popen([sys.executable, "-m", "supervisor", "router", "-l",
                                        self.endpoint], cwd=REPO, stdout=subprocess.PIPE,
                                       stderr=subprocess.STDOUT, text=True)
        assert "listening" in self.router.stdout.readline()

    def supervise(self, *extra: str) -> None:
        session = ["-e" if self.router else "-l", self.endpoint]  # else its session is the router
        self.sup = subprocess.Popen(
            [sys.executable, "-m", "supervisor", "run", self.scenario, "--external", "--run-id",
             self.run_id, *session, "--scale", self.scale, "--out", str(self.out), *extra],
            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

    def agent_argv(self, *extra: str) -> list[str]:
        return [self.scenario, "--id", "auto", "--run", self.run_id, "-e", self.endpoint,
                "--parent", str(os.getpid()), *extra]

    def agents(self, count: int, *extra: str) -> list[int]:
        """Fork ``count`` agents with ``--id auto`` at once; their log slots."""
        first = self.slots + 1
        self.slots += count
        for slot in range(first, self.slots + 1):
            self.launcher.spawn(slot, self.agent_argv(*extra))
        return list(range(first, self.slots + 1))

    def log(self, slot: int) -> Path:
        return self.tmp / "agents" / f"agent-{slot}.log"

    def granted(self, slot: int) -> int | None:
        """The id the agent of ``slot`` says it was granted."""
        for line in lines(self.log(slot)):
            m = re.search(r"id (\d+) granted by the supervisor", line)
            if m:
                return int(m.group(1))
        return None

    def finish(self) -> dict:
        _, err = self.sup.communicate(timeout=LIMITS.run + 2 * self.launcher_count())
        assert self.sup.returncode == 0, err
        return json.loads((self.out / "summary.json").read_text())

    def launcher_count(self) -> int:
        return len(self.launcher.procs)

    def close(self) -> None:
        for proc in (self.sup, self.router):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
        pids = [p.pid for p in self.launcher.procs.values()]
        self.launcher.shutdown(LIMITS.event)
        assert_gone(pids)


@contextmanager
def external_run(tmp_path, run_id, **kw):
    run = Run(tmp_path, run_id, **kw)
    try:
        yield run
    finally:
        run.close()


def _grants(out: Path) -> dict[int, list[int]]:
    """Pids to which the supervisor granted each id (its log.txt)."""
    by: dict[int, list[int]] = {}
    for line in lines(out / "log.txt"):
        m = GRANTED.search(line)
        if m:
            by.setdefault(int(m.group(1)), []).append(int(m.group(2)))
    return by


def test_a_hundred_agents_claiming_at_once_get_every_id_once_and_equal_the_reference(tmp_path,
                                                                                    capsys):
    scenario = tmp_path / "random100.toml"
    # c1 0.05: about 90 events in the 200 steps (c1 0.6 has none this early)
    scenario.write_text(random_scenario_text(100, 2.0, seed=3).replace("c1 = 0.6", "c1 = 0.05"))
    # scale 0.25: 100 agents on 2 shared cores; a short run (200 steps) is enough to be exact
    with external_run(tmp_path, "claims100", scenario=str(scenario), scale="0.25") as run:
        run.supervise()
        slots = run.agents(100)
        s = run.finish()
        grants = _grants(run.out)
        said = {slot: run.granted(slot) for slot in slots}
        codes = {a: p.proc.wait(timeout=LIMITS.event) for a, p in run.launcher.procs.items()}
    assert sorted(grants) == list(range(1, 101)) and all(len(v) == 1 for v in grants.values())
    assert sorted(said.values()) == list(range(1, 101))  # every agent got its own, once
    assert s["claims"] == {"granted": 100, "refused": {}}
    assert set(codes.values()) == {0}
    assert s["agents_lost"] == [] and s["agent_status"] == ["complete"] * 100
    assert_equal_to_reference(s, steps=200)
    with capsys.disabled():
        print(f"\n100 agents --id auto: ids 1..100 once each; late {sum(s['late_records'])}, "
              f"events {s['events_total']} (reference {s['reference']['events_total']}), load "
              f"{open('/proc/loadavg').read().split()[0]}")


def test_an_agent_with_a_live_agents_id_is_refused_and_the_run_goes_on(tmp_path):
    # scale 1: 20 s of run, room for a fresh interpreter to start and be refused meanwhile
    with external_run(tmp_path, "claimsdup", scale="1") as run:
        run.supervise()
        run.agents(6)
        wait_for(telemetry_past(run.out, 100), LIMITS.start, "the run past step 100")
        res = etcnet("agent", PAPER, "--id", "3", "--run", run.run_id, "-e", run.endpoint,
                     timeout=LIMITS.command)
        s = run.finish()
    err = res.stderr.strip()
    assert res.returncode == 2 and "\n" not in err and "Traceback" not in err, err
    assert "--id 3: agent 3 of run claimsdup is held by a live agent" in err, err
    assert s["claims"] == {"granted": 6, "refused": {"held": 1}}
    assert s["agents_lost"] == [] and s["agent_status"] == ["complete"] * 6
    assert_equal_to_reference(s)
    report = (run.out / "report.md").read_text()
    assert "6 granted, refused by reason: {'held': 1}" in report
    assert "CLAIM REFUSED (held): --id 3" in (run.out / "log.txt").read_text()


def test_an_agent_killed_and_restarted_with_id_auto_resumes_as_the_same_agent(tmp_path, capsys):
    ckpt = tmp_path / "checkpoints"  # one folder for all, as a compose volume
    ckpt.mkdir()
    flags = ("--checkpoint", str(ckpt), "--resume")
    with external_run(tmp_path, "claimsback", scale="1") as run:
        run.supervise()
        slots = run.agents(6, *flags)
        wait_for(lambda: all(run.granted(s) for s in slots), LIMITS.start, "every id granted")
        victim = next(s for s in slots if run.granted(s) == 5)
        wait_for(telemetry_past(run.out, 600, agent=5), LIMITS.start, "agent 5 past step 600")
        os.kill(run.launcher.procs[victim].pid, signal.SIGKILL)
        wait_for(jsonl_has(run.out / "lifecycle.jsonl", agent=5, to="lost"), LIMITS.event,
                 "agent 5 lost")
        # its orchestrator starts it again with the same command line
        (again,) = run.agents(1, *flags)
        s = run.finish()
        log = run.log(again).read_text()
    assert "id 5 granted by the supervisor, resuming its checkpoint" in log, log
    (r,) = s["restarts"]
    assert r["agent"] == 5 and r["back_after_s"] is not None
    assert r["checkpoint_step"] is not None and r["checkpoint_step"] <= r["resumed_step"]
    assert s["claims"] == {"granted": 7, "refused": {}}
    assert s["agents_lost"] == [] and s["steps_done"] == [2000] * 6
    assert s["consensus_error_final"] < 1e-2 and sum(s["unrecovered"]) == 0
    assert sorted(_grants(run.out)[5]) == sorted({run.launcher.procs[victim].pid,
                                                  run.launcher.procs[again].pid})
    with capsys.disabled():
        print(f"\nrestart with --id auto: agent 5 back after {r['back_after_s']:.3f} s, resumed "
              f"from step {r['checkpoint_step']} at {r['resumed_step']}")


def test_agents_started_before_the_supervisor_wait_for_its_token(tmp_path):
    with external_run(tmp_path, "claimslate") as run:
        run.route()
        slots = run.agents(6)
        # each says it waits, once every 5 s, and asks nothing meanwhile
        for slot in slots:
            wait_for(lambda: any("waiting for the supervisor of run claimslate: 5 s" in x
                                 for x in lines(run.log(slot))), LIMITS.event, "the wait said")
        assert all(run.granted(s) is None for s in slots)
        run.supervise()
        s = run.finish()
        texts = [run.log(slot).read_text() for slot in slots]
    assert sorted(run.granted(slot) for slot in slots) == list(range(1, 7))
    assert not any("asking again" in t for t in texts)  # one claim each: no polling
    assert s["claims"] == {"granted": 6, "refused": {}}
    assert_equal_to_reference(s)


def test_etcnet_id_in_the_environment_is_the_id_flag():
    env = {**os.environ, "ETCNET_ID": "7"}
    res = subprocess.run([sys.executable, "-m", "agent", PAPER, "--run", "r", "-e",
                          "tcp/127.0.0.1:1"], cwd=REPO, capture_output=True, text=True, env=env,
                         timeout=LIMITS.command)
    assert res.returncode == 2 and "ETCNET_ID: expected 1..6 or auto, found 7" in res.stderr
    res = subprocess.run([sys.executable, "-m", "agent", PAPER, "--run", "r", "-e",
                          "tcp/127.0.0.1:1"], cwd=REPO, capture_output=True, text=True,
                         env={k: v for k, v in os.environ.items() if k != "ETCNET_ID"},
                         timeout=LIMITS.command)
    assert res.returncode == 2 and "--id: expected an agent id or auto" in res.stderr
