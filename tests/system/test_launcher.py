"""The launchers: agents forked by agent/forkserver.py or started as fresh interpreters, the
shutdown ladder, exit codes, respawn, no orphans; the model built once before the fork."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from transport import forkwire
import protocol.model
from protocol.model import Model, prebuild
from protocol.reference import simulate
from supervisor.run.launcher import LAUNCHERS, Launcher
from tests.lib.runs import LIMITS, REPO, SCENARIOS, assert_equal_to_reference, assert_gone, etcnet, wait_for

PAPER = str(SCENARIOS / "paper.toml")
# no router listens here: an agent waits in zenoh.open (its SIGTERM handler not yet installed)
NOWHERE = "tcp/127.0.0.1:9"


def _argv(agent: int, *extra: str) -> list[str]:
    return [PAPER, "--id", str(agent), "--run", "launchertest", "-e", NOWHERE,
            "--parent", str(os.getpid()), *extra]


def _proc_children(pid: int) -> list[int]:
    return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]


@pytest.fixture(params=LAUNCHERS)
def launcher(request, tmp_path):
    la = Launcher(tmp_path / "agents", request.param)
    yield la
    la.shutdown(0.0, term_wait=1.0)


def test_bad_command_line_exit_code_and_log(launcher):
    """An agent that refuses its command line is dead with exit code 2 and says why in its log."""
    launcher.spawn(1, _argv(9))
    wait_for(lambda: launcher.dead(), LIMITS.event, "agent 1 exited")
    assert launcher.dead() == {1: 2}
    assert "--id: expected 1..6 or auto, found 9" in (launcher.logs / "agent-1.log").read_text()


def test_shutdown_ladder_sigterm_then_respawn(launcher):
    """Agents stuck before their handlers end by SIGTERM; a respawn replaces a process group."""
    procs = [launcher.spawn(a, _argv(a)) for a in (1, 2)]
    first = procs[0].pid
    again = launcher.respawn(1, _argv(1))
    assert again.pid != first and again.alive()
    assert_gone([first])
    assert launcher.dead() == {}
    how = launcher.shutdown(0.0, term_wait=LIMITS.event)
    assert how == {1: "sigterm", 2: "sigterm"}
    assert launcher.dead() == {1: -signal.SIGTERM, 2: -signal.SIGTERM}
    assert_gone([again.pid, procs[1].pid])


def test_agent_is_its_own_process_group_and_session(launcher):
    p = launcher.spawn(1, _argv(1))
    assert os.getpgid(p.pid) == p.pid and os.getsid(p.pid) == p.pid


def test_forkserver_is_single_threaded_and_never_loads_zenoh(tmp_path):
    """Agents (children) open Zenoh sessions; the server they were forked from has no thread
    and no Zenoh library mapped, so the next fork is as safe as the first."""
    la = Launcher(tmp_path / "agents", "fork")
    try:
        p = la.spawn(1, _argv(1))
        la.spawn(2, _argv(2))
        # the agent's own "waiting for the router" line comes after zenoh.open started
        wait_for(lambda: "zenoh" in Path(f"/proc/{p.pid}/maps").read_text(), LIMITS.event,
                 "zenoh loaded in agent 1")
        server = la.server.proc.pid
        assert sorted(_proc_children(server)) == sorted(q.pid for q in la.procs.values())
        assert len(os.listdir(f"/proc/{server}/task")) == 1
        assert "zenoh" not in Path(f"/proc/{server}/maps").read_text()
        # the agent's --parent (us) became the server: it stops when the server goes
        assert Path(f"/proc/{p.pid}/stat").read_text().rsplit(")", 1)[1].split()[1] == str(server)
    finally:
        la.shutdown(0.0, term_wait=1.0)
    assert la.server.proc.returncode == 0


def test_sigkill_of_the_forkserver_takes_its_agents(tmp_path):
    """No orphan: the agents of a fork server that dies get SIGTERM from the kernel."""
    la = Launcher(tmp_path / "agents", "fork")
    try:
        pids = [la.spawn(a, _argv(a)).pid for a in (1, 2, 3)]
        os.kill(la.server.proc.pid, signal.SIGKILL)
        wait_for(lambda: len(la.dead()) == 3, LIMITS.event, "every agent of the killed server gone")
        assert_gone(pids)
    finally:
        la.shutdown(0.0, term_wait=1.0)


def test_sigkill_of_the_launching_process_takes_server_and_agents(tmp_path):
    """A supervisor killed with -9: its fork server, then every agent, stop (PDEATHSIG chain)."""
    code = ("import sys, json; from pathlib import Path; from supervisor.run.launcher import Launcher;"
            f"la = Launcher(Path({str(tmp_path / 'agents')!r}), 'fork');"
            "import os; argv = lambda a: [sys.argv[1], '--id', str(a), '--run', 'r', '-e', sys.argv[2], "
            "'--parent', str(os.getpid())];"
            "ps = [la.spawn(a, argv(a)).pid for a in (1, 2)];"
            "print(json.dumps({'server': la.server.proc.pid, 'agents': ps}), flush=True);"
            "sys.stdin.read()")
    holder = subprocess.Popen([sys.executable, "-c", code, PAPER, NOWHERE], cwd=REPO,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        pids = json.loads(holder.stdout.readline())
        holder.kill()
        holder.wait()
        everyone = [pids["server"], *pids["agents"]]

        def gone() -> bool:
            try:
                assert_gone(everyone)
            except AssertionError:
                return False
            return True
        wait_for(gone, LIMITS.event, "fork server and agents gone")
    finally:
        holder.kill()


def test_forkserver_answers_a_bad_request_and_goes_on(tmp_path):
    """A malformed request is answered ``failed`` and logged; the next spawn still works."""
    proc = subprocess.Popen([sys.executable, "-m", "agent.forkserver"], cwd=REPO, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert forkwire.decode(proc.stdout.readline())["kind"] == "ready"
        proc.stdin.write(b'{"kind": "spawn", "agent": 1}\n')
        proc.stdin.flush()
        assert forkwire.decode(proc.stdout.readline())["kind"] == "failed"
        proc.stdin.write(forkwire.spawn(2, [PAPER, "--id", "7", "--run", "r", "-e", NOWHERE],
                                        str(tmp_path / "a2.log")))
        proc.stdin.flush()
        spawned = forkwire.decode(proc.stdout.readline())
        assert spawned["kind"] == "spawned" and spawned["agent"] == 2
        exited = forkwire.decode(proc.stdout.readline())
        assert exited == {"kind": "exited", "pid": spawned["pid"], "code": 2}
    finally:
        proc.stdin.close()
        assert proc.wait(timeout=LIMITS.event) == 0
    assert b"rejected a request" in proc.stderr.read()


@pytest.mark.parametrize("rule", ["predictor", "predictor-zoh"])
def test_prebuilt_model_is_reused_and_the_same_maths(paper, rule, monkeypatch):
    """After ``prebuild`` a model is not built again (it holds the prebuilt matrices), and the
    reference run on it is bit for bit the run on a model built from scratch."""
    monkeypatch.setattr(protocol.model, "_PREBUILT", {})
    sc = paper.with_rule(rule).replace(run={"T": 4.0})
    assert Model(sc).net is not Model(sc).net
    fresh_summary, fresh = simulate(sc)
    prebuild(sc)
    assert Model(sc).net is Model(sc).net
    again_summary, again = simulate(sc)
    assert again_summary == fresh_summary
    np.testing.assert_array_equal(again.x, fresh.x)
    # another scenario is built as before
    assert Model(sc.with_rule("periodic")).net is not Model(sc.with_rule("periodic")).net


@pytest.mark.slow
def test_subprocess_launcher_run_equals_reference(tmp_path):
    """The plain path (a fresh interpreter per agent) still runs the paper's example exactly."""
    out = tmp_path / "run"
    res = etcnet("run", PAPER, "--scale", "4", "--launcher", "subprocess", "--out", str(out),
                 timeout=LIMITS.run)
    assert res.returncode == 0, res.stdout + res.stderr
    assert_equal_to_reference(json.loads((out / "summary.json").read_text()))
    assert not (out / "forkserver.log").exists()


def test_forkserver_reads_a_scenario_again_once_its_file_changes(tmp_path):
    """The fork server's scenario cache serves a file once per version, never a stale one."""
    from agent.forkserver import Scenarios

    path = tmp_path / "s.toml"
    text = (SCENARIOS / "paper.toml").read_text()
    path.write_text(text)
    cache = Scenarios()
    first = cache.load(str(path))
    assert cache.load(str(path)) is first
    path.write_text(text.replace("T = 20.0", "T = 4.0"))
    changed = cache.load(str(path))
    assert changed is not first and changed.run.T == 4.0 and first.run.T == 20.0


def test_forkserver_hands_the_supervisors_child_to_itself():
    from agent.forkserver import as_server_child

    argv = [PAPER, "--id", "1", "--parent", "100"]
    assert as_server_child(argv, server=200, supervisor=100) == [PAPER, "--id", "1", "--parent", "200"]
    # a --parent that is not the server's own parent is kept: that agent refuses to start
    assert as_server_child(argv, server=200, supervisor=300) == argv
