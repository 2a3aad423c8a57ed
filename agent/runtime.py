"""One agent's runtime as one explicit state machine: no Zenoh, no blocking, no sleep.

The runtime is moved by what arrives (:meth:`AgentRuntime.take`, one inbound item) and by
time (:meth:`AgentRuntime.on_time` once :meth:`AgentRuntime.next_deadline` has come: a step
boundary, the stop grace, the supervisor's grace, the restore's match timeout). It never
waits itself: a driver does (agent/driver.py blocks on the inbound queue until the next
deadline; devkit/memnet.py runs several runtimes on one fake clock). Phases: agent/phase.py.
"""

from __future__ import annotations

import math
import os
import socket
from pathlib import Path
from typing import Any, Callable

import numpy as np

from agent import checkpoint, restore
from agent.stepclock import SYSTEM, Clock, RealTimeClock
from agent.inbound import Item
from agent.reports import summary, telemetry
from agent.options import CHECKPOINT_EVERY, MATCH_TIMEOUT_S, AgentOptions
from agent.phase import AWAITS, HANDSHAKE_AGAIN, Phase
from agent.publishing import Publisher
from agent.refetch import Refetcher
from agent.state import AgentState, Field, Logbook
from agent.presence import Watch
from protocol.wire.bodies import ClockReply, Ready
from protocol.core import AgentCore, spread
from protocol.handshake import Handshake, handshake_rounds
from protocol.wire.messages import Control, Expect, Inbox, Relay, Status, encode
from protocol.model import Model
from protocol.scenario import Scenario

# connect(put, clock_reply, neighbours) -> the link the runtime publishes on
Connect = Callable[[Callable[..., None], Callable[[], bytes], list[int]], Any]
# telemetry at most this often on the wall clock, whatever the scale (--telemetry-every is
# the least number of steps between two): 5 a second, more than the live dashboard's 4
# redraws (10 a second of 100 agents' telemetry costs a fifth of a run's CPU: encoding,
# both Zenoh ends, the supervisor's decoding and its log)
TELEMETRY_PERIOD_S = 0.2
# ... and at most this many samples a second from the whole run: beyond 40 agents the period
# grows with N (0.5 s at 100 agents). At 100 agents with records flowing a sample cost its agent
# about 240 us of CPU and the supervisor's decode and log as much again (docs/performance.md)
TELEMETRY_RATE_MAX = 200.0


def telemetry_period(N: int) -> float:
    """Wall seconds between two telemetry samples of one agent in a run of N agents."""
    return max(TELEMETRY_PERIOD_S, N / TELEMETRY_RATE_MAX)

# a stop's reason (supervisor/run/network_run.py _stop) as an agent's log says it
STOP_WHY = {"refused": "start refused (its log.txt says why: a clock off, another scenario, "
                       "rule or init)", "interrupted": "interrupted (a signal to the supervisor)",
            "error": "an error in the supervisor"}
# agent i takes its boundaries (i - 1) / N of this fraction of a step after the deadline, so
# that N agents do not all wake at the same instant; a record made at step s is needed at
# s + 1: with the spread a record still has at least 3/4 of a step of wall time to arrive (a
# slower one is late: applied exactly at its stamp and counted, as without the spread)
PHASE_SPREAD = 0.25


# boundaries rehearsed on a twin of the core just before the first: the first steps after the
# wait for the start found code, matrices and pages cold in every agent at once (overruns at
# steps 1-4, at scale 16 in most runs); rehearsed, the first real step is like any other
PREROLL_STEPS = 5


def checkpoint_phase(agent: int, N: int) -> int:
    """The step of each :data:`CHECKPOINT_EVERY` at which agent ``agent`` checkpoints.

    Spread by id, as the telemetry: checkpointing at the same boundary, ten agents pickled
    about 1 ms each at once on two cores, every 20 steps, and the records of those boundaries
    took 16-29 ms to be stamped at their receivers (late at scale 0.5; docs/performance.md).
    """
    return spread(agent - 1, N, CHECKPOINT_EVERY)


def telemetry_lag(agent: int, N: int, every: int) -> int:
    """Steps after each telemetry step at which agent ``agent`` sends its sample of it.

    The dashboard's consensus error needs every agent's state at the same steps, but N agents
    publishing at one boundary is a burst the router, the supervisor and both cores feel (at
    N = 100 it made the telemetry steps the overrun steps); spread by id over the period, the
    samples of one step still all arrive within a period.
    """
    return spread(agent - 1, N, every)


def phase_offset(agent: int, N: int) -> float:
    """Agent ``agent``'s fixed phase within the step, as a fraction of a step in [0, 1/4)."""
    return PHASE_SPREAD * (agent - 1) / N


class AgentRuntime:
    """Handshake, initial records, start, real-time loop, stop and restore of one agent.

    Parameters
    ----------
    scenario : Scenario
        The scenario with the rule and init the supervisor asked for.
    opts : AgentOptions
        Id, run id, telemetry rate, clock offset, graces, checkpoints.
    connect : callable
        ``connect(put, clock_reply, neighbours)``: the link (``transport.agent_link.AgentLink``
        over Zenoh, ``devkit.memnet.MemoryLink`` in tests) that feeds ``put`` and publishes.
    put : callable
        ``put(tag, agent, data)`` of the inbound queue the driver feeds :meth:`take` from.
    clock : Clock
        Wall and monotonic time (``devkit.memnet.FakeClock`` in tests).
    say : callable
        Where the runtime's log lines go.
    """

    def __init__(self, scenario: Scenario, opts: AgentOptions, connect: Connect,
                 put: Callable[..., None], clock: Clock = SYSTEM,
                 say: Callable[[str], None] | None = None) -> None:
        self.sc, self.opts, self.clk = scenario, opts, clock
        self.id, self.run = opts.agent_id, opts.run
        self.say = say or (lambda line: print(f"etcnet agent {self.id}: {line}", flush=True))
        model = Model(scenario)
        core = AgentCore(model, self.id)
        inbox = Inbox(Expect(self.run, None, model.n, model.theta_size, model.N,
                             scenario.run.steps, self.now))
        self.hash, self.parts = model.hash, model.parts
        self.phase = Phase.RESTORING if opts.restore else Phase.HANDSHAKE
        self.due: float | None = None  # monotonic deadline of the phase (step, grace, timeout)
        self.gone: float | None = None  # when the supervisor will have been gone its grace
        self.stopping = self.matched = False
        self.neighbours = [j + 1 for j in core.in_nb]
        ckpt = None if opts.checkpoint_dir is None else checkpoint.Writer(
            checkpoint.path_for(Path(opts.checkpoint_dir), self.id))
        self.S = scenario.run.steps
        self.ckpt_phase = checkpoint_phase(self.id, scenario.N)
        self.ckpt_owed: int | None = None  # the step since which a checkpoint is owed
        self.telemetry_every = opts.telemetry_every
        self.telemetry_lag = 0
        self.preroll = 0  # boundaries still to rehearse on ``twin`` before the first
        self.wake_step = 0  # the boundary the driver waits for (next_wake); those before: late
        self.let_pass = 0  # boundaries taken after their deadline, having nothing to do
        self.twin: AgentCore | None = None
        self.ignored_controls = 0
        # called once each record is handed to the transport (the driver's boost ends there)
        self.after_send: Callable[[], None] = lambda: None
        self.relays: list = []
        self.hs: Handshake | None = None
        self.offset = 0.0  # wall seconds after each deadline it takes its boundary (phase_offset)
        self.restored_from = 0  # the step of the checkpoint a restored agent resumed from
        # the link's callbacks only queue; the driver hands each item to take()
        self.link = connect(put, self._clock_reply, self.neighbours)
        self.state = AgentState(
            self.id, self.run, model, self.S, core, inbox, Logbook(self.S, core),
            Publisher(self.link, self.run, self.id, clock.time, self._note_before_send,
                      self._after_send),
            Refetcher(lambda j, first: self.link.fetch(j, first), clock.monotonic),
            Watch(self.neighbours, clock.monotonic), ckpt,
            missing_initial=set(self.neighbours))

    # what reports and checkpoints are made of: fields of ``self.state`` (agent/state.py)
    model, core, inbox, book, out = Field(), Field(), Field(), Field(), Field()
    refetch, watch, ckpt, clock, clock_before = Field(), Field(), Field(), Field(), Field()
    t0, scale, supervisor_lost, missing_initial = Field(), Field(), Field(), Field()

    # ---- what drives it -----------------------------------------------------------
    def begin(self) -> None:
        """The first transition: a restored agent sets itself back and waits to be matched."""
        if self.phase is Phase.RESTORING:
            self._restore()

    def next_deadline(self) -> float | None:
        """Monotonic time of the next :meth:`on_time` (None: only an item can move it)."""
        if self.phase is Phase.STOPPED:
            return None
        gone = self.gone
        if gone is None or self.due is None:
            return self.due if gone is None else gone
        return min(gone, self.due)

    def next_wake(self) -> float | None:
        """Monotonic time the driver may wait to when nothing arrives: :meth:`next_deadline`,
        or a later boundary's when the ones before it have nothing to do.

        A boundary with nothing to do is a quiet step the core knows ahead (no record due, no
        own event, no telemetry sample, checkpoint or the last step): the driver takes it
        late, with the next one that has something to do, or when an item arrives, first
        (:meth:`catch_up`). Its results are the same; only its deadline is gone (such a
        boundary is never an overrun). A waiting agent costs nothing, and at 100 agents a
        per-step wake-up is most of a step's CPU (docs/performance.md). The boundary it wakes
        for is kept (``wake_step``): :meth:`catch_up` and the overrun count read it.
        """
        due = self.next_deadline()
        w = self._wake_step()
        self.wake_step = w
        if due is None or w <= self.core.s + 1:
            return due
        wake = self.due + (w - self.core.s - 1) * self.clock.step_wall
        return wake if self.gone is None else min(wake, self.gone)

    def _wake_step(self) -> int:
        """The next boundary with something to do (see :meth:`next_wake`)."""
        s = self.core.s
        if (not self.opts.coalesce or self.phase is not Phase.RUNNING or self.preroll
                or self.inbox.missing):
            return s + 1
        known, event = self.core.quiet_ahead()
        # up at the boundary before an own event: the ones let pass are caught up there, and
        # the record goes out at its own deadline, not after a catch-up
        w = max(s + known - 1, s + 1) if event else s + known + 1
        if event and known == 1:
            # the event is the next boundary: its record made and encoded now, so that only
            # the sending is left at its deadline (a step that made its record there woke cold
            # and took 0.3-0.4 ms to send it at N = 6: docs/performance.md)
            rec = self.core.prepare_event()
            if rec is not None and self.core.apply_ahead():
                rec = self.core.prepare_event()  # records due at the event came first: made again
            if rec is not None:
                self.out.prepare(rec)
        every, lag = self.telemetry_every, self.telemetry_lag
        # the last boundary has nothing of its own to do: the summary waits for the one after
        sample = max(every, ((s - lag) // every + 1) * every) + lag  # step 0 has no sample
        w = min(w, sample, self.S + 1)
        if self.ckpt is not None:
            w = min(w, s + 1 if self.ckpt_owed is not None else
                    s + CHECKPOINT_EVERY - (s - self.ckpt_phase) % CHECKPOINT_EVERY)
        return max(w, s + 1)

    def event_made(self) -> bool:
        """Whether the next boundary is an own event whose record is made (:meth:`_wake_step`):
        a record due there is best taken as it arrives (``AgentCore.apply_ahead``)."""
        return self.out.made is not None

    def catch_up(self, at: float = 0.0, mono: float | None = None) -> bool:
        """Before an item that arrived at wall time ``at`` (0: now, or monotonic ``mono``) is
        taken, the boundaries the driver let pass (:meth:`next_wake`) whose deadline came before
        it: taken when they were due, they would not have seen it either. Whether any was."""
        if self.phase is not Phase.RUNNING:
            return False
        if mono is None:
            mono = self.clk.monotonic()
            mono = mono - (self.clk.time() - at) if at else mono
        if self.phase is not Phase.RUNNING or self.preroll or self.due > mono:
            return False
        # the boundaries before wake_step whose deadline came: due, due + one step, ...
        passed = min(self.wake_step - 1 - self.core.s,
                     math.floor((mono - self.due) / self.clock.step_wall) + 1)
        if passed <= 0:
            return False
        self._let_pass(passed)
        return True

    def _let_pass(self, steps: int) -> None:
        """``steps`` boundaries let pass, in one go: what :meth:`_step` does at such a
        boundary, without what :meth:`_wake_step` made sure none of them has (a record sent or
        waiting, a sample, a checkpoint, a refetch, a deadline to mark). At 100 agents most
        boundaries are let pass (35,000 of 40,000 with events): one at a time they were most of
        a quiet agent's CPU (docs/performance.md, "Boundaries let pass in one go")."""
        core, book, out = self.core, self.book, self.out
        for _ in range(steps):
            rec = core.step()
            if rec is not None:  # never planned so (the wake is the boundary before an event)
                out.record(rec)
            book.step(core)
        self.let_pass += steps
        self._next_boundary()

    def deadline_after(self, at: float) -> float:
        """Monotonic instant of the first boundary whose deadline comes after wall time ``at``:
        the boundary at which :meth:`catch_up` for an item that arrived at ``at`` stops."""
        until = self.clk.monotonic() - (self.clk.time() - at)
        due = self.due
        if due is None or due > until:
            return until if due is None else due
        return due + (math.floor((until - due) / self.clock.step_wall) + 1) * self.clock.step_wall

    def on_time(self, now: float) -> None:
        """Time is ``now`` (monotonic): act on every deadline that has come."""
        gone = self.gone
        if gone is not None and now >= gone and self.phase is not Phase.STOPPED:
            self.supervisor_lost = self.stopping = True
            self._end()
        elif self.due is not None and now >= self.due:
            if self.phase is Phase.RUNNING:
                self._step()
            elif self.phase is Phase.RESTORING:
                self._resume()  # not matched in MATCH_TIMEOUT_S: publish anyway
            elif self.phase is Phase.FINISHING:
                self._finish()
            elif self.phase is Phase.SUMMARY_SENT:
                self._to(Phase.STOPPED)

    def take(self, item: Item) -> None:
        """Act on one inbound item the moment it arrives."""
        if self.phase is not Phase.STOPPED:
            self._take[item.tag](self, item)

    # ---- transitions --------------------------------------------------------------
    def _to(self, phase: Phase, due: float | None = None) -> None:
        self.phase, self.due = phase, due

    def _end(self) -> None:
        """Send the summary (once) and stop, or wait for the supervisor's stop."""
        if self.phase is Phase.SUMMARY_SENT:
            self._to(Phase.STOPPED)
            return
        if self.ckpt is not None:
            self.ckpt.flush()
        self.out.status(summary(self.state))
        self.say(f"stopped at step {self.core.s}; summary sent"
                 + (" (the supervisor was gone)" if self.supervisor_lost else ""))
        if self.stopping:
            self._to(Phase.STOPPED)
        else:
            self._to(Phase.SUMMARY_SENT, self.clk.monotonic() + self.opts.stop_grace)

    def _finish(self) -> None:
        """The boundary after the last: the samples still owed, then the summary."""
        s = self.core.s
        for late in range(s - self.telemetry_lag + 1, s + 1):
            self._telemetry(late)  # a common step of the last period, not yet sent
        self._end()

    def _stop(self) -> None:
        self.stopping = True
        self._end()

    def _on_handshake(self, hash_: str) -> None:
        if hash_ != self.hash:
            # not our run's scenario: say so (the supervisor refuses us by name), go no further
            self.out.status(self._ready())
            self._end()
            return
        rounds = handshake_rounds(self.model.adj, self.sc.init, self.model.has_theta)
        self.hs = Handshake(self.model.adj, self.id, np.array(self.core.x, dtype=float), rounds)
        if not self.hs.done:
            self.out.relay(self.hs.message())
        self._to(Phase.RELAYING)
        self._relaying()

    def _relaying(self) -> None:
        hs = self.hs
        while True:
            while self.relays:
                hs.receive(self.relays.pop(0))
            if hs.done:
                self._initial()
                return
            if not hs.ready():
                return
            hs.advance()
            if not hs.done:
                self.out.relay(hs.message())

    def _initial(self) -> None:
        theta0 = self.hs.theta if self.model.has_theta else None
        self.out.record(self.core.initial_record(theta0))
        self._to(Phase.INITIAL)
        self._initial_held()

    def _initial_held(self) -> None:
        if self.missing_initial:
            return
        self.core.begin()
        self.out.status(self._ready())
        self.say("ready (handshake done, every initial record held)")
        self._to(Phase.READY)

    def _on_start(self, t0: float, scale: float) -> None:
        self.t0, self.scale = t0, scale
        self.say(f"start: t0 = {t0:.3f}, scale {scale:g}")
        self._run()

    def _run(self) -> None:
        self.clock = clock = RealTimeClock(self.t0, self.sc.run.h, self.scale, self.opts.clock_offset,
                                           wall=self.clk.time, **self.clock_before)
        per_period = telemetry_period(self.model.N) / clock.step_wall  # inf for a scale near 1e308
        self.telemetry_every = every = max(self.opts.telemetry_every, math.ceil(per_period - 1e-9)
                                           if math.isfinite(per_period) else self.sc.run.steps)
        self.telemetry_lag = telemetry_lag(self.id, self.model.N, every)
        self.offset = phase_offset(self.id, self.model.N) * clock.step_wall
        fresh = self.core.s == 0  # a restored agent resumes at once, nothing to rehearse
        self.preroll = PREROLL_STEPS if fresh else 0
        self.twin = self.core.twin() if fresh else None
        # the first boundaries planned now, with the start's lead, not at the first wake-up:
        # all N agents planning there made the first steps the overrun steps
        self.core.quiet_ahead()
        self._next_boundary()

    def _next_boundary(self, mono: float | None = None, wall: float | None = None) -> None:
        """Wait for the next boundary; ``mono`` and ``wall``: one instant on both clocks."""
        s = self.core.s
        if mono is None:
            mono, wall = self.clk.monotonic(), self.now()
        # the summaries (and the last samples) wait one boundary: sent at the last one, N of
        # them were a burst that made the agents later in the step miss that last boundary
        self.phase = Phase.RUNNING if s < self.S else Phase.FINISHING
        self.due = mono + (self.clock.t0 + (s + 1 - self.preroll) * self.clock.step_wall
                           + self.offset) - wall

    def _step(self) -> None:
        """One boundary: records were taken as they arrived, the core queued them."""
        core, mono, wall = self.core, self.clk.monotonic(), self.now()
        if self.preroll:
            self._rehearse(mono, wall)
            return
        if core.s + 1 >= self.wake_step:
            self.clock.mark(core.s + 1, wall - self.offset)  # lag behind its own phase
        else:
            self.let_pass += 1  # a boundary let pass has no deadline (next_wake)
        if self.inbox.missing:
            self._refetch()
        rec = core.step()
        if rec is not None:
            self.out.record(rec)
        else:
            self.out.made = None  # made ahead for an event a rule then did not fire (event_made)
        self.book.step(core)
        if self.ckpt is not None:
            self._checkpoint(sent=rec is not None)
        self._telemetry(core.s - self.telemetry_lag)
        self._next_boundary(mono, wall)

    def _checkpoint(self, sent: bool) -> None:
        """Every :data:`CHECKPOINT_EVERY` steps at this agent's phase, and once after each
        record sent; not at a boundary that sent a record, unless it is a period overdue: a
        pickle right after the publish delayed that record's way out by as much (about 1 ms; at
        scale 4 the median transit went from 1.0 to 2.1 ms, docs/performance.md)."""
        s = self.core.s
        if self.ckpt_owed is None and (s - self.ckpt_phase) % CHECKPOINT_EVERY == 0:
            self.ckpt_owed = s
        if self.ckpt_owed is not None and (not sent or s - self.ckpt_owed >= CHECKPOINT_EVERY):
            self.ckpt_owed = None
            restore.snapshot(self.state)

    def _rehearse(self, mono: float, wall: float) -> None:
        """A boundary before the first: the twin steps (nothing is sent, nothing counted)."""
        self.twin.step()
        self.preroll -= 1
        if not self.preroll:
            self.twin = None
        self._next_boundary(mono, wall)

    def _telemetry(self, common: int) -> None:
        """The sample of step ``common`` if it is a telemetry step (sent ``telemetry_lag``
        steps after it)."""
        if common > 0 and common % self.telemetry_every == 0:
            self.out.status(telemetry(self.state, common))

    def _restore(self) -> None:
        self.restored_from = restore.load_into(self.state, self.now())
        # a fresh session: publish only once the router has told it who subscribes
        self.matched = self.link.matching()
        if self.matched:
            self._resume()
        else:
            self._to(Phase.RESTORING, self.clk.monotonic() + MATCH_TIMEOUT_S)

    def _resume(self) -> None:
        core = self.core
        self.out.record(core.fresh_record())
        core.control()
        self.book.restarts.append({"checkpoint_step": self.restored_from, "resumed_step": core.s,
                                   "wall": self.clk.time()})
        self._run()

    # ---- items --------------------------------------------------------------------
    def _take_signal(self, item: Item) -> None:
        self._stop()

    def _take_event(self, item: Item, fetched: bool = False) -> None:
        ev = self.inbox.event(item.agent, item.data, fetched)
        if ev is None:
            return
        if self.missing_initial and ev.step == 0:
            self.core.receive_initial(ev.record())
            self.missing_initial.discard(item.agent)
            if self.phase is Phase.INITIAL:
                self._initial_held()
            return
        self.core.receive(ev.record())
        if self.phase is Phase.RUNNING and self.event_made():
            self.core.apply_ahead()  # the own event next: its record made again before it
        taken = self.clk.time()
        self.book.recv_wall.append((ev.agent, ev.seq, item.at or taken, taken))

    def _take_relay(self, item: Item) -> None:
        msg = self.inbox.other(item.agent, item.data, Relay)
        if msg is None:
            return
        self.relays.append(msg.message())
        if self.phase is Phase.RELAYING:
            self._relaying()

    def _take_control(self, item: Item) -> None:
        msg = self.inbox.other(None, item.data, Control)
        if msg is None:
            return
        if msg.kind == "stop":
            if msg.body.reason != "end":
                # a refused start, an interrupted or failed run: the agent's own host says why
                self.say(f"the supervisor stopped the run: {STOP_WHY.get(msg.body.reason, msg.body.reason)}")
            self._stop()
        elif (msg.kind == "handshake" and self.phase in HANDSHAKE_AGAIN
              and msg.body.hash == self.hash):
            # the supervisor saw a session come back during the handshake (supervisor/run/network_run.py)
            self.out.handshake_again()
        elif msg.kind != AWAITS.get(self.phase):
            self.ignored_controls += 1  # well formed, but not what this phase waits for
        elif msg.kind == "handshake":
            self._on_handshake(msg.body.hash)
        else:
            self._on_start(msg.body.t0, msg.body.scale)

    def _take_query(self, item: Item) -> None:
        query = item.data
        try:
            first = query.first()
        except ValueError as exc:
            self.inbox.count("query")
            query.answer([], str(exc))
            return
        query.answer(self.out.sent_log.since(first))

    def _take_alive(self, item: Item) -> None:
        back = self.watch.on_agent(*item.data)
        if back is not None:
            # back after an outage (router restart, agent restart): anything newer was lost
            self.refetch.ask(back, self.inbox.last_seq.get(back, -1) + 1)

    def _take_supervisor(self, item: Item) -> None:
        here = item.data[1]
        self.watch.on_supervisor(here)
        self.gone = self.watch.supervisor_deadline(self.opts.supervisor_grace)
        self.say("supervisor " + ("here" if here else "gone: stopping after "
                                  f"{self.opts.supervisor_grace:g} s unless it comes back"))

    def _take_router(self, item: Item) -> None:
        self.say("router " + ("here" if item.data[1] else "lost: waiting for it to come back"))

    def _take_matching(self, item: Item) -> None:
        self.matched = item.data
        if self.matched and self.phase is Phase.RESTORING:
            self._resume()

    def _take_fetched(self, item: Item) -> None:
        self._take_event(item, fetched=True)

    def _take_fetch_done(self, item: Item) -> None:
        self.refetch.done(item.agent)

    _take = {"signal": _take_signal, "event": _take_event, "relay": _take_relay,
             "control": _take_control, "query": _take_query, "alive": _take_alive,
             "supervisor": _take_supervisor, "router": _take_router, "matching": _take_matching,
             "fetched": _take_fetched, "fetch_done": _take_fetch_done}

    # ---- helpers ------------------------------------------------------------------
    def now(self) -> float:
        """This agent's wall clock (with the injected offset of tests)."""
        return self.clk.time() + self.opts.clock_offset

    def _ready(self) -> Ready:
        return Ready(socket.gethostname(), os.getpid(), self.hash, self.parts)

    def _clock_reply(self) -> bytes:
        """Called by the link on the query's arrival (its own thread): read the clock now."""
        return encode(Status(self.run, self.id, ClockReply(self.now(), socket.gethostname(),
                                                           os.getpid())))

    def _note_before_send(self, seq: int, payload: bytes) -> None:
        if self.ckpt is not None and self.t0:
            # on disk before it is sent: a restarted agent must never reuse its sequence number
            self.ckpt.sending(self.run, seq, payload)

    def _after_send(self) -> None:
        self.after_send()
        if self.ckpt is not None and self.t0 and self.ckpt_owed is None:
            self.ckpt_owed = self.core.s  # the state with the record sent, at the next boundary

    def _refetch(self) -> None:
        # sequence numbers known lost, by in-neighbour (most steps: every set empty)
        for j, missing in self.inbox.missing.items():
            if missing:
                self.refetch.ask(j, min(missing))

    def close(self) -> None:
        """Undeclare everything before the session closes (docs/design.md section 8: no hang at exit)."""
        self.link.close()
