"""Valid bodies of every kind and ill-typed variants of their data, for the wire tests."""

from __future__ import annotations

import time

import msgpack

from protocol.wire.bodies import (ClockReply, Handshake, Ready, Start, Stop, Summary, Telemetry,
                             data_of)
from protocol.wire.messages import VERSION
from protocol.fingerprint import PARTS

N, n, S = 6, 2, 2000
THETA = (N - 1) * n
COUNTERS = dict(step=3, events=1, late=0, stale=0, superseded=0, overruns=0, rejected={"run": 2},
                gaps=0, refetched=0, unrecovered=0, queries=0, duplicates=0, supervisor_outages=0,
                supervisor_lost=False)


def valid_bodies(now: float | None = None) -> list:
    """One well-formed body of each of the seven kinds."""
    now = time.time() if now is None else now
    return [
        Ready("vm", 4242, "0123456789abcdef", {k: "0" * 8 for k in PARTS}),
        ClockReply(now, "vm", 4242),
        Telemetry(**COUNTERS, x=[0.5, -0.25], e=0.01, threshold=0.6),
        Summary(**COUNTERS, event_steps=[2], x=[0.5, -0.25] * 4, e=[0.0, 0.1, 0.2, 0.3],
                restarts=[], checkpoint_s=[0.001], sent={"events": 2, "event_bytes": 300,
                                                         "handshake": 1, "handshake_bytes": 100},
                max_lag=0.0005, overrun_steps=[], pub_wall=[now], recv_wall=[[2, 0, now, now]],
                scale=4.0),
        Handshake("0123456789abcdef"),
        Start(now + 0.5, 4.0),
        Stop("end"),
    ]


NAN, INF = float("nan"), float("inf")
# values of the wrong type (or beyond any range) for a field holding a value of this type
WRONG = {
    int: [None, "x", 1.5, NAN, [], {}, True, -1, 2**64 - 1, -2**63],
    float: [None, "x", NAN, INF, -INF, [], {}, True],
    str: [None, 1, NAN, [], {}, True, "x" * 300],
    bool: [None, 0, 1, "x", NAN, [], {}],
    list: [None, "x", 1, NAN, {}, True, [None], [[]], ["x"], [NAN]],
    dict: [None, "x", 1, NAN, [], True, {"zz": 1}],
}
# whole data that is no map of the kind's fields: {}, null, strings, NaN, 1e308, huge integers
BAD_DATA = [{}, None, "x", "", NAN, INF, 1e308, -1e308, 2**64 - 1, -2**63, [], True, b"\x00"]


def bad_data(body) -> list:
    """Wire maps for ``body``'s kind that must all be rejected: each field of a wrong type or
    out of range, one missing, one extra, and data that is not a map of its fields at all."""
    good = data_of(body)
    out: list = [*BAD_DATA, [good], {**good, "extra": 1}]
    for key, value in good.items():
        out.append({k: v for k, v in good.items() if k != key})
        for wrong in WRONG[type(value)]:
            if not (wrong is None and key == "scale"):  # a summary before the start has no scale
                out.append({**good, key: wrong})
    return out


def envelope(run: str, kind: str, data, agent: int | None = None) -> bytes:
    """A well-formed status (``agent`` given) or control envelope around any ``data``."""
    msg = {"v": VERSION, "type": "control" if agent is None else "status", "run": run}
    if agent is not None:
        msg["agent"] = agent
    msg.update(kind=kind, data=data)
    return msgpack.packb(msg, use_bin_type=True)
