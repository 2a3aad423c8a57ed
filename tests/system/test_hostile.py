"""A hostile publisher on an agent's event key: everything rejected, counted, the run unharmed."""

import json
import subprocess
import sys

import msgpack
import pytest
import zenoh

from protocol.wire import keys
from protocol.wire.messages import VERSION, Event, encode
from transport.config import free_port, make_config
from protocol.wire.messages import CONTROL_KINDS
from tests.lib.runs import LIMITS, REPO, SCENARIOS, assert_equal_to_reference, wait_for
from tests.lib.wire_samples import bad_data, envelope, valid_bodies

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
        "fields": msgpack.packb({"v": VERSION, "type": "event", **good, "extra": 1}),
    }


def _during_run(tmp_path, run: str, send, scale: str = "4") -> dict:
    """Start a run of the paper's example, call ``send(session)`` once its real-time phase has
    begun (the first telemetry sample), expect exit 0 and return its summary.json."""
    port = free_port()
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "supervisor", "run", str(SCENARIOS / "paper.toml"),
                             "--scale", scale, "--out", str(out), "--run-id", run,
                             "-l", f"tcp/127.0.0.1:{port}"], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        conf = make_config("client", [f"tcp/127.0.0.1:{port}"], [], None, [])
        with zenoh.open(conf) as session:
            status = session.declare_subscriber(keys.all_agents(run, "status"))
            wait_for(lambda: _is_telemetry(status.try_recv()), LIMITS.start, "telemetry from the agents")
            # unread, its channel would fill and stall this session's receiving thread
            status.undeclare()
            send(session)
        assert proc.wait(timeout=LIMITS.run) == 0, proc.stdout.read()
    finally:
        proc.kill()
    return json.loads((out / "summary.json").read_text())


def _put_all(session, key: str, payloads) -> None:
    pub = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
    for payload in payloads:
        pub.put(payload)
    pub.undeclare()
    _flush(session, key.split("/")[1])


def _flush(session, run: str) -> None:
    """A put returns once queued: closing the session could drop what is still queued. A
    query sent after the puts and answered by agent 1 says they have left this session."""
    replies = list(session.get(keys.agent_key(run, 1, "clock"), timeout=LIMITS.event))
    assert any(r.ok is not None for r in replies), "agent 1 did not answer the flush query"


def test_hostile_messages_rejected_by_reason_run_still_equals_reference(tmp_path):
    run = "hostile1"
    payloads = _hostile(run)
    s = _during_run(tmp_path, run, lambda session: _put_all(
        session, keys.agent_key(run, 4, "event"), payloads.values()))
    expected = {reason: 1 for reason in payloads}
    for receiver in (1, 5):  # agents 1 and 5 receive from agent 4
        assert s["rejected_per_agent"][receiver - 1] == expected, s["rejected_per_agent"]
    assert s["rejected"] == {r: 2 for r in payloads}
    assert_equal_to_reference(s)


def _is_telemetry(sample) -> bool:
    if sample is None:
        return False
    return msgpack.unpackb(sample.payload.to_bytes()).get("kind") == "telemetry"


def test_ill_typed_status_and_control_data_rejected_by_reason_run_unharmed(tmp_path):
    """Well-formed envelopes with ill-typed data of every kind on every agent's status key and
    on the control key: the run ends normally, equal to the reference, all counted."""
    run, N = "hostile2", 6
    control = [envelope(run, b.KIND, d) for b in valid_bodies() if b.KIND in CONTROL_KINDS
               for d in bad_data(b)]
    status = {i: [envelope(run, b.KIND, d, agent=i) for b in valid_bodies()
                  if b.KIND not in CONTROL_KINDS for d in bad_data(b)] for i in range(1, N + 1)}

    def send(session):
        # a token of an agent id the run does not have (PUT now, DELETE below): counted
        stray = session.liveliness().declare_token(keys.agent_key(run, 99, "alive"))
        _put_all(session, keys.control_key(run), control)
        for i, payloads in status.items():
            _put_all(session, keys.agent_key(run, i, "status"), payloads)
        stray.undeclare()

    # scale 1 (10 ms steps): the flood costs this 2-core host CPU, not the agents their deadlines
    s = _during_run(tmp_path, run, send, scale="1")
    sent_status = sum(map(len, status.values()))
    print(f"\nhostile data: {len(control)} control messages (every agent), {sent_status} status "
          f"messages; rejected at the supervisor {s['rejected_at_supervisor']}, at agent 1 "
          f"{s['rejected_per_agent'][0]}; late records {sum(s['late_records'])}, events equal to "
          f"the reference: {s['events_equal_reference']}")
    assert len(control) + sent_status >= 1000
    stray = 2  # agent 99's token seen and gone, each counted as out of range
    assert sum(s["rejected_at_supervisor"].values()) == sent_status + stray
    assert {"fields", "field_type", "non_finite", "range"} <= set(s["rejected_at_supervisor"])
    for per_agent in s["rejected_per_agent"]:
        assert sum(per_agent.values()) == len(control), per_agent
    assert s["agents_lost"] == [] and s["ending"] == "complete"
    assert_equal_to_reference(s)
