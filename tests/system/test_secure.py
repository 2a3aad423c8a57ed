"""--secure: no session without credentials; an agent cannot speak as another or as the supervisor."""

import json
import subprocess
import sys

import msgpack
import pytest
import zenoh

from protocol.wire import keys
from protocol.wire.bodies import Stop
from protocol.wire.messages import Control, Event, encode
from transport.settings import client_credentials
from supervisor.credentials import read_credentials
from transport.config import free_port, make_config
from tests.lib.runs import REPO, SCENARIOS, assert_equal_to_reference, wait_for

pytestmark = pytest.mark.slow


def _client(endpoint: str, creds=None) -> zenoh.Config:
    conf = make_config("client", [endpoint], [], None, [], client_credentials(*creds) if creds else ())
    conf.insert_json5("connect/timeout_ms", "2000")
    return conf


def _telemetry(sample) -> bool:
    return sample is not None and msgpack.unpackb(sample.payload.to_bytes()).get("kind") == "telemetry"


def test_secure_run_refuses_strangers_and_drops_impersonation(tmp_path, paper):
    port, run = free_port(), "secure1"
    endpoint = f"tcp/127.0.0.1:{port}"
    out = tmp_path / "run"
    # scale 2 (10 s of wall time): the three refused opens take their 2 s timeout each, and the
    # run must still be going after them (agents forked by the fork server start in about 1 s)
    sup = subprocess.Popen([sys.executable, "-m", "supervisor", "run", str(SCENARIOS / "paper.toml"),
                            "--secure", "--scale", "2", "--out", str(out), "--run-id", run,
                            "-l", endpoint], cwd=REPO, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
    try:
        cred4 = wait_for(lambda: (out / "secrets" / "agent4.cred").exists() and
                         read_credentials(out / "secrets" / "agent4.cred"), 30, "the credentials")
        refused = []
        for creds in (None, ("agent4", "wrong-password"), ("nobody", "x")):
            with pytest.raises(zenoh.ZError):
                zenoh.open(_client(endpoint, creds)).close()
            refused.append(creds)
        with zenoh.open(_client(endpoint, cred4)) as session:   # agent 4's own user
            status = session.declare_subscriber(keys.all_agents(run, "status"))
            wait_for(lambda: _telemetry(status.try_recv()), 60, "telemetry from the agents")
            forged = {
                # as agent 5 on agent 5's key: the router drops it (a valid record, so a
                # receiver would take it and its huge seq would show as gaps)
                keys.agent_key(run, 5, "event"): encode(Event(run, 5, 10**6, 1, [9.0, 9.0], [0.0] * 10)),
                # as agent 5 on agent 4's own key: passes the router, the decode rejects it
                keys.agent_key(run, 4, "event"): encode(Event(run, 5, 10**6, 1, [9.0, 9.0], [0.0] * 10)),
                # as the supervisor: stop everyone
                keys.control_key(run): encode(Control(run, Stop("end"))),
            }
            for key, payload in forged.items():
                session.put(key, payload)
            status.undeclare()
        assert sup.wait(timeout=120) == 0, sup.stdout.read()
    finally:
        sup.kill()
    assert len(refused) == 3
    s = json.loads((out / "summary.json").read_text())
    assert s["final_step"] == 2000, "the forged stop must not have stopped the run"
    assert sum(s["gaps"]) == 0, "the forged record of agent 5 must not have reached anyone"
    receivers_of_4 = [i + 1 for i in range(paper.N) if paper.graph.adjacency[i, 3] > 0]
    assert receivers_of_4 == [1, 5]
    for i in receivers_of_4:
        assert s["rejected_per_agent"][i - 1] == {"agent_mismatch": 1}, s["rejected_per_agent"]
    assert_equal_to_reference(s)
