"""Wire format: one encode, one strict decode, every rejection has its reason."""

import msgpack
import pytest

from protocol.wire import keys
from protocol.errors import RejectError
from protocol.fingerprint import PARTS
from protocol.wire.bodies import Ready, Start, Stop
from protocol.wire.messages import (VERSION, Claim, Control, Event, Expect, Grant, Inbox, Relay, Status,
                                    decode, encode)

EX = Expect("r1", None, 2, 10, 6)
GOOD = Event("r1", 4, 3, 17, [0.5, -0.25], [0.125] * 10)


@pytest.mark.parametrize("msg", [
    GOOD,
    Relay("r1", 2, 1, [0.1, 0.2], [0.0] * 10, [True, False, False, True, False]),
    Status("r1", 3, Ready("vm", 42, "0123456789abcdef", {k: "0" * 8 for k in PARTS})),
    Control("r1", Start(1.5, 4.0)),
    Control("r1", Stop("end")),
    Claim("r1", "0123456789abcdef", "vm", 42, 6, 0, False, []),
    Claim("r1", "0123456789abcdef", "vm", 42, 6, 3, True, [3]),
    Grant("r1", "0123456789abcdef", 3, 6, "", True),
    Grant("r1", "0123456789abcdef", 0, 10, "agents", False),
])
def test_round_trip(msg):
    assert decode(encode(msg), EX, type(msg)) == msg


@pytest.mark.parametrize("payload,reason", [
    (b"\xc1", "undecodable"),
    (msgpack.packb([1, 2, 3]), "undecodable"),
    (encode(GOOD) + b"\x01", "trailing"),
    (msgpack.packb({"v": 1, "type": "event"}), "version"),  # before ids were claimed
    (msgpack.packb({"v": 3, "type": "event"}), "version"),
    (msgpack.packb({"v": VERSION, "type": "nope"}), "type"),
    (msgpack.packb({"v": VERSION, "type": "event", "run": "r1"}), "fields"),
    (encode(Event("r2", 4, 3, 17, [0.5, -0.25], [0.0] * 10)), "run"),
    (encode(Event("r1", 4, 3, 17, [0.5], [0.0] * 10)), "shape"),
    (encode(Event("r1", 4, 3, 17, [0.5, float("inf")], [0.0] * 10)), "non_finite"),
    (encode(Event("r1", 4, -1, 17, [0.5, 0.1], [0.0] * 10)), "range"),
    (encode(Event("r1", 9, 3, 17, [0.5, 0.1], [0.0] * 10)), "range"),
    (encode(Event("r1", 4, 3, 17, [0.5, "x"], [0.0] * 10)), "field_type"),
])
def test_each_rejection_names_its_reason(payload, reason):
    with pytest.raises(RejectError) as err:
        decode(payload, EX, Event)
    assert err.value.reason == reason


def test_inbox_counts_and_checks_key_and_sequence():
    box = Inbox(EX)
    assert box.event(4, encode(GOOD)) == GOOD
    assert box.event(4, encode(GOOD)) is None          # same seq again
    assert box.event(5, encode(GOOD)) is None          # key of agent 5, message of agent 4
    assert box.event(4, b"\xc1junk") is None
    assert box.rejected == {"seq_old": 1, "agent_mismatch": 1, "undecodable": 1}


def test_keys_round_trip():
    key = keys.agent_key("abc", 12, "event")
    assert keys.parse_agent_key(key) == ("abc", 12, "event")
    assert keys.parse_agent_key("etcnet/abc/control") is None


def test_inbox_marks_gaps_and_accepts_each_missing_record_once():
    box = Inbox(EX)
    ev = {seq: encode(Event("r1", 4, seq, 10 * seq, [0.5, 0.1], [0.0] * 10)) for seq in range(6)}
    assert box.event(4, ev[0]) is not None
    assert box.event(4, ev[4]) is not None             # 1, 2, 3 lost on the way
    assert (box.gaps, box.first_missing(4), box.unrecovered()) == (3, 1, 3)
    assert box.event(4, ev[2], fetched=True).seq == 2  # refetched
    assert box.event(4, ev[2]) is None                 # but only once
    assert box.event(4, ev[1], True) is not None and box.event(4, ev[3], True) is not None
    assert (box.refetched, box.unrecovered(), box.first_missing(4)) == (3, 0, None)
    assert box.rejected == {"seq_old": 1}


def test_a_forged_huge_sequence_number_costs_bounded_memory():
    from protocol.wire.messages import MAX_GAP

    box = Inbox(EX)
    box.event(4, encode(Event("r1", 4, 10**12, 1, [0.5, 0.1], [0.0] * 10)))
    assert len(box.missing[4]) == MAX_GAP
    assert box.unrecovered() == 10**12


def test_inbox_fetched_records_count_as_refetched_and_duplicates_are_not_errors():
    box = Inbox(EX)
    ev = {seq: encode(Event("r1", 4, seq, 10 * seq, [0.5, 0.1], [0.0] * 10)) for seq in range(4)}
    assert box.event(4, ev[0]) is not None
    # the subscription lost 1 and 2 without a later record to show it: a query finds them
    assert box.event(4, ev[1], fetched=True) is not None
    assert box.event(4, ev[2], fetched=True) is not None
    assert (box.gaps, box.refetched, box.unrecovered()) == (2, 2, 0)
    assert box.event(4, ev[2]) is None                 # the subscription delivers it after all
    assert box.event(4, ev[0], fetched=True) is None   # a query answers with what we have
    assert box.duplicates == 2 and box.rejected == {}
    assert box.event(4, ev[3]) is not None and box.gaps == 2


NONCE = "0123456789abcdef"


@pytest.mark.parametrize("msg,reason", [
    (Claim("r1", "XYZ", "vm", 42, 6, 0, False, []), "range"),          # nonce not 16 hex
    (Claim("r1", NONCE, "vm", 0, 6, 0, False, []), "range"),           # pid
    (Claim("r1", NONCE, "vm", 42, 0, 0, False, []), "range"),          # N
    (Claim("r1", NONCE, "vm", 42, 6, 7, False, []), "range"),          # want beyond its N
    (Claim("r1", NONCE, "vm", 42, 6, 0, True, []), "range"),           # exact without an id
    (Claim("r1", NONCE, "vm", 42, 6, 0, False, [0]), "range"),         # resume id 0
    (Claim("r1", NONCE, "vm", 42, 2, 0, False, [1, 2, 1]), "shape"),   # more ids than N
    (Claim("r1", NONCE, "vm", 42, 6, True, False, []), "field_type"),  # a bool for an int
    (Claim("r1", NONCE, 7, 42, 6, 0, False, []), "field_type"),
    (Grant("r1", NONCE, 0, 6, "", False), "range"),                    # no id, no reason
    (Grant("r1", NONCE, 3, 6, "held", False), "range"),                # an id and a reason
    (Grant("r1", NONCE, 0, 6, "nope", False), "range"),
    (Grant("r1", NONCE, 7, 6, "", False), "range"),
    (Grant("r2", NONCE, 3, 6, "", False), "run"),
])
def test_claims_and_grants_are_checked_against_their_own_N(msg, reason):
    # a claim of a scenario with another N decodes: the refusal that says so must be sent
    with pytest.raises(RejectError) as err:
        decode(encode(msg), EX, type(msg))
    assert err.value.reason == reason
    assert decode(encode(Claim("r1", NONCE, "vm", 42, 10, 9, True, [9])), EX, Claim).want == 9
