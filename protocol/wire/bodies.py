"""What a status or control message carries, one frozen class per kind, strictly checked.

Agent -> supervisor (``Status``): :class:`Ready`, :class:`Telemetry`, :class:`Summary`,
:class:`ClockReply`. Supervisor -> agents (``Control``): :class:`Handshake`, :class:`Start`,
:class:`Stop`. Each class lists its fields once, as dataclass fields; ``SPECS`` says how each
is checked (:mod:`protocol.wire.fields`); :func:`parse` accepts exactly those keys.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, ClassVar

from protocol.wire import fields as f
from protocol.errors import REASONS, RejectError
from protocol.fingerprint import PARTS

HASH = f.text(pattern=r"[0-9a-f]{16}")
STOP_REASONS = ("end", "interrupted", "refused", "error")
# the agent's overrun list is capped (agent/stepclock.py keeps the first 50)
MAX_OVERRUN_STEPS = 50
MAX_RESTARTS = 16


def _n(lim: f.Limits) -> int | None:
    return lim.n


def _agents(lim: f.Limits) -> int | None:
    return lim.N


# ---- agent -> supervisor ------------------------------------------------------------
@dataclass(frozen=True)
class Ready:
    """Handshake done and every initial record held; ``hash`` of the agent's scenario and its
    ``parts`` (protocol/fingerprint.py), so that a refusal can say what differs."""

    KIND: ClassVar[str] = "ready"
    host: str
    pid: int
    hash: str
    parts: dict


@dataclass(frozen=True)
class ClockReply:
    """The agent's wall clock read when the query arrived."""

    KIND: ClassVar[str] = "clock"
    clock: float
    host: str
    pid: int


@dataclass(frozen=True)
class Counters:
    """Every counter an agent reports, in telemetry and in its summary."""

    step: int
    events: int
    late: int
    stale: int
    superseded: int
    overruns: int
    rejected: dict
    gaps: int
    refetched: int
    unrecovered: int
    queries: int
    duplicates: int
    supervisor_outages: int
    supervisor_lost: bool


@dataclass(frozen=True)
class Telemetry(Counters):
    """A sample every few steps: counters, state, ``||e_i||`` and the threshold."""

    KIND: ClassVar[str] = "telemetry"
    x: list
    e: float
    threshold: float


@dataclass(frozen=True)
class Summary(Counters):
    """Everything the report needs from one agent, full precision, steps ``0..step``."""

    KIND: ClassVar[str] = "summary"
    event_steps: list
    x: list
    e: list
    restarts: list
    checkpoint_s: list
    sent: dict
    max_lag: float
    overrun_steps: list
    pub_wall: list
    recv_wall: list
    scale: float | None

    def check(self, lim: f.Limits) -> None:
        rows = self.step + 1
        if lim.n is not None and len(self.x) != rows * lim.n:
            raise RejectError("shape", f"summary.x: expected {rows} x {lim.n} numbers, found {len(self.x)}")
        if len(self.e) != rows:
            raise RejectError("shape", f"summary.e: expected {rows} numbers, found {len(self.e)}")


# ---- supervisor -> agents -----------------------------------------------------------
@dataclass(frozen=True)
class Handshake:
    """Begin the relay handshake; ``hash`` of the supervisor's scenario, rule and init."""

    KIND: ClassVar[str] = "handshake"
    hash: str


@dataclass(frozen=True)
class Start:
    """Step 0 is at wall-clock ``t0``; ``scale`` sim seconds per wall second."""

    KIND: ClassVar[str] = "start"
    t0: float
    scale: float


@dataclass(frozen=True)
class Stop:
    """Stop at once and send the summary; ``reason`` says why (for the agent's log)."""

    KIND: ClassVar[str] = "stop"
    reason: str


COUNTERS = {
    "step": f.integer(0, f.steps), "events": f.integer(), "late": f.integer(), "stale": f.integer(),
    "superseded": f.integer(), "overruns": f.integer(), "rejected": f.tally(REASONS),
    "gaps": f.integer(), "refetched": f.integer(), "unrecovered": f.integer(),
    "queries": f.integer(), "duplicates": f.integer(), "supervisor_outages": f.integer(),
    "supervisor_lost": f.boolean(),
}
SPECS: dict[type, dict[str, f.Check]] = {
    Ready: {"host": f.text(), "pid": f.integer(1), "hash": HASH,
            "parts": f.record({k: f.text() for k in PARTS})},
    ClockReply: {"clock": f.instant(), "host": f.text(), "pid": f.integer(1)},
    Telemetry: {**COUNTERS, "x": f.vector(_n), "e": f.real(0.0), "threshold": f.real()},
    Summary: {
        **COUNTERS,
        "event_steps": f.sequence(f.integer(0, f.steps), max_size=f.per_step()),
        "x": f.vector(max_size=lambda lim: None if lim.steps is None or lim.n is None
                      else (lim.steps + 1) * lim.n),
        "e": f.vector(max_size=f.per_step(), lo=0.0),
        "restarts": f.sequence(f.record({"checkpoint_step": f.integer(0, f.steps),
                                         "resumed_step": f.integer(0, f.steps),
                                         "wall": f.instant()}), max_size=lambda lim: MAX_RESTARTS),
        "checkpoint_s": f.vector(max_size=f.per_step(2), lo=0.0),
        "sent": f.record({k: f.integer() for k in ("events", "event_bytes", "handshake",
                                                   "handshake_bytes")}),
        "max_lag": f.real(),
        "overrun_steps": f.sequence(f.integer(0, f.steps), max_size=lambda lim: MAX_OVERRUN_STEPS),
        "pub_wall": f.vector(max_size=f.per_step(2)),
        "recv_wall": f.sequence(f.row(f.integer(1, _agents), f.integer(), f.real(), f.real()),
                                max_size=lambda lim: None if lim.steps is None or lim.N is None
                                else 2 * lim.N * (lim.steps + 1)),
        "scale": f.optional(f.real(positive=True)),
    },
    Handshake: {"hash": HASH},
    Start: {"t0": f.instant(), "scale": f.real(positive=True)},
    Stop: {"reason": f.text(choices=STOP_REASONS)},
}

STATUS_BODIES = {cls.KIND: cls for cls in (Ready, Telemetry, Summary, ClockReply)}
CONTROL_BODIES = {cls.KIND: cls for cls in (Handshake, Start, Stop)}


_NAMES: dict[type, tuple[str, ...]] = {}  # each body type's field names, read once


def data_of(body: Any) -> dict[str, Any]:
    """The wire map of a body: its dataclass fields."""
    names = _NAMES.get(type(body))
    if names is None:
        names = _NAMES[type(body)] = tuple(fl.name for fl in fields(body))
    return {name: getattr(body, name) for name in names}


def parse(cls: type, data: Any, lim: f.Limits) -> Any:
    """A body of kind ``cls`` from its wire map; raise :class:`RejectError` with a reason."""
    body = cls(**f.exact(data, SPECS[cls], lim, cls.KIND))
    if isinstance(body, Summary):
        body.check(lim)
    return body


for _cls, _spec in SPECS.items():  # one list of fields per kind: the spec must name them all
    assert set(_spec) == {fl.name for fl in fields(_cls)}, _cls
