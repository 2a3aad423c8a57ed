"""Wire messages: msgpack maps, one encode, one strict decode, a version on each.

Grouped by direction:

- agent -> agent: :class:`Event` (a record), :class:`Relay` (handshake round);
- agent -> supervisor: :class:`Status` (a body of kind ready, telemetry, summary, clock);
- supervisor -> agents: :class:`Control` (a body of kind handshake, start, stop);
- an agent's id, claimed at its join: :class:`Claim` (the payload of a query to the
  supervisor) and :class:`Grant` (the supervisor's reply);
- supervisor -> anyone who asks: :class:`RunScenario` (the reply of its ``scenario`` queryable).

Bodies are typed and checked field by field in :mod:`protocol.wire.bodies`.

:func:`decode` rejects with a :class:`~protocol.errors.RejectError` whose
``reason`` is a short counter key; nothing it rejects reaches the core.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, fields
from typing import Any, Callable, ClassVar

import msgpack
import numpy as np

from protocol.wire import fields as fl
from protocol.wire.bodies import CONTROL_BODIES, HASH, STATUS_BODIES, data_of, parse
from protocol.core import Record
from protocol.errors import RejectError
from protocol.handshake import HandshakeMsg
from protocol.scenario import INITS

# 2: ids claimed at the join (Claim, Grant); an agent declares nothing of its id before
VERSION = 2
# a sender keeps this many records for refetch; older gaps can only be superseded
MAX_GAP = 256


@dataclass(frozen=True)
class Event:
    """A record of ``agent`` (agent -> agent)."""

    TYPE: ClassVar[str] = "event"
    run: str
    agent: int
    seq: int
    step: int
    x: list[float]
    theta: list[float]

    def record(self) -> Record:
        return Record(self.agent, self.seq, self.step, np.array(self.x), np.array(self.theta))

    @classmethod
    def of(cls, run: str, rec: Record) -> "Event":
        return cls(run, rec.agent, rec.seq, rec.step, rec.x.tolist(), rec.theta.tolist())


@dataclass(frozen=True)
class Relay:
    """One handshake round of ``agent`` (agent -> agent)."""

    TYPE: ClassVar[str] = "relay"
    run: str
    agent: int
    round: int
    x0: list[float]
    theta: list[float]
    known: list[bool]

    def message(self) -> HandshakeMsg:
        return HandshakeMsg(self.agent, self.round, np.array(self.x0), np.array(self.theta),
                            tuple(self.known))

    @classmethod
    def of(cls, run: str, msg: HandshakeMsg) -> "Relay":
        return cls(run, msg.agent, msg.round, msg.x0.tolist(), msg.theta.tolist(), list(msg.known))


@dataclass(frozen=True)
class Status:
    """Agent -> supervisor: ``body`` is a Ready, Telemetry, Summary or ClockReply."""

    TYPE: ClassVar[str] = "status"
    run: str
    agent: int
    body: Any

    @property
    def kind(self) -> str:
        return self.body.KIND


@dataclass(frozen=True)
class Control:
    """Supervisor -> agents: ``body`` is a Handshake, Start or Stop."""

    TYPE: ClassVar[str] = "control"
    run: str
    body: Any

    @property
    def kind(self) -> str:
        return self.body.KIND


# why a claim is refused (Grant.refused; "" for a grant): agent/ids.py says each in a line
REFUSALS = ("held", "full", "started", "agents", "token", "ended")


@dataclass(frozen=True)
class Claim:
    """An agent asks the run's one authority, its supervisor, for an id (the payload of a
    query on ``keys.claim_key``), once its claimant token ``nonce`` is declared."""

    TYPE: ClassVar[str] = "claim"
    run: str
    nonce: str          # the last chunk of its claimant token; the same when it asks again
    host: str
    pid: int
    N: int              # agents in the claimant's scenario
    want: int           # 0: any id; else the one asked for (exact) or hinted
    exact: bool         # only ``want`` will do (``--id K``)
    resume: list[int]   # ids whose checkpoint of this run it can resume


@dataclass(frozen=True)
class Grant:
    """The supervisor's answer to a :class:`Claim`: ``agent`` is the id, 0 when refused."""

    TYPE: ClassVar[str] = "grant"
    run: str
    nonce: str
    agent: int
    N: int              # agents of the supervisor's run
    refused: str        # "" for a grant, else one of REFUSALS
    resume: bool        # ``agent`` is one of the claim's ``resume`` ids: restore its checkpoint


@dataclass(frozen=True)
class RunScenario:
    """What the run is (supervisor -> a watcher): the scenario file's text, under ``rule`` and
    ``init``, its ``hash``; ``t0`` and ``scale`` once the start went out (``t0`` None before)."""

    TYPE: ClassVar[str] = "scenario"
    run: str
    name: str
    text: str
    rule: str
    init: str
    hash: str
    t0: float | None
    scale: float


MESSAGES = {cls.TYPE: cls for cls in (Event, Relay, Status, Control, Claim, Grant, RunScenario)}
# a status or control message is an envelope; its kind says which body the data is
BODIES = {Status: STATUS_BODIES, Control: CONTROL_BODIES}
CONTROL_KINDS = tuple(CONTROL_BODIES)


def _wire_fields(cls: type) -> set[str]:
    names = {f.name for f in fields(cls)}
    return names - {"body"} | {"kind", "data"} if cls in BODIES else names


# the field names on the wire, per message type (decode checks them for every message)
WIRE_FIELDS = {cls: _wire_fields(cls) for cls in MESSAGES.values()}
# the fields of each message type in their order (encode: read once, not per message)
FIELD_ORDER = {cls: tuple(f.name for f in fields(cls)) for cls in MESSAGES.values()}


def encode(msg: Event | Relay | Status | Control | Claim | Grant | RunScenario) -> bytes:
    """The one encoding: a msgpack map with ``v`` and ``type`` first; bodies as kind and data."""
    body = {"v": VERSION, "type": msg.TYPE}
    for name in FIELD_ORDER[type(msg)]:
        if name == "body":
            body.update(kind=msg.body.KIND, data=data_of(msg.body))
        else:
            body[name] = getattr(msg, name)
    return msgpack.packb(body, use_bin_type=True)


@dataclass(frozen=True)
class Expect:
    """What decode checks beyond the format: the run, the key's agent, the shapes, the
    run's step count and the receiver's clock (None: not checked)."""

    run: str
    key_agent: int | None = None
    n: int | None = None
    theta_size: int | None = None
    N: int | None = None
    steps: int | None = None
    now: Callable[[], float] | None = None


def decode(payload: bytes, expect: Expect, want: type | None = None) -> Any:
    """Strictly decode ``payload``; raise :class:`RejectError` with a reason."""
    body = _unpack(payload)
    if body.get("v") != VERSION:
        raise RejectError("version", f"expected {VERSION}, found {body.get('v')!r}")
    kind = body.get("type")
    cls = MESSAGES.get(kind) if isinstance(kind, str) else None
    if cls is None or (want is not None and cls is not want):
        raise RejectError("type", f"found {body.get('type')!r}")
    names = WIRE_FIELDS[cls]
    if set(body) - {"v", "type"} != names:
        raise RejectError("fields", f"expected {sorted(names)}, found "
                          f"{sorted(map(str, set(body) - {'v', 'type'}))[:12]}")
    args = {k: body[k] for k in names}
    if args["run"] != expect.run:
        raise RejectError("run", f"expected {expect.run!r}, found {str(args['run'])[:40]!r}")
    if cls in BODIES:
        kinds = BODIES[cls]
        if not isinstance(args["kind"], str) or args["kind"] not in kinds:
            raise RejectError("kind", f"{cls.TYPE} kind {str(args['kind'])[:40]!r}")
        args["body"] = parse(kinds[args.pop("kind")], args.pop("data"), expect)
    msg = cls(**args)
    _check(msg, expect)
    return msg


def _unpack(payload: bytes) -> dict:
    try:
        body = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except msgpack.ExtraData:
        raise RejectError("trailing", "bytes after the message") from None
    except Exception as exc:  # msgpack raises several unrelated types on garbage
        raise RejectError("undecodable", type(exc).__name__) from None
    if not isinstance(body, dict):
        raise RejectError("undecodable", f"expected a map, found {type(body).__name__}")
    return body


_AGENT = fl.integer(1, lambda ex: ex.N)
_COUNT = fl.integer()
_STEP = fl.integer(0, fl.steps)
_VEC_N = fl.vector(lambda ex: ex.n)
_VEC_THETA = fl.vector(lambda ex: ex.theta_size)
_KNOWN = fl.sequence(fl.boolean(), lambda ex: None if ex.N is None else ex.N - 1)
_NONCE = fl.text(pattern=r"[0-9a-f]{16}")
_TEXT = fl.text()
_FLAG = fl.boolean()
_POSITIVE = fl.integer(1)
_REFUSED = fl.text(choices=("", *REFUSALS))
# a scenario file's text: a thousand agents' Laplacian is a few MB of TOML
SCENARIO_TEXT_MAX = 2**24
# the rule as --rule takes it (a user's own too): NAME or module:Name, either with (key=value,...);
# what it names is checked where the listener loads it
RULE_SPEC = r"[A-Za-z_][\w.:-]*(\(.*\))?"
SCENARIO_FIELDS = {"name": fl.text(), "text": fl.text(max_len=SCENARIO_TEXT_MAX),
                   "rule": fl.text(pattern=RULE_SPEC), "init": fl.text(choices=INITS), "hash": HASH,
                   "t0": fl.optional(fl.instant()), "scale": fl.real(positive=True)}


def _check(msg: Any, ex: Expect) -> None:
    if isinstance(msg, Control):
        return
    if isinstance(msg, (Claim, Grant)):
        _check_claiming(msg, ex)
        return
    if isinstance(msg, RunScenario):
        for name, check in SCENARIO_FIELDS.items():
            check(getattr(msg, name), ex, name)
        return
    _AGENT(msg.agent, ex, "agent")
    if ex.key_agent is not None and msg.agent != ex.key_agent:
        raise RejectError("agent_mismatch", f"key says agent {ex.key_agent}, message {msg.agent}")
    if isinstance(msg, Event):
        _COUNT(msg.seq, ex, "seq")
        _STEP(msg.step, ex, "step")
        _VEC_N(msg.x, ex, "x")
        _VEC_THETA(msg.theta, ex, "theta")
    elif isinstance(msg, Relay):
        _COUNT(msg.round, ex, "round")
        _VEC_N(msg.x0, ex, "x0")
        _VEC_THETA(msg.theta, ex, "theta")
        _KNOWN(msg.known, ex, "known")


def _check_claiming(msg: Claim | Grant, ex: Expect) -> None:
    """A claim or grant: its ids are checked against its own ``N`` (the two sides' N may
    differ, and the refusal that says so must reach the agent)."""
    _NONCE(msg.nonce, ex, "nonce")
    _POSITIVE(msg.N, ex, "N")
    own = fl.integer(0, msg.N)
    if isinstance(msg, Claim):
        _TEXT(msg.host, ex, "host")
        _POSITIVE(msg.pid, ex, "pid")
        own(msg.want, ex, "want")
        _FLAG(msg.exact, ex, "exact")
        if msg.exact and not msg.want:
            raise RejectError("range", "want: an exact claim names its id (1..N), found 0")
        fl.sequence(fl.integer(1, msg.N), max_size=lambda _lim: msg.N)(msg.resume, ex, "resume")
        return
    own(msg.agent, ex, "agent")
    _REFUSED(msg.refused, ex, "refused")
    _FLAG(msg.resume, ex, "resume")
    if (msg.agent == 0) != bool(msg.refused):
        raise RejectError("range", f"agent {msg.agent} with refused {msg.refused!r}: a grant "
                          "names an id, a refusal none")


class Inbox:
    """Per-sender decoding for one receiver: strict decode, sequence check, counters.

    Parameters
    ----------
    expect : Expect
        The run and shapes; ``key_agent`` is filled per message from its key.
    """

    def __init__(self, expect: Expect) -> None:
        self.expect = expect
        # the expectation with each key's agent, made once (a dataclasses.replace a message
        # was a third of the supervisor's decoding of telemetry)
        self._keyed: dict[int | None, Expect] = {}
        self.last_seq: dict[int, int] = {}
        self.missing: dict[int, set[int]] = {}
        self.gaps = 0
        self.refetched = 0
        self.beyond = 0
        self.duplicates = 0
        self.fetched_ahead: dict[int, set[int]] = {}
        self.rejected: dict[str, int] = {}

    def event(self, key_agent: int, payload: bytes, fetched: bool = False) -> Event | None:
        """A new record from ``key_agent``, or None (rejected and counted, or a duplicate).

        ``fetched`` says it came from the sender's queryable, not the subscription. A
        sequence number that jumps marks the ones skipped as missing (a gap); a missing one
        that arrives later is accepted once; a fetched one beyond the last seen was lost by
        the subscription too (a gap, refetched at once). A record seen both ways is a
        duplicate, not an error; any other old one is rejected.
        """
        try:
            msg = decode(payload, self._with_key(key_agent), Event)
        except RejectError as exc:
            self.count(exc.reason)
            return None
        a, seq = msg.agent, msg.seq
        last = self.last_seq.get(a, -1)
        # a set only while some are missing: an agent polls ``missing`` at every boundary
        missing = self.missing.get(a, ())
        ahead = self.fetched_ahead.setdefault(a, set())
        if seq > last:
            first = max(last + 1, seq - MAX_GAP)
            if first < seq:
                self.missing.setdefault(a, set()).update(range(first, seq))
            self.gaps += seq - last - 1 + fetched
            self.refetched += fetched
            self.beyond += first - last - 1
            self.last_seq[a] = seq
            if fetched:
                ahead.add(seq)
                if len(ahead) > MAX_GAP:
                    ahead.discard(min(ahead))
            return msg
        if seq in missing:
            missing.discard(seq)
            if not missing:
                del self.missing[a]
            self.refetched += fetched
            return msg
        if fetched or seq in ahead:
            ahead.discard(seq)
            self.duplicates += 1
            return None
        self.count("seq_old")
        return None

    _STATE = ("last_seq", "missing", "gaps", "refetched", "beyond", "duplicates", "fetched_ahead",
              "rejected")

    def state(self) -> dict:
        """The counters and sequence bookkeeping, for a checkpoint."""
        return {k: getattr(self, k) for k in self._STATE}

    def restore(self, state: dict) -> None:
        for k in self._STATE:
            setattr(self, k, state[k])

    def first_missing(self, agent: int) -> int | None:
        """The oldest sequence number of ``agent`` known to be lost, if any."""
        missing = self.missing.get(agent)
        return min(missing) if missing else None

    def unrecovered(self) -> int:
        """Sequence numbers found missing and never refetched."""
        return self.beyond + sum(len(m) for m in self.missing.values())

    def other(self, key_agent: int | None, payload: bytes, want: type) -> Any:
        """Any other message type, or None (rejected and counted)."""
        try:
            return decode(payload, self._with_key(key_agent), want)
        except RejectError as exc:
            self.count(exc.reason)
            return None

    def count(self, reason: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1


    def _with_key(self, key_agent: int | None) -> Expect:
        ex = self._keyed.get(key_agent)
        if ex is None:
            ex = self._keyed[key_agent] = dataclasses.replace(self.expect, key_agent=key_agent)
        return ex
