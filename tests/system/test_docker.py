"""docker-compose.yml and the Swarm stack for real: router, N agent containers (replicas of
one service, ids claimed at the join) and the supervisor on one engine.

A Docker daemon is started when none runs (and stopped by its PID after), the local base image
is built once per machine (no image registry is reachable here: Debian from debootstrap) and the
etcnet image on it. Skipped with the reason where Docker cannot run (not root, no daemon).
"""

import json
import os
import signal
import time
from contextlib import contextmanager

import pytest

from agent import checkpoint
from protocol.reference import simulate
from protocol.scenario import load
from tests.lib.runs import REPO, SCENARIOS, assert_equal_to_reference, telemetry_past, wait_for
from tests.lib.dockerenv import (Docker, DockerUnavailable, Project, Stack, Swarm, docker,
                                  docker_processes, exit_code)
from transport.config import free_port

pytestmark = [pytest.mark.slow, pytest.mark.docker]


@pytest.fixture(scope="module")
def engine(tmp_path_factory):
    before = docker_processes()
    env = Docker(tmp_path_factory.mktemp("docker"))
    try:
        env.start()
        env.build()
    except DockerUnavailable as exc:
        env.close()
        pytest.skip(f"Docker cannot run here: {exc}")
    except BaseException:
        env.close()
        raise
    yield env
    env.close()
    # the daemon we started is gone with its containerd, and no container process is left
    assert docker_processes() - before == set(), "Docker processes left behind"


@contextmanager
def _running(engine: Docker, run_id: str, scale: str, *up: str, **variables: str):
    """The compose project up; on leaving: every container's final state (by container name),
    down -v, as before."""
    before, procs = engine.state(), docker_processes()
    project = Project(engine, f"etcnetci{os.getpid()}{run_id}",
                      {"RUN_ID": run_id, "SCALE": scale, **variables})
    states: dict[str, dict] = {}
    try:
        project.up(*up)
        yield project, states
        for c in project.containers():
            exit_code(c, timeout=60)  # the router exits once the supervisor is gone
            info = project.inspect(c)
            states[info["Name"].lstrip("/")] = info
    finally:
        project.down()
    assert engine.state() == before, "containers, volumes or networks left behind"
    # a container's shim exits a moment after the container is removed
    wait_for(lambda: not docker_processes() - procs, 30, "every container process to exit")


def _wait_supervisor(project: Project, also: str | None = None) -> None:
    """The supervisor's exit 0; else its log (and the container ``also``'s) in the failure."""
    (sup,) = project.containers("supervisor")
    if exit_code(sup, timeout=240) != 0:
        extra = docker("logs", also, check=False)[-3000:] if also else ""
        raise AssertionError(project.logs()[-5000:] + "\n" + extra)


def _services(states: dict[str, dict]) -> dict[str, int]:
    """How many containers each service had."""
    out: dict[str, int] = {}
    for info in states.values():
        name = info["Config"]["Labels"]["com.docker.compose.service"]
        out[name] = out.get(name, 0) + 1
    return out


def _summary(project: Project, run_id: str) -> tuple[dict, str]:
    folder = project.volume("runs") / run_id
    return json.loads((folder / "summary.json").read_text()), (folder / "report.md").read_text()


def test_compose_up_runs_the_paper_example_equal_to_the_reference(engine, capsys):
    run_id = "nominal"
    began = time.monotonic()
    # scale 0.5 (a step is 20 ms of wall time): room for the stalls of a shared 2-core host,
    # which at scale 1 sometimes make a record miss its boundary (late) and the run differ
    with _running(engine, run_id, "0.5") as (project, states):
        _wait_supervisor(project)
        s, report = _summary(project, run_id)
    took = time.monotonic() - began
    # a plain 'up': the agent service's six replicas, each with its own id
    assert _services(states) == {"router": 1, "supervisor": 1, "agent": 6}
    assert s["claims"] == {"granted": 6, "refused": {}}
    for name, info in states.items():
        assert info["State"]["ExitCode"] == 0 and info["RestartCount"] == 0, name
    ref, _ = simulate(load(SCENARIOS / "paper.toml"))
    assert s["final_step"] == 2000 and s["agents_lost"] == [] and s["restarts"] == []
    late = sum(s["late_records"])
    if late == 0:  # the project's rule: exact where no record was late (a host stall)
        assert s["events"] == ref["events"]
        assert abs(s["consensus_error_final"] - ref["consensus_error_final"]) < 1e-9
    assert s["consensus_error_final"] < max(1e-2, 2 * ref["consensus_error_final"])
    assert s["run_id"] == run_id and "**Restart**" not in report
    with capsys.disabled():
        print(f"\ncompose ({' '.join(engine.compose)}): base image {engine.timings['base']:.1f} s, "
              f"etcnet image {engine.timings['image']:.1f} s, up to down {took:.1f} s; events "
              f"{s['events']} (reference {ref['events']}), final error "
              f"{s['consensus_error_final']:.3e} (reference {ref['consensus_error_final']:.3e}), "
              f"late {late}, overruns {sum(v or 0 for v in s['overruns'])}")


def test_agent_container_killed_comes_back_by_its_restart_policy_and_resumes(engine, capsys):
    run_id = "fault"
    with _running(engine, run_id, "1") as (project, states):
        wait_for(lambda: project.volume("runs").joinpath(run_id).is_dir(), 120, "the run folder")
        folder = project.volume("runs") / run_id
        wait_for(telemetry_past(folder, 1000, agent=5), 120, "agent 5 past step 1000")
        assert checkpoint.load(project.volume("checkpoints") / "agent5.ckpt", 5, run_id)["core"]
        victim = project.holder(5)
        # a crash, not a stop: 'docker kill' marks a container stopped by hand, and Docker never
        # restarts those; SIGKILL to its process from the host is a crash its policy answers
        os.kill(project.inspect(victim)["State"]["Pid"], signal.SIGKILL)
        _wait_supervisor(project, victim)
        s, report = _summary(project, run_id)
        log = (folder / "log.txt").read_text()
    for name, info in states.items():
        assert info["State"]["ExitCode"] == 0, name
        assert info["RestartCount"] == (1 if info["Id"].startswith(victim) else 0), name
    assert s["final_step"] == 2000 and s["agents_lost"] == []
    assert all(s["steps_done"][i] == 2000 for i in range(6))
    (r,) = s["restarts"]
    assert r["agent"] == 5 and r["restarted_after_s"] is None  # Docker restarted it, not us
    assert r["back_after_s"] is not None and r["first_record_after_s"] is not None
    assert r["checkpoint_step"] <= r["resumed_step"] and r["died_sim"] >= 10.0
    assert s["consensus_error_final"] < 1e-2
    assert sum(s["unrecovered"]) == 0 and s["rejected"] == {}
    assert "AGENT LOST: agent 5" in log and "agent 5 back" in log
    assert "**Restart**: agent 5" in report and "started again by its host" in report
    with capsys.disabled():
        print(f"\ncompose fault: agent 5 killed at sim t = {r['died_sim']:.2f} s, back after "
              f"{r['back_after_s']:.3f} s, first record after {r['first_record_after_s']:.3f} s, "
              f"resumed from step {r['checkpoint_step']} at {r['resumed_step']}; final error "
              f"{s['consensus_error_final']:.3e}")


def test_compose_scale_10_runs_ring10_equal_to_the_reference(engine, capsys):
    run_id = "ring10"
    began = time.monotonic()
    # scale 0.5 (a 20 ms step), as the Swarm test: at scale 1 ten containers on two shared
    # cores had late records (30 of them at load 1.9), and a late record changes the events
    with _running(engine, run_id, "0.5", "--scale", "agent=10",
                  SCENARIO="scenarios/ring10.toml") as (project, states):
        _wait_supervisor(project)
        s, _ = _summary(project, run_id)
    took = time.monotonic() - began
    assert _services(states) == {"router": 1, "supervisor": 1, "agent": 10}
    for name, info in states.items():
        assert info["State"]["ExitCode"] == 0 and info["RestartCount"] == 0, name
    assert s["claims"] == {"granted": 10, "refused": {}} and s["agents_lost"] == []
    assert s["agent_status"] == ["complete"] * 10
    assert_equal_to_reference(s, steps=3000)
    with capsys.disabled():
        print(f"\ncompose --scale agent=10 (ring10, scale 0.5): up to down {took:.1f} s; events "
              f"{s['events']} (reference {s['reference']['events']}), late "
              f"{sum(s['late_records'])}, load {open('/proc/loadavg').read().split()[0]}")


def test_swarm_stack_on_a_single_node_equals_the_reference_and_leaves_nothing(engine, capsys):
    run_id = "swarm"
    before, procs = engine.state(), docker_processes()
    swarm = Swarm(engine)
    try:
        swarm.start()
    except DockerUnavailable as exc:
        pytest.skip(str(exc))
    began = time.monotonic()
    stack = Stack(f"etcnetci{os.getpid()}", REPO / "deploy" / "swarm" / "etcnet.yml",
                  {"RUN_ID": run_id, "SCALE": "0.5", "ROUTER_PUBLISH": str(free_port())})
    try:
        stack.deploy()
        sup = wait_for(lambda: stack.containers("supervisor"), 120, "the supervisor's task")[0]
        code = exit_code(sup, timeout=300)
        assert code == 0, stack.logs("supervisor")[-3000:]
        folder = stack.volume("runs") / run_id
        assert (folder / "summary.json").exists(), (
            f"no {folder}/summary.json; the volume holds "
            f"{sorted(str(p.relative_to(folder.parent)) for p in folder.parent.rglob('*'))[:30]}; "
            f"supervisor containers {stack.containers('supervisor')}; its log:\n"
            + stack.logs("supervisor")[-3000:])
        s = json.loads((folder / "summary.json").read_text())
        agents = stack.logs("agent")
        for c in stack.containers():  # router and agents end by themselves
            assert exit_code(c, timeout=60) == 0, c
    finally:
        try:
            stack.remove()
        finally:
            swarm.close()
    took = time.monotonic() - began
    assert docker("info", "--format", "{{.Swarm.LocalNodeState}}") == "inactive"
    assert engine.state() == before, "containers, volumes or networks left behind"
    wait_for(lambda: not docker_processes() - procs, 30, "every container process to exit")
    assert s["claims"] == {"granted": 6, "refused": {}} and s["agents_lost"] == []
    assert s["agent_status"] == ["complete"] * 6
    assert_equal_to_reference(s)
    assert "preferred id" in agents and "(SLOT " in agents  # the task slot, a hint
    with capsys.disabled():
        print(f"\nswarm stack (single node, scale 0.5): deploy to rm {took:.1f} s; events "
              f"{s['events']} (reference {s['reference']['events']}), late "
              f"{sum(s['late_records'])}, load {open('/proc/loadavg').read().split()[0]}")
