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

from agent import checkpoint
from agent.clock import SYSTEM, Clock, RealTimeClock
from agent.inbound import Inbound, Item
from agent.refetch import Refetcher, SentLog
from agent.watch import Watch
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


# connect(put, clock_reply, neighbours) -> the link the runtime publishes on
Connect = Callable[[Callable[..., None], Callable[[], bytes], list[int]], Any]


class Stopped(Exception):
    """Stop requested (control message, SIGTERM or SIGINT)."""


class AgentNode:
    """Declarations, phases and the real-time loop of one agent.

    Parameters
    ----------
    connect : callable
        ``connect(put, clock_reply, neighbours)``: the link (``transport.agent.AgentLink`` over
        Zenoh, ``agent.memory.MemoryLink`` in tests) that feeds ``put`` and publishes.
    scenario : Scenario
        The scenario with the rule and init the supervisor asked for.
    opts : AgentOptions
        Id, run id, telemetry rate, clock offset.
    """

    def __init__(self, scenario: Scenario, opts: AgentOptions, connect: Connect,
                 clock: Clock = SYSTEM, inbound: Inbound | None = None) -> None:
        self.sc, self.opts, self.clk = scenario, opts, clock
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
        self.refetch = Refetcher(lambda j, first: self.link.fetch(j, first), clock.monotonic)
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
        self.inbound = Inbound() if inbound is None else inbound
        self.controls: list[Control] = []
        self.awaiting: str | None = None  # the control kind the current phase waits for
        self.ignored_controls = 0
        self.relays: list = []
        self.matched = False
        self.missing_initial = {j + 1 for j in self.core.in_nb}
        self.pub_wall: list[float] = []
        self.recv_wall: list[tuple[int, int, float]] = []
        self._declare(connect)

    def _declare(self, connect: Connect) -> None:
        nbrs = [j + 1 for j in self.core.in_nb]
        self.neighbours = nbrs
        self.watch = Watch(nbrs, self.clk.monotonic)
        # the link's callbacks only queue (agent/inbound.py); this thread does the work
        self.link = connect(self.inbound.put, self._clock_reply, nbrs)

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
        return self.clk.time() + self.opts.clock_offset

    def _ready(self) -> Ready:
        return Ready(socket.gethostname(), os.getpid(), self.hash)

    def _clock_reply(self) -> bytes:
        """Called by the link on the query's arrival (its own thread): read the clock now."""
        return encode(Status(self.run, self.id, ClockReply(self._now(), socket.gethostname(),
                                                           os.getpid())))

    def _on_signal(self, signum: int, _frame: Any) -> None:
        self.stopping = True
        self.inbound.put("signal")  # wakes the blocking wait at once

    def _wait_control(self, kind: str, timeout: float | None = None) -> Control:
        """Block until a control message of ``kind``; Stopped after ``timeout`` s."""
        until = None if timeout is None else self.clk.monotonic() + timeout
        self.awaiting = kind
        self._until(lambda: any(c.kind == kind for c in self.controls), until)
        if not any(c.kind == kind for c in self.controls):
            raise Stopped()
        msg = next(c for c in self.controls if c.kind == kind)
        self.controls.remove(msg)
        self.awaiting = None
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
            now = self.clk.monotonic()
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
            if msg is not None and msg.kind == self.awaiting:
                self.controls.append(msg)
            elif msg is not None:
                self.ignored_controls += 1  # well formed, but not what this phase waits for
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
        elif tag == "router":
            self._say("router " + ("here" if data[1] else "lost: waiting for it to come back"))
        elif tag == "matching":
            self.matched = data
        elif tag == "fetched":
            self._take_event(j, data, fetched=True)
        elif tag == "fetch_done":
            self.refetch.done(j)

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
        self.link.publish("handshake", payload)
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
                                           wall=self.clk.time, **self._clock_before)
        every = self.opts.telemetry_every
        # nothing in the loop makes reference cycles: a collector pause would only cost deadlines
        gc.collect()
        gc.disable()
        while core.s < S:
            # records are taken as they arrive; the core queues them for their due boundary
            self._until(lambda: False, self.clk.monotonic() + clock.ahead(core.s + 1))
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
        now = int((self._now() - self.t0) * self.scale / h)
        restored = core.s
        while core.s < min(now, S):
            core.coast(1)
            self._log_step()
        for j in self.neighbours:
            self.refetch.ask(j, self.inbox.last_seq.get(j, -1) + 1)
        self._wait_matching()
        self._publish(core.fresh_record())
        core.control()
        self.restarts.append({"checkpoint_step": restored, "resumed_step": core.s,
                              "wall": self.clk.time()})

    def _wait_matching(self) -> None:
        # a fresh session: publish only once the router has told it who subscribes
        self.matched = self.link.matching()
        self._until(lambda: self.matched, self.clk.monotonic() + MATCH_TIMEOUT_S)

    def _log_step(self) -> None:
        self.x_log[self.core.s] = self.core.x
        self.e_log[self.core.s] = self.core.error_norm

    # ---- helpers ---------------------------------------------------------------------
    def _refetch(self) -> None:
        for j in self.neighbours:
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
        self.recv_wall.append((ev.agent, ev.seq, self.clk.time()))

    def _answer(self, query) -> None:
        try:
            first = query.first()
        except ValueError as exc:
            self.inbox.count("query")
            query.answer([], str(exc))
            return
        query.answer(self.sent_log.since(first))

    def _publish(self, rec) -> None:
        payload = encode(Event.of(self.run, rec))
        self.sent_log.add(rec.seq, payload)
        if self.ckpt is not None and self.t0:
            # on disk before it is sent: a restarted agent must never reuse its sequence number
            self._checkpoint(now=True)
        self.link.publish("event", payload)
        self.pub_wall.append(self.clk.time())
        self.sent["events"] += 1
        self.sent["event_bytes"] += len(payload)

    def _status(self, body: Ready | Telemetry | Summary) -> None:
        self.link.publish("status", encode(Status(self.run, self.id, body)))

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
        self.link.close()
