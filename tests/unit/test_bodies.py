"""Status and control bodies: every kind decoded strictly, every ill-typed datum rejected by reason."""

import dataclasses
import time

import pytest

from protocol.wire.bodies import ClockReply, Summary
from protocol.errors import REASONS, RejectError
from protocol.wire.messages import CONTROL_KINDS, Control, Expect, Status, decode, encode
from tests.lib.wire_samples import N, S, THETA, bad_data, envelope, n, valid_bodies

RUN = "b1"
EX = Expect(RUN, 3, n, THETA, N, S, time.time)
BODIES = valid_bodies()


def _wrap(body):
    return Control(RUN, body) if body.KIND in CONTROL_KINDS else Status(RUN, 3, body)


@pytest.mark.parametrize("body", BODIES, ids=lambda b: b.KIND)
def test_every_kind_round_trips(body):
    msg = _wrap(body)
    assert decode(encode(msg), EX, type(msg)) == msg


@pytest.mark.parametrize("body", BODIES, ids=lambda b: b.KIND)
def test_ill_typed_data_of_every_kind_is_rejected_by_reason(body):
    agent = None if isinstance(_wrap(body), Control) else 3
    cases = bad_data(body)
    reasons = {}
    for data in cases:
        with pytest.raises(RejectError) as err:
            decode(envelope(RUN, body.KIND, data, agent), EX)
        assert err.value.reason in REASONS
        reasons[err.value.reason] = reasons.get(err.value.reason, 0) + 1
    assert len(cases) > 20 and {"fields", "field_type"} <= set(reasons), reasons


@pytest.mark.parametrize("data,reason", [
    ({"t0": time.time() + 0.5, "scale": 0.0}, "range"),
    ({"t0": time.time() + 0.5, "scale": -4.0}, "range"),
    ({"t0": time.time() + 0.5, "scale": float("nan")}, "non_finite"),
    ({"t0": 1e308, "scale": 4.0}, "range"),          # finite, but not within a day of our clock
    ({"t0": 0.0, "scale": 4.0}, "range"),
    ({"t0": time.time(), "scale": 2**64 - 1}, None),  # finite and > 0: a valid (silly) scale
])
def test_start_fields_have_ranges(data, reason):
    payload = envelope(RUN, "start", data)
    if reason is None:
        assert decode(payload, EX, Control).body.scale == float(2**64 - 1)
        return
    with pytest.raises(RejectError) as err:
        decode(payload, EX, Control)
    assert err.value.reason == reason


def test_unknown_kinds_and_cross_field_shapes():
    with pytest.raises(RejectError) as err:
        decode(envelope(RUN, "reboot", {}), EX, Control)
    assert err.value.reason == "kind"
    with pytest.raises(RejectError) as err:
        decode(envelope(RUN, "clock", {"clock": 1.0}, agent=3), EX, Control)
    assert err.value.reason == "type"
    summary = next(b for b in BODIES if isinstance(b, Summary))
    short = dataclasses.replace(summary, e=[0.0])
    with pytest.raises(RejectError) as err:
        decode(encode(Status(RUN, 3, short)), EX, Status)
    assert err.value.reason == "shape"
    late = dataclasses.replace(summary, step=S + 1)
    with pytest.raises(RejectError) as err:
        decode(encode(Status(RUN, 3, late)), EX, Status)
    assert err.value.reason == "range"


def test_clock_reply_far_from_our_clock_is_rejected():
    with pytest.raises(RejectError) as err:
        decode(encode(Status(RUN, 3, ClockReply(time.time() + 2 * 86400, "vm", 1))), EX, Status)
    assert err.value.reason == "range"
