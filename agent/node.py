"""One agent process: the agent core behind a Zenoh session and a real-time clock."""

from __future__ import annotations

import gc
import os
import signal
import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import zenoh

from agent import checkpoint
from agent.clock import RealTimeClock
from agent.inbound import Inbound, Item, payload
from agent.refetch import Refetcher, SentLog, parse_from
from agent.watch import Watch
from protocol import keys
from protocol.core import AgentCore
from protocol.handshake import Handshake, handshake_rounds
from protocol.bodies import ClockReply, Ready, Summary, Telemetry
from protocol.fingerprint import fingerprint
from protocol.messages import Control, Event, Expect, Inbox, Relay, Status, encode
from protocol.model import Model
from protocol.scenario import Scenario

# steps between checkpoints (one is also written at every own event, before it is sent)
CHECKPOINT_EVERY = 20
MATCH_TIMEOUT_S = 5.0


@dataclass(frozen=True)
class AgentOptions:
    """What one agent process is told on its command line."""

    agent_id: int
    run: str
    telemetry_every: int = 5
    clock_offset: float = 0.0
    stop_grace: float = 10.0
    supervisor_grace: float = 5.0
    checkpoint_dir: str | None = None
    restore: bool = False
    connect: tuple[str, ...] = ()


class Stopped(Exception):
    """Stop requested (control message, SIGTERM or SIGINT)."""


class AgentNode:
    """Declarations, phases and the real-time loop of one agent.

    Parameters
    ----------
    session : zenoh.Session
        An open session; the caller closes it.
    scenario : Scenario
        The scenario with the rule and init the supervisor asked for.
    opts : AgentOptions
        Id, run id, telemetry rate, clock offset.
    """

    def __init__(self, session: zenoh.Session, scenario: Scenario, opts: AgentOptions) -> None:
        self.s, self.sc, self.opts = session, scenario, opts
        self.id, self.run = opts.agent_id, opts.run
        self.model = Model(scenario)
        self.core = AgentCore(self.model, self.id)
        self.inbox = Inbox(Expect(self.run, None, self.model.n, self.model.theta_size, self.model.N,
                                  scenario.run.steps, self._now))
        self.hash = fingerprint(scenario)
        self.stopping = False
        self.supervisor_lost = False
        self.sent = {"events": 0, "event_bytes": 0, "handshake": 0, "handshake_bytes": 0}
        self.sent_log = SentLog()
        self.refetch = Refetcher(session, self.run)
        self.clock: RealTimeClock | None = None
        S = scenario.run.steps
        self.x_log = np.zeros((S + 1, self.model.n))
        self.x_log[0] = self.core.x
        self.e_log = np.zeros(S + 1)
        self.restarts: list[dict] = []
        self._clock_before: dict = {"overruns": 0, "max_lag": 0.0, "overrun_steps": []}
        self.ckpt_s: list[float] = []
        self.ckpt = None if opts.checkpoint_dir is None else checkpoint.Writer(
            checkpoint.path_for(Path(opts.checkpoint_dir), self.id))
        self.t0 = self.scale = 0.0
        self.inbound = Inbound()
        self.controls: list[Control] = []
        self.relays: list = []
        self.matched = False
        self.missing_initial = {j + 1 for j in self.core.in_nb}
        self.pub_wall: list[float] = []
        self.recv_wall: list[tuple[int, int, float]] = []
        self._declare()

    def _declare(self) -> None:
        s, run, q = self.s, self.run, self.inbound
        block = dict(congestion_control=zenoh.CongestionControl.BLOCK,
                     reliability=zenoh.Reliability.RELIABLE)
        self.pub_event = s.declare_publisher(keys.agent_key(run, self.id, "event"), **block)
        self.pub_relay = s.declare_publisher(keys.agent_key(run, self.id, "handshake"), **block)
        self.pub_status = s.declare_publisher(keys.agent_key(run, self.id, "status"), **block)
        nbrs = [j + 1 for j in self.core.in_nb]
        # every callback only queues (see agent/inbound.py); the main thread does the work
        self.sub_event = {j: s.declare_subscriber(keys.agent_key(run, j, "event"),
                                                  q.handler("event", j, payload)) for j in nbrs}
        self.sub_relay = {j: s.declare_subscriber(keys.agent_key(run, j, "handshake"),
                                                  q.handler("relay", j, payload)) for j in nbrs}
        self.sub_control = s.declare_subscriber(keys.control_key(run), q.handler("control", None, payload))
        self.queryable = s.declare_queryable(keys.agent_key(run, self.id, "latest"), q.handler("query"))
        self.matching = self.pub_event.declare_matching_listener(
            q.handler("matching", None, lambda status: status.matching))
        self.watch = Watch(s, run, nbrs, q)
        # the one callback that answers itself: a clock reading is only worth something if
        # taken on arrival
        self.clock_q = s.declare_queryable(keys.agent_key(run, self.id, "clock"), self._on_clock_query)
        # the token comes last: when the supervisor sees it, every subscriber above exists
        self.token = s.liveliness().declare_token(keys.agent_key(run, self.id, "alive"))

    # ---- phases ------------------------------------------------------------------
    def main(self) -> int:
        """Run every phase; always end with a summary to the supervisor."""
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, self._on_signal)
        try:
            if self.opts.restore:
                self._restore()
            else:
                hs = self._wait_control("handshake")
                if hs.body.hash != self.hash:
                    # not our run's scenario: say so (the supervisor refuses us by name), go no further
                    self._status(self._ready())
                    raise Stopped()
                self._handshake()
                self._initial_records()
                self._status(self._ready())
                self._say("ready (handshake done, every initial record held)")
                start = self._wait_control("start")
                self.t0, self.scale = start.body.t0, start.body.scale
                self._say(f"start: t0 = {self.t0:.3f}, scale {self.scale:g}")
            self._realtime(self.t0, self.scale)
        except Stopped:
            pass
        if self.ckpt is not None:
            self.ckpt.flush()
        self._status(self.summary())
        self._say(f"stopped at step {self.core.s}; summary sent"
                  + (" (the supervisor was gone)" if self.supervisor_lost else ""))
        if not self.stopping:
            try:
                self._wait_control("stop", timeout=self.opts.stop_grace)
            except Stopped:
                pass
        return 0

    def _say(self, line: str) -> None:
        print(f"etcnet agent {self.id}: {line}", flush=True)

    def _now(self) -> float:
        return time.time() + self.opts.clock_offset

    def _ready(self) -> Ready:
        return Ready(socket.gethostname(), os.getpid(), self.hash)

    def _on_clock_query(self, query: zenoh.Query) -> None:
        reply = ClockReply(self._now(), socket.gethostname(), os.getpid())
        query.reply(keys.agent_key(self.run, self.id, "clock"),
                    encode(Status(self.run, self.id, reply)))

    def _on_signal(self, signum: int, _frame: Any) -> None:
        self.stopping = True
        self.inbound.put("signal")  # wakes the blocking wait at once

    def _wait_control(self, kind: str, timeout: float | None = None) -> Control:
        """Block until a control message of ``kind``; Stopped after ``timeout`` s."""
        until = None if timeout is None else time.monotonic() + timeout
        self._until(lambda: any(c.kind == kind for c in self.controls), until)
        if not any(c.kind == kind for c in self.controls):
            raise Stopped()
        msg = next(c for c in self.controls if c.kind == kind)
        self.controls.remove(msg)
        return msg

    def _until(self, done: Callable[[], bool], until: float | None) -> None:
        """Take what arrives until ``done()`` or monotonic time ``until``; blocks in between.

        Raises Stopped on a stop (message or signal) or when the supervisor has been gone
        for the grace.
        """
        while not done():
            gone = self.watch.supervisor_deadline(self.opts.supervisor_grace)
            limit = until if gone is None else gone if until is None else min(until, gone)
            item = self.inbound.get(limit)
            if item is not None:
                self._take(item)
                continue
            now = time.monotonic()
            if gone is not None and now >= gone:
                self.supervisor_lost = self.stopping = True
                raise Stopped()
            if until is not None and now >= until:
                return

    def _take(self, item: Item) -> None:
        """Act on one item the moment it arrives."""
        tag, j, data = item
        if tag == "signal":
            raise Stopped()
        if tag == "event":
            self._take_event(j, data)
        elif tag == "relay":
            msg = self.inbox.other(j, data, Relay)
            if msg is not None:
                self.relays.append(msg.message())
        elif tag == "control":
            msg = self.inbox.other(None, data, Control)
            if msg is not None and msg.kind == "stop":
                self.stopping = True
                raise Stopped()
            if msg is not None:
                self.controls.append(msg)
        elif tag == "query":
            self._answer(data)
        elif tag == "alive":
            back = self.watch.on_agent(*data)
            if back is not None:
                # back after an outage (router restart, agent restart): anything newer was lost
                self.refetch.ask(back, self.inbox.last_seq.get(back, -1) + 1)
        elif tag == "supervisor":
            self.watch.on_supervisor(data[1])
            self._say("supervisor " + ("here" if data[1] else "gone: stopping after "
                                       f"{self.opts.supervisor_grace:g} s unless it comes back"))
        elif tag == "matching":
            self.matched = data

    def _handshake(self) -> None:
        rounds = handshake_rounds(self.model.adj, self.sc.init, self.model.has_theta)
        self.hs = Handshake(self.model.adj, self.id, self.core.x, rounds)
        if not self.hs.done:
            self._publish_relay()
        while not self.hs.done:
            while self.relays:
                self.hs.receive(self.relays.pop(0))
            if self.hs.ready():
                self.hs.advance()
                if not self.hs.done:
                    self._publish_relay()
                continue
            self._until(lambda: bool(self.relays), None)

    def _publish_relay(self) -> None:
        payload = encode(Relay.of(self.run, self.hs.message()))
        self.pub_relay.put(payload)
        self.sent["handshake"] += 1
        self.sent["handshake_bytes"] += len(payload)

    def _initial_records(self) -> None:
        theta0 = self.hs.theta if self.model.has_theta else None
        self._publish(self.core.initial_record(theta0))
        self._until(lambda: not self.missing_initial, None)
        self.core.begin()

    def _realtime(self, t0: float, scale: float) -> None:
        core, S = self.core, self.sc.run.steps
        self.clock = clock = RealTimeClock(t0, self.sc.run.h, scale, self.opts.clock_offset,
                                           **self._clock_before)
        every = self.opts.telemetry_every
        # nothing in the loop makes reference cycles: a collector pause would only cost deadlines
        gc.collect()
        gc.disable()
        while core.s < S:
            # records are taken as they arrive; the core queues them for their due boundary
            self._until(lambda: False, time.monotonic() + clock.ahead(core.s + 1))
            clock.mark(core.s + 1)
            self._refetch()
            rec = core.advance()
            if rec is not None:
                self._publish(rec)
            core.control()
            self._log_step()
            if self.ckpt is not None and core.s % CHECKPOINT_EVERY == 0:
                self._checkpoint(now=False)
            if core.s % every == 0:
                self._status(self._telemetry())
        gc.enable()

    # ---- crash and rejoin -----------------------------------------------------------
    def _checkpoint(self, now: bool) -> None:
        clock, began = self.clock, time.perf_counter()
        self.ckpt.submit({
            "agent": self.id, "run": self.run, "t0": self.t0, "scale": self.scale,
            "core": self.core.state(), "inbox": self.inbox.state(),
            "sent_log": list(self.sent_log.records), "sent": self.sent,
            "x_log": self.x_log, "e_log": self.e_log, "restarts": self.restarts,
            "pub_wall": self.pub_wall, "recv_wall": self.recv_wall,
            "clock": self._clock_before if clock is None else {
                "overruns": clock.overruns, "max_lag": clock.max_lag,
                "overrun_steps": clock.overrun_steps}}, now)
        self.ckpt_s.append(time.perf_counter() - began)

    def _restore(self) -> None:
        """Resume from the checkpoint: coast the plant over the time we were down, ask every
        in-neighbour for what it sent meanwhile, announce ourselves with a fresh record."""
        d = checkpoint.load(self.ckpt.path, self.id, self.run)
        self.core = core = AgentCore.restore(self.model, self.id, d["core"])
        self.missing_initial = set()
        self.inbox.restore(d["inbox"])
        self.sent_log.records.extend(d["sent_log"])
        self.sent, self.x_log, self.e_log = d["sent"], d["x_log"], d["e_log"]
        self.restarts, self.pub_wall, self.recv_wall = d["restarts"], d["pub_wall"], d["recv_wall"]
        self.t0, self.scale, self._clock_before = d["t0"], d["scale"], d["clock"]
        self._log_step()
        h, S = self.sc.run.h, self.sc.run.steps
        now = int((time.time() + self.opts.clock_offset - self.t0) * self.scale / h)
        restored = core.s
        while core.s < min(now, S):
            core.coast(1)
            self._log_step()
        for j in self.sub_event:
            self.refetch.ask(j, self.inbox.last_seq.get(j, -1) + 1)
        self._wait_matching()
        self._publish(core.fresh_record())
        core.control()
        self.restarts.append({"checkpoint_step": restored, "resumed_step": core.s,
                              "wall": time.time()})

    def _wait_matching(self) -> None:
        # a fresh session: publish only once the router has told it who subscribes
        self.matched = self.pub_event.matching_status.matching
        self._until(lambda: self.matched, time.monotonic() + MATCH_TIMEOUT_S)

    def _log_step(self) -> None:
        self.x_log[self.core.s] = self.core.x
        self.e_log[self.core.s] = self.core.error_norm

    # ---- helpers ---------------------------------------------------------------------
    def _refetch(self) -> None:
        for j, data in self.refetch.poll():
            self._take_event(j, data, fetched=True)
        for j in self.sub_event:
            first = self.inbox.first_missing(j)
            if first is not None:
                self.refetch.ask(j, first)

    def _take_event(self, j: int, data: bytes, fetched: bool = False) -> None:
        ev = self.inbox.event(j, data, fetched)
        if ev is None:
            return
        if self.missing_initial and ev.step == 0:
            self.core.receive_initial(ev.record())
            self.missing_initial.discard(j)
            return
        self.core.receive(ev.record())
        self.recv_wall.append((ev.agent, ev.seq, time.time()))

    def _answer(self, query: zenoh.Query) -> None:
        key = keys.agent_key(self.run, self.id, "latest")
        try:
            for data in self.sent_log.since(parse_from(query)):
                query.reply(key, data)
        except ValueError as exc:
            self.inbox.count("query")
            query.reply_err(str(exc))
        query.drop()

    def _publish(self, rec) -> None:
        payload = encode(Event.of(self.run, rec))
        self.sent_log.add(rec.seq, payload)
        if self.ckpt is not None and self.t0:
            # on disk before it is sent: a restarted agent must never reuse its sequence number
            self._checkpoint(now=True)
        self.pub_event.put(payload)
        self.pub_wall.append(time.time())
        self.sent["events"] += 1
        self.sent["event_bytes"] += len(payload)

    def _status(self, body: Ready | Telemetry | Summary) -> None:
        self.pub_status.put(encode(Status(self.run, self.id, body)))

    def _counters(self) -> dict:
        c, clock = self.core.counters, self.clock
        return {"step": self.core.s, "events": c.events, "late": c.late, "stale": c.stale,
                "superseded": c.superseded, "overruns": clock.overruns if clock else 0,
                "rejected": dict(self.inbox.rejected), "gaps": self.inbox.gaps,
                "refetched": self.inbox.refetched, "unrecovered": self.inbox.unrecovered(),
                "queries": self.refetch.queries, "duplicates": self.inbox.duplicates,
                "supervisor_outages": self.watch.outages, "supervisor_lost": self.supervisor_lost}

    def _telemetry(self) -> Telemetry:
        return Telemetry(**self._counters(), x=self.core.x.tolist(), e=float(self.core.error_norm),
                         threshold=float(self.core.threshold))

    def summary(self) -> Summary:
        """Everything the report needs from this agent, full precision."""
        clock = self.clock
        return Summary(**self._counters(), event_steps=list(self.core.counters.event_steps),
                       x=self.x_log[:self.core.s + 1].ravel().tolist(),
                       e=self.e_log[:self.core.s + 1].tolist(), restarts=self.restarts,
                       checkpoint_s=self.ckpt_s, sent=dict(self.sent),
                       max_lag=clock.max_lag if clock else 0.0,
                       overrun_steps=clock.overrun_steps if clock else [],
                       pub_wall=self.pub_wall, recv_wall=[list(r) for r in self.recv_wall],
                       scale=clock.scale if clock else None)

    def close(self) -> None:
        """Undeclare everything before the session closes (see ZENOH-NOTES: no hang at exit)."""
        self.watch.undeclare()
        self.clock_q.undeclare()
        self.matching.undeclare()
        for obj in [self.token, self.queryable, self.sub_control, *self.sub_event.values(),
                    *self.sub_relay.values(), self.pub_event, self.pub_relay, self.pub_status]:
            obj.undeclare()
