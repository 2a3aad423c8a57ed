"""docker-compose.yml for real: router, six agent containers and the supervisor on one engine.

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

from protocol.reference import simulate
from protocol.scenario import load
from tests.lib.runs import SCENARIOS, telemetry_past, wait_for
from tests.lib.dockerenv import Docker, DockerUnavailable, Project, docker_processes

pytestmark = [pytest.mark.slow, pytest.mark.docker]
AGENTS = [f"agent{i}" for i in range(1, 7)]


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
def _running(engine: Docker, run_id: str, scale: str):
    """The compose project up; on leaving: every container's final state, down -v, as before."""
    before, procs = engine.state(), docker_processes()
    project = Project(engine, f"etcnetci{os.getpid()}{run_id}", {"RUN_ID": run_id, "SCALE": scale})
    states: dict[str, dict] = {}
    try:
        project.up()
        yield project, states
        for c in project.containers():
            project.wait(c, timeout=60)  # the router exits once the supervisor is gone
            info = project.inspect(c)
            states[info["Config"]["Labels"]["com.docker.compose.service"]] = info
    finally:
        project.down()
    assert engine.state() == before, "containers, volumes or networks left behind"
    # a container's shim exits a moment after the container is removed
    wait_for(lambda: not docker_processes() - procs, 30, "every container process to exit")


def _wait_supervisor(project: Project) -> None:
    (sup,) = project.containers("supervisor")
    assert project.wait(sup, timeout=240) == 0, project.logs()[-5000:]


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
    assert sorted(states) == sorted(["router", "supervisor", *AGENTS])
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
        assert (project.volume("checkpoints") / "agent5.ckpt").exists()
        (victim,) = project.containers("agent5")
        # a crash, not a stop: 'docker kill' marks a container stopped by hand, and Docker never
        # restarts those; SIGKILL to its process from the host is a crash its policy answers
        os.kill(project.inspect(victim)["State"]["Pid"], signal.SIGKILL)
        _wait_supervisor(project)
        s, report = _summary(project, run_id)
        log = (folder / "log.txt").read_text()
    for name, info in states.items():
        assert info["State"]["ExitCode"] == 0, name
        assert info["RestartCount"] == (1 if name == "agent5" else 0), name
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
