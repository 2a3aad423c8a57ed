"""Wire format: round trip of every message type (hypothesis) and a fuzz of decode."""

import math

import msgpack
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import time

from protocol.wire.bodies import Handshake, Ready, Start, Stop, Telemetry, STOP_REASONS
from protocol.errors import RejectError
from protocol.errors import REASONS
from protocol.fingerprint import PARTS
from protocol.scenario import INITS, RULES
from protocol.wire.messages import (CONTROL_KINDS, Control, Event, Expect, Inbox, Relay,
                                    RunScenario, Status, decode, encode)
from tests.lib.wire_samples import COUNTERS, valid_bodies

RUN = "fz"
N, n = 6, 2
THETA = (N - 1) * n
S = 2000
EXPECT = Expect(RUN, None, n, THETA, N, S, time.time)

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
vec = lambda k: st.lists(finite, min_size=k, max_size=k)  # noqa: E731
agent = st.integers(1, N)
count = st.integers(0, 2**63 - 1)
step = st.integers(0, S)
digest = st.text("0123456789abcdef", min_size=16, max_size=16)
host = st.text(max_size=255)
positive = st.floats(min_value=1e-300, allow_nan=False, allow_infinity=False)
soon = st.floats(-3600.0, 3600.0).map(lambda dt: time.time() + dt)
counters = st.fixed_dictionaries({k: count for k in COUNTERS if k not in ("step", "rejected",
                                                                           "supervisor_lost")})
telemetry = st.builds(lambda c, s, r, lost, x, e, thr: Telemetry(
    **c, step=s, rejected=r, supervisor_lost=lost, x=x, e=e, threshold=thr),
    counters, step, st.dictionaries(st.sampled_from(REASONS), count), st.booleans(), vec(n),
    st.floats(0.0, 1e300), finite)

MESSAGES = st.one_of(
    st.builds(Event, st.just(RUN), agent, count, step, vec(n), vec(THETA)),
    st.builds(Relay, st.just(RUN), agent, count, vec(n), vec(THETA),
              st.lists(st.booleans(), min_size=N - 1, max_size=N - 1)),
    st.builds(Status, st.just(RUN), agent, st.one_of(
        st.builds(Ready, host, st.integers(1, 2**63 - 1), digest,
                  st.fixed_dictionaries({k: host for k in PARTS})), telemetry)),
    st.builds(Control, st.just(RUN), st.one_of(
        st.builds(Handshake, digest), st.builds(Start, soon, positive),
        st.builds(Stop, st.sampled_from(STOP_REASONS)))),
    st.builds(RunScenario, st.just(RUN), host, st.text(max_size=2000), st.sampled_from(RULES),
              st.sampled_from(INITS), digest, st.one_of(st.none(), soon), positive),
)


@settings(max_examples=2000, deadline=None)
@given(MESSAGES)
def test_decode_inverts_encode_for_every_message_type(msg):
    assert decode(encode(msg), EXPECT) == msg


def _mutations(rng: np.random.Generator, good: list[bytes], k: int) -> list[bytes]:
    """Random bytes, bit flips, truncations, splices and re-typed fields of valid payloads."""
    out = []
    for _ in range(k):
        base = bytearray(good[rng.integers(len(good))])
        how = rng.integers(6)
        if how == 0:
            out.append(rng.bytes(int(rng.integers(0, 200))))
        elif how == 1:
            for _ in range(int(rng.integers(1, 4))):
                pos = int(rng.integers(len(base)))
                base[pos] ^= 1 << int(rng.integers(8))
            out.append(bytes(base))
        elif how == 2:
            out.append(bytes(base[:int(rng.integers(len(base)))]))
        elif how == 3:
            pos = int(rng.integers(len(base) + 1))
            out.append(bytes(base[:pos]) + rng.bytes(int(rng.integers(1, 9))) + bytes(base[pos:]))
        else:
            body = outer = msgpack.unpackb(bytes(base))
            if isinstance(body.get("data"), dict) and body["data"] and rng.integers(2):
                body = body["data"]  # the same mutations inside a status or control body
            key = list(body)[int(rng.integers(len(body)))]
            value = body[key]
            if isinstance(value, list) and value and rng.integers(2):
                value[int(rng.integers(len(value)))] = [float("nan"), float("inf"), "x"][int(rng.integers(3))]
            else:
                body[key] = [None, -1, 2**40, "x", [], {}, 1.5, float("nan"), True][int(rng.integers(9))]
            if how == 5:
                body[f"extra{int(rng.integers(3))}"] = 0
            out.append(msgpack.packb(outer if body is not outer else body))
    return out


def test_fuzzed_payloads_are_only_ever_rejected_by_reason(capsys):
    rng = np.random.default_rng(2026)
    good = [encode(Event(RUN, 4, 3, 17, [0.5, -0.25], [0.1] * THETA)),
            encode(Relay(RUN, 2, 1, [0.5, -0.25], [0.0] * THETA, [True] * (N - 1))),
            *(encode(Control(RUN, b) if b.KIND in CONTROL_KINDS else Status(RUN, 3, b))
              for b in valid_bodies())]
    payloads = _mutations(rng, good, 14000)
    box, accepted, accepted_events, plain = Inbox(EXPECT), 0, 0, {}
    for payload in payloads:
        # every payload as an event on a key of agent 3, 4 or 5, as a receiver sees it
        if box.event(int(rng.integers(3, 6)), payload) is not None:
            accepted_events += 1
        try:
            msg = decode(payload, EXPECT)
        except RejectError as exc:
            assert exc.reason in REASONS, exc.reason
            plain[exc.reason] = plain.get(exc.reason, 0) + 1
            continue
        accepted += 1
        # whatever got through is a well-formed message of its type
        assert decode(encode(msg), EXPECT) == msg
        if isinstance(msg, (Event, Relay)):
            vals = msg.x if isinstance(msg, Event) else msg.x0
            assert len(vals) == n and all(math.isfinite(v) for v in vals + msg.theta)
    assert sum(plain.values()) + accepted == len(payloads) >= 10000
    assert sum(box.rejected.values()) + accepted_events == len(payloads)
    # every check is reached: on event keys all but the kind of a body (and a refetch query)
    assert set(box.rejected) == set(REASONS) - {"query", "kind"}, box.rejected
    assert set(plain) == set(REASONS) - {"query", "seq_old", "agent_mismatch"}, plain
    with capsys.disabled():
        print(f"\nfuzz: {len(payloads)} payloads; decode accepted {accepted} (mutations that left "
              f"a valid message), rejected {dict(sorted(plain.items()))}; as events on agent keys "
              f"accepted {accepted_events}, rejected {dict(sorted(box.rejected.items()))}")
