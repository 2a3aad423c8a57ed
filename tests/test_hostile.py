"""A hostile publisher on an agent's event key: everything rejected, counted, the run unharmed."""

import json

import msgpack
import pytest
import zenoh

from protocol import keys
from protocol.messages import Event, encode
from supervisor.session import free_port, make_config
from tests.conftest import REPO, SCENARIOS, assert_equal_to_reference, wait_for

pytestmark = pytest.mark.slow


def _hostile(run: str) -> dict[str, bytes]:
    good = dict(run=run, agent=4, seq=10**6, step=1, x=[0.1, 0.2], theta=[0.0] * 10)
    return {
        "undecodable": b"\xc1\xc1garbage",
        "shape": encode(Event(**{**good, "x": [0.1, 0.2, 0.3]})),
        "non_finite": encode(Event(**{**good, "theta": [float("nan")] * 10})),
        "agent_mismatch": encode(Event(**{**good, "agent": 5})),
        "seq_old": encode(Event(**{**good, "seq": 0, "step": 0})),
        "run": encode(Event(**{**good, "run": "someone-else"})),
        "trailing": encode(Event(**good)) + b"\x00",
        "version": msgpack.packb({"v": 99, "type": "event", **good}),
        "fields": msgpack.packb({"v": 1, "type": "event", **good, "extra": 1}),
    }


def test_hostile_messages_rejected_by_reason_run_still_equals_reference(tmp_path):
    import subprocess
    import sys

    port, run = free_port(), "hostile1"
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "supervisor", "run", str(SCENARIOS / "paper.toml"),
                             "--scale", "4", "--out", str(out), "--run-id", run,
                             "-l", f"tcp/127.0.0.1:{port}"], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    payloads = _hostile(run)
    try:
        conf = make_config("client", [f"tcp/127.0.0.1:{port}"], [], None, [])
        with zenoh.open(conf) as session:
            status = session.declare_subscriber(keys.all_agents(run, "status"))
            # the first telemetry sample says the real-time run has begun
            wait_for(lambda: _is_telemetry(status.try_recv()), 60, "telemetry from the agents")
            pub = session.declare_publisher(keys.agent_key(run, 4, "event"),
                                            congestion_control=zenoh.CongestionControl.BLOCK)
            for payload in payloads.values():
                pub.put(payload)
            pub.undeclare()
            status.undeclare()
        assert proc.wait(timeout=120) == 0, proc.stdout.read()
    finally:
        proc.kill()
    s = json.loads((out / "summary.json").read_text())
    expected = {reason: 1 for reason in payloads}
    for receiver in (1, 5):  # agents 1 and 5 receive from agent 4
        assert s["rejected_per_agent"][receiver - 1] == expected, s["rejected_per_agent"]
    assert s["rejected"] == {r: 2 for r in payloads}
    assert_equal_to_reference(s)


def _is_telemetry(sample) -> bool:
    if sample is None:
        return False
    return msgpack.unpackb(sample.payload.to_bytes()).get("kind") == "telemetry"
