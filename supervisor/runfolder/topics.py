"""The Foxglove topics of a run: one set of messages and JSON schemas for ``run.mcap`` and the live server.

Every message is JSON with a JSON schema, stamped (``log_time``) on the sim clock (nanoseconds of
sim time since t = 0) and carrying the wall time (``wall``, Unix seconds) it was seen at.

==========================  =========================  ==============================================
topic                       schema                     one message per
==========================  =========================  ==============================================
``/agent/<i>/state``        ``etcnet.AgentState``      agent and telemetry instant: x, ``||e_i||``, threshold
``/agent/<i>/event``        ``etcnet.AgentEvent``      event after t = 0: x and thetahat sent
``/agent/<i>/counters``     ``etcnet.AgentCounters``   telemetry record: events, late, overruns, ...
``/network/consensus``      ``etcnet.ConsensusError``  telemetry instant: ``||delta||`` of one common step
``/network/events``         ``etcnet.NetworkEvent``    event of any agent, with the running total
``/log``                    ``foxglove.Log``           line of the supervisor's ``log.txt``
==========================  =========================  ==============================================
"""

from __future__ import annotations

import json
from typing import NamedTuple

import foxglove

_NUM = {"type": "number"}
_INT = {"type": "integer"}
_VEC = {"type": "array", "items": _NUM}
_STAMP = {"t": {**_NUM, "description": "sim time (s)"}, "step": _INT,
          "wall": {**_NUM, "description": "wall time seen (Unix s)"}}

SCHEMAS: dict[str, dict] = {
    "etcnet.AgentState": {**_STAMP, "agent": _INT, "x": _VEC, "e": _NUM, "threshold": _NUM},
    "etcnet.AgentEvent": {**_STAMP, "agent": _INT, "seq": {"type": ["integer", "null"]},
                          "x": _VEC, "thetahat": {"type": ["array", "null"], "items": _NUM}},
    "etcnet.AgentCounters": {**_STAMP, "agent": _INT, "events": _INT, "late": _INT,
                             "overruns": _INT, "rejected": _INT, "gaps": _INT,
                             "refetched": _INT, "unrecovered": _INT},
    "etcnet.ConsensusError": {**_STAMP, "error": _NUM, "agents": _INT},
    "etcnet.NetworkEvent": {**_STAMP, "agent": _INT, "total": _INT},
    "foxglove.Log": {"timestamp": {"type": "object", "properties": {"sec": _INT, "nsec": _INT}},
                     "level": _INT, "message": {"type": "string"}, "name": {"type": "string"},
                     "file": {"type": "string"}, "line": _INT, "wall": _NUM},
}
BY_SUFFIX = {"state": "etcnet.AgentState", "event": "etcnet.AgentEvent",
             "counters": "etcnet.AgentCounters", "consensus": "etcnet.ConsensusError",
             "events": "etcnet.NetworkEvent", "log": "foxglove.Log"}
INFO, WARNING = 2, 3  # foxglove.Log levels


class Message(NamedTuple):
    """One message: sim-clock stamp (ns), topic, JSON payload."""

    log_time: int
    topic: str
    payload: dict


def _ns(t: float) -> int:
    return max(0, round(t * 1e9))


def state(agent: int, step: int, h: float, x, e: float, threshold: float, wall: float) -> Message:
    return Message(_ns(step * h), f"/agent/{agent}/state",
                   {"t": step * h, "step": step, "wall": wall, "agent": agent, "x": list(x),
                    "e": float(e), "threshold": float(threshold)})


def event(agent: int, step: int, h: float, x, theta, seq: int | None, wall: float) -> Message:
    return Message(_ns(step * h), f"/agent/{agent}/event",
                   {"t": step * h, "step": step, "wall": wall, "agent": agent, "seq": seq,
                    "x": list(x), "thetahat": None if theta is None else list(theta)})


def network_event(agent: int, step: int, h: float, total: int, wall: float) -> Message:
    return Message(_ns(step * h), "/network/events",
                   {"t": step * h, "step": step, "wall": wall, "agent": agent, "total": total})


def counters(agent: int, tel: dict, h: float, wall: float) -> Message:
    """A telemetry record's counters (``rejected`` summed over reasons)."""
    step = tel["step"]
    rejected = tel["rejected"]
    return Message(_ns(step * h), f"/agent/{agent}/counters",
                   {"t": step * h, "step": step, "wall": wall, "agent": agent,
                    "events": tel["events"], "late": tel["late"], "overruns": tel["overruns"],
                    "rejected": sum(rejected.values()) if isinstance(rejected, dict) else rejected,
                    "gaps": tel["gaps"], "refetched": tel["refetched"],
                    "unrecovered": tel.get("unrecovered", 0)})


def consensus(step: int, h: float, error: float, agents: int, wall: float) -> Message:
    return Message(_ns(step * h), "/network/consensus",
                   {"t": step * h, "step": step, "wall": wall, "error": float(error),
                    "agents": agents})


def log(t: float, line: str, wall: float) -> Message:
    ns = _ns(t)
    level = WARNING if any(w in line for w in ("LOST", "REFUSED", "interrupted")) else INFO
    return Message(ns, "/log", {"timestamp": {"sec": ns // 10**9, "nsec": ns % 10**9},
                                "level": level, "message": line, "name": "supervisor",
                                "file": "log.txt", "line": 0, "wall": wall})


class Topics:
    """The channels of one Foxglove context (an MCAP file's or a live server's), made on first use."""

    def __init__(self, context: foxglove.Context) -> None:
        self.context = context
        self.channels: dict[str, foxglove.Channel] = {}

    def channel(self, topic: str) -> foxglove.Channel:
        ch = self.channels.get(topic)
        if ch is None:
            name = BY_SUFFIX[topic.rsplit("/", 1)[-1]]
            schema = {"type": "object", "title": name, "properties": SCHEMAS[name]}
            ch = self.channels[topic] = foxglove.Channel(
                topic, schema=foxglove.Schema(name=name, encoding="jsonschema",
                                              data=json.dumps(schema).encode()),
                message_encoding="json", context=self.context)
        return ch

    def declare_all(self, N: int) -> None:
        """Every topic of an N-agent run, so a live client can subscribe before the first message."""
        for topic in ("/network/consensus", "/network/events", "/log"):
            self.channel(topic)
        for i in range(1, N + 1):
            for kind in ("state", "event", "counters"):
                self.channel(f"/agent/{i}/{kind}")

    def send(self, msg: Message) -> None:
        self.channel(msg.topic).log(msg.payload, log_time=msg.log_time)

    def close(self) -> None:
        for ch in self.channels.values():
            ch.close()
        self.channels.clear()
