"""docker-compose.yml, the Swarm stack, Dockerfile and .dockerignore, checked statically
(tests/system/test_docker.py runs them).

Compose variables (``${RUN_ID:-compose}``) are read with their defaults, as ``docker compose``
does with an empty environment.
"""

import re

import pytest
import yaml

from agent.__main__ import parse as parse_agent
from protocol.scenario import load
from supervisor.cli.main import parser as supervisor_parser
from tests.lib.runs import REPO

ROUTER_PORT = "7447"
VARIABLE = re.compile(r"\$\{(\w+):-([^}]*)\}")


def defaults(value):
    """``value`` with every ``${NAME:-default}`` replaced by its default, in lists and dicts too."""
    if isinstance(value, str):
        return VARIABLE.sub(lambda m: m.group(2), value)
    if isinstance(value, list):
        return [defaults(v) for v in value]
    if isinstance(value, dict):
        return {k: defaults(v) for k, v in value.items()}
    return value


@pytest.fixture
def compose_file():
    return defaults(yaml.safe_load((REPO / "docker-compose.yml").read_text()))


@pytest.fixture
def compose(compose_file):
    return compose_file["services"]


def test_one_agent_service_of_n_replicas_with_valid_commands(compose, monkeypatch):
    monkeypatch.chdir(REPO)  # the image's working directory holds scenarios/
    monkeypatch.delenv("ETCNET_ID", raising=False)
    replicas, runs, rules = {}, set(), set()
    for name, svc in compose.items():
        cmd = svc["command"]
        assert cmd[0] == "etcnet", name
        if cmd[1] == "agent":
            _conf, sc, opts = parse_agent(cmd[2:])
            # every replica claims an id at its join: none is written down here
            assert opts.wish.exact is False and opts.agent_id == 0, name
            replicas[name] = svc["deploy"]["replicas"]
            runs.add(opts.run)
            rules.add((sc.trigger.rule, sc.init))
            assert _endpoints(cmd) == [f"tcp/router:{ROUTER_PORT}"], name
        else:
            args = supervisor_parser(cmd[1])[0].parse_args(cmd[1:])
            if args.cmd == "run":
                assert args.external and _endpoints(cmd) == [f"tcp/router:{ROUTER_PORT}"]
                runs.add(args.run_id)
                rules.add((args.rule, args.init))
                scenario = load(REPO / args.scenario)
                assert args.out == f"/runs/{args.run_id}"  # on the runs volume
            else:
                assert args.cmd == "router"
                assert args.listen == [f"tcp/0.0.0.0:{ROUTER_PORT}"]
                runs.add(args.exit_after_run)  # it ends with this run's supervisor
    assert {k: int(v) for k, v in replicas.items()} == {"agent": scenario.N}  # a plain 'up' runs the default scenario
    assert len(runs) == 1, runs
    assert len(rules) == 1, rules  # agents and supervisor agree on the rule and the init


def test_router_is_healthy_before_anyone_starts(compose):
    assert "healthcheck" in compose["router"]
    assert "7447" in " ".join(compose["router"]["healthcheck"]["test"])
    for name, svc in compose.items():
        if name != "router":
            assert svc["depends_on"]["router"]["condition"] == "service_healthy", name


def test_the_supervisor_ends_the_run_and_crashed_agents_resume(compose):
    # the supervisor is never restarted (a run has one); a crashed agent or router is
    assert compose["supervisor"]["restart"] == "no"
    assert {"runs:/runs"} == set(compose["supervisor"]["volumes"])
    for name, svc in compose.items():
        if name.startswith("agent"):
            assert svc["restart"] == "on-failure", name
            assert "checkpoints:/checkpoints" in svc["volumes"], name
            cmd = svc["command"]
            assert "--resume" in cmd and cmd[cmd.index("--checkpoint") + 1] == "/checkpoints", name
    assert compose["router"]["restart"] == "on-failure"


def test_one_image_built_on_the_official_base_by_default(compose_file):
    images = {svc["image"] for svc in compose_file["services"].values()}
    assert images == {"etcnet:latest"}
    for svc in compose_file["services"].values():
        assert svc["build"]["args"]["BASE"] == "python:3.11-slim"
    assert set(compose_file["volumes"]) == {"runs", "checkpoints"}


def test_dockerfile_takes_its_base_and_runs_as_a_user():
    text = (REPO / "Dockerfile").read_text()
    assert re.search(r"^ARG BASE=python:3\.11-slim$", text, re.M)
    assert re.search(r"^FROM \$\{BASE\}$", text, re.M)
    users = re.findall(r"^USER (\S+)$", text, re.M)
    assert users and users[-1] not in ("root", "0")
    ignored = set((REPO / ".dockerignore").read_text().split())
    assert {".venv", "runs", ".git", "**/__pycache__", ".pytest_cache"} <= ignored


def _endpoints(cmd: list[str]) -> list[str]:
    return [cmd[k + 1] for k, v in enumerate(cmd) if v in ("-e", "--connect")]


def test_the_image_holds_every_package_of_the_project():
    # a package missing from the image installs (the layer makes empty ones) but fails at run time
    import tomllib

    found = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    packages = [p.rstrip("*") for p in found["find"]["include"]]  # "protocol*": it and its subpackages
    assert packages
    text = (REPO / "Dockerfile").read_text()
    missing = [p for p in packages if f"COPY {p} ./{p}" not in text]
    assert not missing, f"Dockerfile copies no {missing}"


def _stack():
    return defaults(yaml.safe_load((REPO / "deploy" / "swarm" / "etcnet.yml").read_text()))


def test_the_swarm_stack_runs_the_same_roles_with_a_slot_as_hint(monkeypatch):
    monkeypatch.chdir(REPO)
    monkeypatch.delenv("ETCNET_ID", raising=False)
    services = _stack()["services"]
    assert set(services) == {"router", "agent", "supervisor"}
    assert {svc["image"] for svc in services.values()} == {"etcnet:latest"}
    agent, sup = services["agent"], services["supervisor"]
    _conf, sc, opts = parse_agent(agent["command"][2:])
    args = supervisor_parser("run")[0].parse_args(sup["command"][1:])
    assert int(agent["deploy"]["replicas"]) == sc.N == load(REPO / args.scenario).N
    assert opts.wish.exact is False and agent["environment"]["SLOT"] == "{{.Task.Slot}}"
    assert args.external and opts.run == args.run_id == services["router"]["command"][-1]
    assert _endpoints(agent["command"]) == _endpoints(sup["command"]) == [f"tcp/router:{ROUTER_PORT}"]
    # the supervisor runs once; a crashed agent or router is started again and resumes
    assert sup["deploy"]["restart_policy"]["condition"] == "none"
    assert agent["deploy"]["restart_policy"]["condition"] == "on-failure"
    assert "--resume" in agent["command"] and "checkpoints:/checkpoints" in agent["volumes"]
    assert args.out == f"/runs/{args.run_id}" and "runs:/runs" in sup["volumes"]
