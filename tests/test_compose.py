"""docker-compose.yml, checked statically (no Docker engine here)."""

import pytest
import yaml

from agent.__main__ import parse as parse_agent
from protocol.scenario import load
from supervisor.cli import parser as supervisor_parser
from tests.conftest import REPO

ROUTER_PORT = "7447"


@pytest.fixture
def compose():
    return yaml.safe_load((REPO / "docker-compose.yml").read_text())["services"]


def test_every_agent_has_a_service_with_a_valid_command(compose, monkeypatch):
    monkeypatch.chdir(REPO)  # the image's working directory holds scenarios/
    ids, runs = set(), set()
    for name, svc in compose.items():
        cmd = svc["command"]
        assert cmd[0] == "etcnet", name
        if cmd[1] == "agent":
            _conf, sc, opts = parse_agent(cmd[2:])
            ids.add(opts.agent_id)
            runs.add(opts.run)
            assert _endpoints(cmd) == [f"tcp/router:{ROUTER_PORT}"], name
        else:
            args = supervisor_parser().parse_args(cmd[1:])
            if args.cmd == "run":
                assert args.external and _endpoints(cmd) == [f"tcp/router:{ROUTER_PORT}"]
                runs.add(args.run_id)
                scenario = load(REPO / args.scenario)
            else:
                assert args.cmd == "router"
                assert args.listen == [f"tcp/0.0.0.0:{ROUTER_PORT}"]
    assert ids == set(range(1, scenario.N + 1))
    assert len(runs) == 1, runs


def test_router_service_exists_and_everyone_waits_for_it(compose):
    assert "router" in compose
    for name, svc in compose.items():
        if name != "router":
            assert "router" in svc.get("depends_on", []), name


def _endpoints(cmd: list[str]) -> list[str]:
    return [cmd[k + 1] for k, v in enumerate(cmd) if v in ("-e", "--connect")]
