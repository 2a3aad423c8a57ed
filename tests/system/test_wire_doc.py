"""A listener written from docs/wire.md alone (zenoh and msgpack; no etcnet import) decodes
every message of a live network run and its counts equal the run's summary.json."""

import json
import math
import queue
import re
import secrets
import socket
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import msgpack
import pytest
import zenoh

# the listener knows only docs/wire.md and the scenario file: no etcnet module, not even conftest
REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "scenarios"

# docs/wire.md section 3
FIELDS = {"event": ("run", "agent", "seq", "step", "x", "theta"),
          "relay": ("run", "agent", "round", "x0", "theta", "known"),
          "status": ("run", "agent", "kind", "data"),
          "control": ("run", "kind", "data"),
          "claim": ("run", "nonce", "host", "pid", "N", "want", "exact", "resume"),
          "grant": ("run", "nonce", "agent", "N", "refused", "resume"),
          "scenario": ("run", "name", "text", "rule", "init", "hash", "t0", "scale")}
VERSION = 2  # docs/wire.md section 3
REFUSALS = ("held", "full", "started", "agents", "token", "ended")  # section 8
TOPIC_TYPE = {"event": "event", "handshake": "relay", "status": "status", "latest": "event",
              "clock": "status"}
COUNTERS = ("step", "events", "late", "stale", "superseded", "overruns", "rejected", "gaps",
            "refetched", "unrecovered", "queries", "duplicates", "supervisor_outages",
            "supervisor_lost")
BODY_KEYS = {
    "ready": {"host", "pid", "hash", "parts"}, "clock": {"clock", "host", "pid"},
    "telemetry": {*COUNTERS, "x", "e", "threshold"},
    "summary": {*COUNTERS, "event_steps", "x", "e", "restarts", "checkpoint_s", "sent", "max_lag",
                "overrun_steps", "pub_wall", "recv_wall", "scale"},
    "handshake": {"hash"}, "start": {"t0", "scale"}, "stop": {"reason"},
}
COUNT_MAX = 2**63 - 1
# docs/wire.md section 3.7: what a hash is made of
PARTS = {"system", "graph", "agents", "trigger", "run", "rule", "rule_params", "rule_source", "init"}
# docs/wire.md section 3.6: a rule as --rule takes it, NAME or module:Name, maybe with (key=value,...)
RULE = re.compile(r"[A-Za-z_][A-Za-z0-9_.:-]*(\(.*\))?")


class Bad(Exception):
    """A message the document says a receiver rejects."""


def is_int(v, lo=0, hi=COUNT_MAX):
    return isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi


def is_real(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def vector(v, size=None, max_size=None):
    if not isinstance(v, list) or not all(is_real(a) for a in v):
        raise Bad("vector: expected finite numbers")
    if (size is not None and len(v) != size) or (max_size is not None and len(v) > max_size):
        raise Bad(f"vector: length {len(v)}")
    return v


class Listener:
    """The receiver's rules of docs/wire.md for one run of ``N`` agents of dimension ``n``."""

    def __init__(self, run, N, n, P, S):
        self.run, self.N, self.n, self.P, self.S = run, N, n, P, S

    def decode(self, key, payload):
        parts = key.split("/")
        if parts[:2] != ["etcnet", self.run]:
            raise Bad(f"key {key}")
        if parts[2:] == ["control"]:
            want, key_agent = "control", None
        elif parts[2:] == ["supervisor", "scenario"]:
            want, key_agent = "scenario", None
        elif parts[2] == "agent" and len(parts) == 5 and parts[3].isdecimal():
            want, key_agent = TOPIC_TYPE[parts[4]], int(parts[3])
        else:
            raise Bad(f"key {key}")
        body = msgpack.unpackb(payload, raw=False, strict_map_key=True)  # trailing bytes raise
        if not isinstance(body, dict) or body.get("v") != VERSION or body.get("type") != want:
            raise Bad(f"{key}: version or type")
        if set(body) - {"v", "type"} != set(FIELDS[want]) or body["run"] != self.run:
            raise Bad(f"{key}: fields or run")
        if want not in ("control", "scenario"):
            if not is_int(body["agent"], 1, self.N) or body["agent"] != key_agent:
                raise Bad(f"{key}: agent")
        getattr(self, want)(body)
        return body

    def event(self, m):
        if not (is_int(m["seq"]) and is_int(m["step"], 0, self.S)):
            raise Bad("event: seq or step")
        vector(m["x"], self.n)
        vector(m["theta"], self.P)

    def relay(self, m):
        vector(m["x0"], self.n)
        vector(m["theta"], self.P)
        known = m["known"]
        if not is_int(m["round"]) or not isinstance(known, list) or len(known) != self.N - 1 or \
                not all(isinstance(k, bool) for k in known):
            raise Bad("relay: round or known")

    def scenario(self, m):
        if not all(isinstance(m[k], str) for k in ("name", "text", "rule", "init", "hash")):
            raise Bad("scenario: a text field")
        if not (len(m["rule"]) <= 255 and RULE.fullmatch(m["rule"])) or \
                m["init"] not in ("relay", "neighbors") or len(m["hash"]) != 16:
            raise Bad("scenario: rule, init or hash")
        if not (m["t0"] is None or (is_real(m["t0"]) and abs(m["t0"] - time.time()) <= 86400)):
            raise Bad("scenario: t0")
        if not (is_real(m["scale"]) and m["scale"] > 0):
            raise Bad("scenario: scale")

    def status(self, m):
        self.body(m["kind"], m["data"], ("ready", "telemetry", "summary", "clock"))

    def control(self, m):
        self.body(m["kind"], m["data"], ("handshake", "start", "stop"))

    def body(self, kind, data, kinds):
        if kind not in kinds or not isinstance(data, dict):
            raise Bad(f"kind {kind!r}")
        want = BODY_KEYS[kind]
        if set(data) != want:
            raise Bad(f"{kind}: keys {sorted(data)}")
        getattr(self, "body_" + kind, lambda d: None)(data)

    def grant(self, key, payload, nonce):
        """A reply to a claim (docs/wire.md sections 3.5 and 8)."""
        if key != f"etcnet/{self.run}/supervisor/claim":
            raise Bad(f"grant on {key}")
        m = msgpack.unpackb(payload, raw=False, strict_map_key=True)
        if not isinstance(m, dict) or m.get("v") != VERSION or m.get("type") != "grant":
            raise Bad("grant: version or type")
        if set(m) - {"v", "type"} != set(FIELDS["grant"]) or m["run"] != self.run or m["nonce"] != nonce:
            raise Bad("grant: fields, run or nonce")
        if not (is_int(m["N"], 1) and is_int(m["agent"], 0, m["N"]) and m["refused"] in ("", *REFUSALS)
                and isinstance(m["resume"], bool) and (m["agent"] == 0) == (m["refused"] != "")):
            raise Bad(f"grant: {m}")
        return m

    def body_ready(self, d):
        if not (isinstance(d["host"], str) and len(d["host"]) <= 255 and is_int(d["pid"], 1)):
            raise Bad("ready")
        if "hash" in d and not (isinstance(d["hash"], str) and len(d["hash"]) == 16
                                and all(c in "0123456789abcdef" for c in d["hash"])):
            raise Bad("ready: hash")
        if "parts" in d and not (isinstance(d["parts"], dict) and set(d["parts"]) == PARTS
                                 and all(isinstance(v, str) for v in d["parts"].values())):
            raise Bad("ready: parts")

    def counters(self, d):
        if not is_int(d["step"], 0, self.S) or not isinstance(d["supervisor_lost"], bool):
            raise Bad("counters: step or supervisor_lost")
        if not all(is_int(d[k]) for k in COUNTERS if k not in ("step", "rejected", "supervisor_lost")):
            raise Bad("counters")
        if not isinstance(d["rejected"], dict) or not all(is_int(v) for v in d["rejected"].values()):
            raise Bad("counters: rejected")

    def body_clock(self, d):
        if not (is_real(d["clock"]) and abs(d["clock"] - time.time()) <= 86400):
            raise Bad("clock: clock")
        self.body_ready({**d, "hash": "0" * 16})

    def body_telemetry(self, d):
        self.counters(d)
        vector(d["x"], self.n)
        if not (is_real(d["e"]) and d["e"] >= 0 and is_real(d["threshold"])):
            raise Bad("telemetry: e or threshold")

    def body_summary(self, d):
        self.counters(d)
        rows = d["step"] + 1
        vector(d["x"], rows * self.n)
        if min(vector(d["e"], rows)) < 0:
            raise Bad("summary: e")
        if not all(is_int(s, 0, self.S) for s in d["event_steps"]) or len(d["event_steps"]) > self.S + 1:
            raise Bad("summary: event_steps")
        sent = d["sent"]
        if set(sent) != {"events", "event_bytes", "handshake", "handshake_bytes"} or \
                not all(is_int(v) for v in sent.values()):
            raise Bad("summary: sent")
        vector(d["pub_wall"], max_size=2 * (self.S + 1))
        for row in d["recv_wall"]:
            if not (len(row) == 4 and is_int(row[0], 1, self.N) and is_int(row[1])
                    and is_real(row[2]) and is_real(row[3])):
                raise Bad("summary: recv_wall")
        if not (d["scale"] is None or (is_real(d["scale"]) and d["scale"] > 0)):
            raise Bad("summary: scale")

    def body_start(self, d):
        if not (is_real(d["t0"]) and abs(d["t0"] - time.time()) <= 86400):
            raise Bad("start: t0")
        if not (is_real(d["scale"]) and d["scale"] > 0):
            raise Bad("start: scale")

    def body_stop(self, d):
        if "reason" in d and d["reason"] not in ("end", "interrupted", "refused", "error"):
            raise Bad("stop: reason")


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listen(endpoint, run, q):
    """A client session on the run's router with every subscriber of a listener."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("connect/timeout_ms", "30000")  # the router may not be listening yet
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    put = q.put
    decls = [session.declare_subscriber(f"etcnet/{run}/agent/*/{topic}",
                                        lambda s: put(("msg", str(s.key_expr), s.payload.to_bytes())))
             for topic in ("event", "handshake", "status")]
    decls.append(session.declare_subscriber(f"etcnet/{run}/control",
                                            lambda s: put(("msg", str(s.key_expr), s.payload.to_bytes()))))
    # declared last: once it reports the supervisor's token, the subscribers above exist
    decls.append(session.liveliness().declare_subscriber(
        f"etcnet/{run}/supervisor/alive",
        lambda s: put(("supervisor", str(s.key_expr), s.kind == zenoh.SampleKind.PUT)), history=True))
    return session, decls


def _next(q, timeout, what):
    try:
        return q.get(timeout=timeout)
    except queue.Empty:
        raise AssertionError(f"nothing for {timeout} s while waiting for {what}") from None


def _encode(**fields):
    return msgpack.packb({"v": VERSION, **fields}, use_bin_type=True)


GOOD_EVENT = dict(type="event", run="r", agent=2, seq=3, step=7, x=[0.5, 1], theta=[0.0] * 4)


@pytest.mark.parametrize("change", [
    {"v": 1}, {"v": 3}, {"type": "relay"}, {"run": "other"}, {"agent": 3}, {"agent": True}, {"agent": 0},
    {"seq": -1}, {"seq": 1.0}, {"step": 11}, {"x": [0.5]}, {"x": [0.5, math.nan]},
    {"theta": [0.0] * 5}, {"extra": 1}])
def test_listener_rejects_what_the_document_rejects(change):
    listener = Listener("r", N=3, n=2, P=4, S=10)
    assert listener.decode("etcnet/r/agent/2/event", _encode(**GOOD_EVENT))["seq"] == 3
    with pytest.raises(Bad):
        listener.decode("etcnet/r/agent/2/event", _encode(**{**GOOD_EVENT, **change}))


def test_listener_rejects_bad_bodies_and_trailing_bytes():
    listener = Listener("r", N=3, n=2, P=4, S=10)
    start = dict(type="control", run="r", kind="start", data={"t0": time.time(), "scale": 4.0})
    assert listener.decode("etcnet/r/control", _encode(**start))["kind"] == "start"
    for data in ({"t0": time.time(), "scale": 0.0}, {"t0": time.time() + 2e5, "scale": 1.0},
                 {"t0": time.time()}):
        with pytest.raises(Bad):
            listener.decode("etcnet/r/control", _encode(**{**start, "data": data}))
    with pytest.raises(msgpack.ExtraData):
        listener.decode("etcnet/r/agent/2/event", _encode(**GOOD_EVENT) + b"\x00")


@pytest.mark.slow
def test_listener_from_the_document_decodes_every_message(tmp_path):
    sc = tomllib.loads((SCENARIOS / "paper.toml").read_text())
    N, n = len(sc["agents"]["x0"]), len(sc["agents"]["x0"][0])
    S = round(sc["run"]["T"] / sc["run"]["h"])
    run, port = "wire" + secrets.token_hex(3), _free_port()
    endpoint, out = f"tcp/127.0.0.1:{port}", tmp_path / "run"
    listener = Listener(run, N, n, (N - 1) * n, S)  # paper.toml: rule predictor, theta carried
    q: queue.Queue = queue.Queue()
    # the run's router first, the listener on it, then the supervisor: the listener subscribes
    # before step 3 (docs/wire.md section 5) however fast the agents start
    router = subprocess.Popen([sys.executable, "-m", "supervisor", "router", "-l", endpoint], cwd=REPO,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    proc = None
    try:
        assert "listening" in router.stdout.readline()
        session, decls = _listen(endpoint, run, q)
        try:
            # a round trip through the router: it has taken the declarations sent before it
            list(session.liveliness().get(f"etcnet/{run}/agent/*/alive", timeout=10))
            with open(tmp_path / "stdout.txt", "w") as log:
                proc = subprocess.Popen([sys.executable, "-m", "supervisor", "run",
                                         str(SCENARIOS / "paper.toml"), "--scale", "4", "--out", str(out),
                                         "--run-id", run, "-e", endpoint],
                                        cwd=REPO, stdout=log, stderr=subprocess.STDOUT)
            msgs, probe = _collect(q, listener, session)
        finally:
            for d in decls:
                d.undeclare()
            session.close()
        assert proc.wait(timeout=60) == 0, (tmp_path / "stdout.txt").read_text()
    finally:
        for p in (proc, router):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
    s = json.loads((out / "summary.json").read_text())
    _check_against_summary(msgs, s, N)
    # the refetched records are the bytes published, and agent 1 counted the bad query
    published = {m["seq"]: m for m, _ in msgs if m["type"] == "event" and m["agent"] == 1}
    assert all(msgpack.unpackb(data) == published[seq] for seq, data in probe.items())
    assert s["rejected_per_agent"][0] == {"query": 1}
    # the listener's claims: into a full run, of another N, one that does not decode
    assert s["claims"] == {"granted": N, "refused": {"agents": 1, "full": 1}}
    assert s["rejected"] == {"query": 1} and s["rejected_at_supervisor"] == {"range": 1}


def _collect(q, listener, session):
    """Every message until the stop, each decoded; the supervisor's token seen first; the
    queryables and tokens probed once the start is seen."""
    tag, key, present = _next(q, 60, "the supervisor's liveliness token")
    assert (tag, key, present) == ("supervisor", f"etcnet/{listener.run}/supervisor/alive", True)
    msgs, bad, probe = [], [], None
    while True:
        tag, key, data = _next(q, 60, "the run's messages")
        if tag != "msg":
            continue
        try:
            body = listener.decode(key, data)
        except (Bad, ValueError, msgpack.ExtraData) as exc:
            bad.append((key, repr(exc)))
            continue
        msgs.append((body, len(data)))
        if body["type"] == "control" and body["kind"] == "start":
            probe = _probe(session, listener)
        if body["type"] == "control" and body["kind"] == "stop":
            break
    assert bad == [], bad[:5]
    return msgs, probe


def _probe(session, listener):
    """docs/wire.md sections 6 and 7 on agent 1 of the running run: its token among N, its
    clock, its kept records from seq 0, its newest, and a bad ``from`` (an error, counted)."""
    run, base = listener.run, f"etcnet/{listener.run}/agent/1"
    alive = {str(r.ok.key_expr) for r in session.liveliness().get(f"etcnet/{run}/agent/*/alive",
                                                                   timeout=5.0) if r.ok}
    assert alive == {f"etcnet/{run}/agent/{i}/alive" for i in range(1, listener.N + 1)}

    def get(selector, parse=True):
        replies = list(session.get(selector, timeout=5.0, consolidation=zenoh.ConsolidationMode.NONE))
        if not parse:
            return replies
        assert all(r.ok is not None for r in replies), selector
        return [(listener.decode(str(r.ok.key_expr), r.ok.payload.to_bytes()), r.ok.payload.to_bytes())
                for r in replies]

    # section 3.6: the supervisor's scenario queryable says what the run is, started
    (served, _), = get(f"etcnet/{run}/supervisor/scenario")
    assert served["text"] == (SCENARIOS / "paper.toml").read_text()
    assert (served["name"], served["rule"], served["init"]) == ("paper", "predictor", "relay")
    assert served["scale"] == 4 and abs(served["t0"] - time.time()) < 60
    (clock, _), = get(f"{base}/clock")
    assert clock["kind"] == "clock" and abs(clock["data"]["clock"] - time.time()) < 1.0
    kept = get(f"{base}/latest?from=0")
    seqs = [m["seq"] for m, _ in kept]
    assert seqs == list(range(len(seqs))) and len(seqs) >= 1
    (newest, _), = get(f"{base}/latest")
    assert newest["seq"] >= seqs[-1]
    bad = get(f"{base}/latest?from=x", parse=False)
    assert len(bad) == 1 and bad[0].err is not None
    _claim(session, listener)
    return {m["seq"]: data for m, data in kept}


def _claim(session, listener):
    """docs/wire.md section 8 against the running run: a claimant token, then claims."""
    nonce = secrets.token_hex(8)
    token = session.liveliness().declare_token(f"etcnet/{listener.run}/claimant/{nonce}")
    try:
        def ask(**claim):
            body = {"type": "claim", "run": listener.run, "nonce": nonce, "host": "listener",
                    "pid": 1, "N": listener.N, "want": 0, "exact": False, "resume": [], **claim}
            return list(session.get(f"etcnet/{listener.run}/supervisor/claim",
                                    payload=_encode(**body), timeout=30.0))

        (full,) = ask()  # every id is held by the run's live agents: refused after its wait
        assert listener.grant(str(full.ok.key_expr), full.ok.payload.to_bytes(), nonce)["refused"] == "full"
        (other,) = ask(N=listener.N + 4)
        m = listener.grant(str(other.ok.key_expr), other.ok.payload.to_bytes(), nonce)
        assert (m["refused"], m["N"]) == ("agents", listener.N)
        (bad,) = ask(want=listener.N + 1)  # beyond its own N: an error reply naming why
        assert bad.ok is None and "want" in bad.err.payload.to_string()
    finally:
        token.undeclare()


def _check_against_summary(msgs, s, N):
    by = {t: [m for m, _ in msgs if m["type"] == t] for t in FIELDS}
    controls = [m["kind"] for m in by["control"]]
    # the handshake seen: subscribed before any record was published (docs/wire.md section 5)
    assert controls == ["handshake", "start", "stop"]
    assert s["run_id"] == msgs[0][0]["run"]
    records = {i: [(m["seq"], m["step"], size) for m, size in msgs
                   if m["type"] == "event" and m["agent"] == i] for i in range(1, N + 1)}
    summaries = {m["agent"]: m["data"] for m in by["status"] if m["kind"] == "summary"}
    assert sorted(summaries) == list(range(1, N + 1))
    assert sum(len(r) for r in records.values()) == s["messages"]
    assert len(by["relay"]) == s["handshake_messages"]
    for i, recs in records.items():
        seqs, steps = [r[0] for r in recs], [r[1] for r in recs]
        assert seqs == list(range(s["events"][i - 1] + 1)), f"agent {i}: seqs {seqs}"
        assert steps[0] == 0 and all(a < b for a, b in zip(steps, steps[1:]))
        assert steps[1:] == summaries[i]["event_steps"]
        assert sum(r[2] for r in recs) == s["bytes"][i - 1] == summaries[i]["sent"]["event_bytes"]
        assert summaries[i]["events"] == s["events"][i - 1]
        assert len([m for m in by["relay"] if m["agent"] == i]) == summaries[i]["sent"]["handshake"]
    print(f"decoded {len(msgs)} messages: {s['messages']} records ({s['events_total']} events + {N} "
          f"initial), {len(by['relay'])} relays, {len(by['status'])} status, {len(controls)} control")
