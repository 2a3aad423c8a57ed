"""One network run: launch N agents, handshake, clock check, start, record, stop, report.

This module knows no Zenoh: it talks through a :class:`transport.supervisor_link.SupervisorLink`
whose callbacks, like the process-exit watchers, only queue. The supervisor blocks on that one
queue, up to its next deadline (the dashboard's refresh, a DELETE to judge, the join timeout,
the horizon), and keeps what it knows of each agent in one lifecycle per agent
(:class:`supervisor.run.lifecycle.Fleet`).
"""

from __future__ import annotations

import os
import queue
import subprocess
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

from protocol.wire import keys
from transport.settings import agent_user
from protocol.wire.bodies import Handshake, Ready, Start, Stop, Summary, Telemetry, data_of
from protocol.fingerprint import difference, fingerprint_parts
from protocol.errors import RejectError
from protocol.wire.messages import Claim, Control, Expect, Inbox, RunScenario, Status, decode, encode
from protocol.scenario import Scenario
from supervisor.run.claims import Claims
from supervisor.run.clock_check import measure
from supervisor.view.dashboard import Dashboard, View
from supervisor.run.endings import Interrupted, NotStarted, Signals, StartRefused, guarded
from supervisor.run.exits import watch_exit
from supervisor.run.restarts import Restarter
from supervisor.run.launcher import Launcher
from supervisor.run.lifecycle import GONE, Change, Fleet, State
from supervisor.runfolder.recorder import Recorder
from supervisor.runfolder.report import write_outputs
from supervisor.runfolder.result import RunResult
from supervisor.credentials import Secrets
from transport import sched
from transport.supervisor_link import SupervisorLink

Item = tuple[str, str, Any]
# while waiting for external agents, a line on who joined and who is missing this often
WHO_EVERY_S = 5.0
EXIT_CODE_WAIT_S = 2.0  # how long an exit may wait for its code from the fork server
# the dashboard (and the router check without an etcnet router's token) this often
REFRESH_S = 1.0
# while the agents run, what arrived is taken in batches at most this often: N agents'
# telemetry woke the supervisor once a message, and the wake-up was half of its CPU
BATCH_S = 0.02
# the handshake sent again at most this often while agents come back during it
HANDSHAKE_AGAIN_S = 1.0


@dataclass(frozen=True)
class RunOptions:
    """Everything ``etcnet run`` was told, checked."""

    scenario_path: str
    out: Path
    scale: float
    external: bool = False
    telemetry_every: int = 5
    grace: float = 3.0
    start_lead: float = 0.5
    join_timeout: float = 60.0
    endpoint: str = ""
    agent_flags: tuple[str, ...] = ()
    run_id: str = ""
    clock_tolerance: float | None = None
    secrets: Secrets | None = None
    supervisor_grace: float = 5.0
    client: bool = False
    restart: bool = False
    launcher: str = "fork"
    rt_priority: int = 0  # its Zenoh threads under SCHED_FIFO at it from the start (0: off)


@dataclass
class Progress:
    """What the supervisor has seen of the run: every agent's lifecycle, how the run ended."""

    fleet: Fleet
    events_seen: dict[int, list[int]] = field(default_factory=dict)
    ending: str = "complete"
    signal: str | None = None
    ending_detail: str | None = None
    t0: float | None = None
    clocks: dict[int, dict] = field(default_factory=dict)


class Supervisor:
    """One network run over a link (the embedded router's session or a client of one).

    Parameters
    ----------
    connect : callable
        ``connect(put, scenario)``: the run's :class:`SupervisorLink`, its callbacks feeding
        ``put``, its scenario queryable answering ``scenario()``.
    fault : callable, optional
        A test hook: called at the start of the monitor phase (``tests/test_endings.py``
        raises from it to show how an unexpected exception ends a run).
    """

    def __init__(self, connect: Callable[[Callable[[Item], None], Callable[[], bytes]], SupervisorLink],
                 sc: Scenario, opts: RunOptions, fault: Callable[[], None] | None = None) -> None:
        self.sc, self.opts, self.fault = sc, opts, fault
        self.run = opts.run_id
        self.rec = Recorder(opts.out)
        self.launcher = Launcher(opts.out / "agents", opts.launcher)
        self.fleet = Fleet(sc.N, time.time, self._note, external=opts.external)
        self.p = Progress(self.fleet)
        self.trace: str | None = None  # the traceback of an unexpected error, if one ended the run
        self.view = View(sc.N, sc.run.h, sc.run.T)
        n, N = sc.n, sc.N
        theta = (N - 1) * n if sc.trigger.instance.carries_theta else 0
        self.inbox = Inbox(Expect(self.run, None, n, theta, N, sc.run.steps, time.time))
        self.hash, self.parts = fingerprint_parts(sc)
        # every callback only queues; the main thread blocks on the queue (no polling)
        self.q: queue.SimpleQueue[Item] = queue.SimpleQueue()
        self.router_check = True  # check the router at the next wake
        # during the handshake: an agent came back (its session was closed: relays lost both
        # ways), so the handshake goes again, at most every HANDSHAKE_AGAIN_S
        self.handshaking = self.handshake_again = False
        self.handshake_again_at = 0.0
        # the ids: granted to claims from the main loop, one after the other (claims.py); an
        # id is held while its agent's token (the set the dashboard shows) or claimant's is live
        self.claims = Claims(self.run, N, time.time, lambda k: k in self.view.alive,
                             lambda: self.fleet.started, lambda line, echo: self.rec.log(line, echo=echo))
        # what a watcher is told the run is: the file as it was read for this run
        self.scenario_text = Path(opts.scenario_path).read_text()
        self.link = connect(self.q.put, self._scenario_reply)
        self.restarter = Restarter(self.launcher, self.fleet, self.rec, self._checkpoints(),
                                   self._agent_argv, self._watch) if opts.restart else None

    # ---- phases -----------------------------------------------------------------
    def execute(self, signals: Signals | None = None) -> dict:
        """Run every phase; however it ends, stop everyone and write the run folder.

        ``signals`` (armed by the caller) turns SIGINT and SIGTERM into :class:`Interrupted`;
        it is disarmed before the stop, so a second signal cannot cut the report short.
        """
        guarded(self._phases, self._ended)
        if signals is not None:
            signals.disarm()
        guarded(self._stop, self._ended)
        self._judge()
        # the reference run and the figures take seconds (tens at 100 agents): said, or a user
        # sees nothing between the agents' exits and the last line
        self.rec.log("agents done; writing the run folder (the reference run, figures, report.md, "
                     "run.mcap)")
        return write_outputs(self.result(), self.rec)

    def result(self) -> RunResult:
        """What the run produced, for the run folder."""
        p, fleet, N = self.p, self.fleet, self.sc.N
        return RunResult(
            self.sc, Path(self.opts.scenario_path), self.opts.out, self.run, self.opts.scale,
            fleet.summaries(), [fleet.lives[i].state.value for i in range(1, N + 1)],
            t0=p.t0, log_wall0=self.rec.wall_start, events_seen=p.events_seen,
            agents_lost=sorted(fleet.lost()), outages=[(a, b) for a, b in fleet.outages],
            restarts=self._restarts(), clocks=p.clocks, ending=p.ending, signal=p.signal,
            ending_detail=p.ending_detail, rejected_at_supervisor=dict(self.inbox.rejected),
            claims=self.claims.counts())

    def _restarts(self) -> list[dict]:
        """What the supervisor saw of each restart, with what the restarted agent said of it."""
        out: list[dict] = []
        summaries = self.fleet.summaries()
        for r in self.fleet.restarts:
            said = summaries.get(r.agent, {}).get("restarts", [])
            nth = sum(1 for q in out if q["agent"] == r.agent)
            # an agent that died again before its next checkpoint forgot that restart
            resumed = said[nth] if nth < len(said) else {}
            rel = {k: (getattr(r, k) - r.died) if getattr(r, k) is not None else None
                   for k in ("respawned", "back", "first_record")}
            died_sim = (r.died - (self.p.t0 or 0.0)) * self.opts.scale
            out.append({"agent": r.agent, "died_sim": died_sim,
                        "restarted_after_s": rel["respawned"], "back_after_s": rel["back"],
                        "first_record_after_s": rel["first_record"],
                        "checkpoint_step": resumed.get("checkpoint_step"),
                        "resumed_step": resumed.get("resumed_step")})
        return out

    def _phases(self) -> None:
        self._launch()
        self._wait(lambda: len(self.fleet.joined()) == self.sc.N, "every agent's liveliness token")
        self.rec.log(f"all {self.sc.N} agents joined; handshake")
        self._control(Handshake(self.hash))
        self.handshaking = True
        self._wait(self._all_ready, "every agent ready")
        self.handshaking = False
        self._check_clocks()
        self.p.t0 = time.time() + self.opts.start_lead
        self.rec.log(f"start: t0 = {self.p.t0:.3f}, scale {self.opts.scale:g}")
        self._control(Start(self.p.t0, self.opts.scale))
        self.fleet.start()
        if self.opts.rt_priority:
            # the router's threads (or the client session's) are on every record's path
            # (transport/sched.py); the supervisor's Python threads are not
            n = sched.zenoh_threads(self.opts.rt_priority)
            self.rec.log(f"{n} Zenoh threads under SCHED_FIFO at priority {self.opts.rt_priority}")
        if self.fault is not None:
            self.fault()
        try:
            self._monitor()
        finally:
            if self.opts.rt_priority:
                sched.ordinary()

    def _ended(self, ending: str, detail: str, exc: BaseException) -> None:
        """Record the first way the run ended (a later error while stopping is only logged)."""
        if self.p.ending != "complete":
            self.rec.log(f"also while stopping: {ending} {detail}", echo=False)
            return
        self.p.ending, self.p.ending_detail = ending, detail or None
        if isinstance(exc, Interrupted):
            self.p.signal = exc.name
            self.rec.log(f"interrupted ({exc.name}): stopping every agent")
        elif ending == "refused":
            self.rec.log(f"START REFUSED: {detail}")
        else:
            self.rec.log(f"RUN ENDED ({ending}): {detail}")
            if ending == "error":
                self.trace = "".join(traceback.format_exception(exc))
                self.rec.log(self.trace, echo=False)

    def _judge(self) -> None:
        """A run that reached its end without every agent's full summary lost agents."""
        S = self.sc.run.steps
        full = {a for a, s in self.fleet.summaries().items() if s["step"] == S}
        if self.p.ending == "complete" and (self.fleet.lost() or len(full) < self.sc.N):
            self.p.ending = "lost"
            missing = sorted(set(range(1, self.sc.N + 1)) - full)
            self.p.ending_detail = f"agents without a summary at step {S}: {missing}"

    def _launch(self) -> None:
        if self.opts.external:
            self.rec.log(f"waiting for {self.sc.N} external agents of run {self.run}")
            return
        for i in range(1, self.sc.N + 1):
            proc = self.launcher.spawn(i, self._agent_argv(i))
            self.fleet.launched(i)
            self._watch(i, proc.pid)
            self.rec.log(f"agent {i}: pid {proc.pid}", echo=False)

    def _watch(self, agent: int, pid: int) -> None:
        watch_exit(agent, pid, self.q.put)

    def _agent_argv(self, i: int) -> list[str]:
        argv = [self.opts.scenario_path, "--id", str(i), "--run", self.run,
                "-e", self.opts.endpoint, "--telemetry-every", str(self.opts.telemetry_every),
                "--rule", self.sc.trigger.spec, "--init", self.sc.init,
                "--supervisor-grace", str(self.opts.supervisor_grace), "--parent", str(os.getpid()),
                *self.opts.agent_flags]
        if self.opts.secrets is not None:
            argv += ["--credentials", str(self.opts.secrets.cred(agent_user(i)))]
        if self.opts.restart:
            argv += ["--checkpoint", str(self._checkpoints())]
        return argv

    def _checkpoints(self) -> Path:
        folder = (self.opts.out / "checkpoints").resolve()
        folder.mkdir(parents=True, exist_ok=True)
        return folder

    def _all_ready(self) -> bool:
        """Every agent ready; one whose scenario differs from ours is refused by name."""
        readies = self.fleet.readies()
        for agent, ready in sorted(readies.items()):
            if ready["hash"] != self.hash:
                raise StartRefused(f"agent {agent} runs another scenario, rule or init: its "
                                   f"{difference(self.parts, ready['parts'])}; hash "
                                   f"{ready['hash']} against the supervisor's {self.hash}")
        return len(readies) == self.sc.N

    def _check_clocks(self) -> None:
        # t0 is a wall-clock instant: an agent whose clock is off runs its boundaries off
        tol = self.opts.clock_tolerance
        tol = self.sc.run.h / (10 * self.opts.scale) if tol is None else tol
        bad = []
        for i in range(1, self.sc.N + 1):
            reading = measure(self.link.clock_replies, i, self.inbox)
            if reading is None:
                raise StartRefused(f"agent {i} did not answer the clock query")
            self.p.clocks[i] = {**asdict(reading), "tolerance": tol}
            self.rec.log(reading.describe(), echo=False)
            if reading.refused(tol):
                bad.append(reading.describe())
        if bad:
            raise StartRefused("; ".join(bad) + f": beyond the tolerance of {tol * 1e3:.3f} ms "
                               "(a tenth of a step unless --clock-tolerance says otherwise)")

    def _wait(self, done: Callable[[], bool], what: str) -> None:
        deadline = time.time() + self.opts.join_timeout
        next_note = time.time() + WHO_EVERY_S
        while not done():
            if self.opts.external and time.time() >= next_note:
                # external agents are started by hand: say who is still missing
                self.rec.log(f"waiting for {what}: {self._who()}")
                next_note += WHO_EVERY_S
            dead = self.launcher.dead()
            if dead:
                raise NotStarted("agent_died", f"agents {sorted(dead)} (exit codes {dead}; see "
                                 f"{self.opts.out / 'agents'})")
            if self.handshake_again and time.time() >= self.handshake_again_at:
                self._handshake_again()
            if time.time() > deadline:
                raise NotStarted("join_timeout", f"timed out after {self.opts.join_timeout:g} s "
                                 f"waiting for {what} ({self._who()})")
            wake = min(deadline, next_note) if self.opts.external else deadline
            self._pump(min(wake, self.handshake_again_at) if self.handshake_again else wake)

    def _handshake_again(self) -> None:
        """Every agent sends what its handshake sent, once more (agent/publishing.py)."""
        self.handshake_again = False
        self.handshake_again_at = time.time() + HANDSHAKE_AGAIN_S
        self.rec.log("an agent came back during the handshake: handshake sent again")
        self._control(Handshake(self.hash))

    def _who(self) -> str:
        everyone, joined = set(range(1, self.sc.N + 1)), self.fleet.joined()
        return (f"joined {sorted(joined)}, ready {sorted(self.fleet.readies())}, missing "
                f"{sorted(everyone - joined)}")

    def _monitor(self) -> None:
        T_wall = self.sc.run.T / self.opts.scale
        hard_end = self.p.t0 + T_wall + 10.0 + 2 * self.opts.grace
        next_line = time.time()
        with Dashboard(self.view) as dash:
            while not self.fleet.done():
                if time.time() > hard_end:
                    self.rec.log("horizon passed without every summary; stopping")
                    break
                if time.time() >= next_line:
                    self.rec.dashboard(dash.refresh())
                    next_line += REFRESH_S
                    self.router_check = True
                self._pump(min(next_line, hard_end), batch=BATCH_S)
            self.rec.dashboard(dash.refresh())

    def _stop(self) -> None:
        self.fleet.stop()
        try:
            reasons = {"complete": "end", "interrupted": "interrupted", "refused": "refused"}
            self._control(Stop(reasons.get(self.p.ending, "error")))
            # agents stopped mid-run still send a summary: give them a moment to arrive
            end = time.time() + self.opts.grace
            while time.time() < end and not self.fleet.quiet(launched=not self.opts.external):
                self._pump(end)
        finally:
            how = self.launcher.shutdown(self.opts.grace)
            for a, end_how in sorted(how.items()):
                self.rec.log(f"agent {a}: {end_how}", echo=False)
            self._pump(time.time())  # what came meanwhile: summaries, DELETEs, exits
            self.fleet.finish()

    # ---- messages ---------------------------------------------------------------
    def _scenario_reply(self) -> bytes:
        """The reply of the scenario queryable (on Zenoh's thread: it only reads)."""
        sc = self.sc
        return encode(RunScenario(self.run, sc.name, self.scenario_text, sc.trigger.spec, sc.init,
                                  self.hash, self.p.t0, self.opts.scale))

    def _control(self, body: Handshake | Start | Stop) -> None:
        self.link.publish(encode(Control(self.run, body)))

    def _pump(self, until: float, batch: float = 0.0) -> None:
        """Block until something arrives or the earliest deadline (``until``, the fleet's),
        take everything that came in arrival order, then judge what is due.

        ``batch``: after the first item, let more arrive for this long (never past the
        deadline) before taking them, so that a stream of telemetry is one wake-up a batch.
        """
        due = min((t for t in (until, self.fleet.next_deadline(), self.claims.next_deadline())
                   if t is not None))
        try:
            self._take(*self.q.get(timeout=max(0.0, due - time.time())))
        except queue.Empty:
            self.router_check = True
        else:
            if batch > 0:
                time.sleep(max(0.0, min(batch, due - time.time())))
        while True:
            try:
                self._take(*self.q.get_nowait())
            except queue.Empty:
                break
        if self.router_check and self.opts.client:
            self._router(self.link.router_up())
        self.router_check = False
        self.fleet.tick()
        self.claims.decide()  # the claims whose wait is over are refused

    def _take(self, tag: str, key: str, data: Any) -> None:
        if tag == "exit":
            self._on_exit(int(key), data)
            return
        if tag == "router":
            self.router_check = True
            return
        if tag in ("claim", "claimant"):
            self._on_claiming(tag, key, data)
            return
        parsed = keys.parse_agent_key(key)
        if parsed is None:
            return
        if not 1 <= parsed[1] <= self.sc.N:
            # a token or message of an agent id this run does not have (another scenario's
            # agent, any client on an open router): counted, never a lifecycle of its own
            self.inbox.count("range")
            return
        if tag == "status":
            self._on_status(parsed[1], data)
        elif tag == "live":
            self._on_live(parsed[1], data)
        else:
            self._on_event(parsed[1], data)

    def _on_claiming(self, tag: str, key: str, data: Any) -> None:
        """An id claim (its reply deferred to here, the main loop) or a claimant token."""
        if tag == "claimant":
            self.claims.token(keys.claimant_nonce(key), data)
            return
        try:
            msg = decode(data.payload, self.inbox.expect, Claim)
        except RejectError as exc:
            self.inbox.count(exc.reason)
            data.reject(str(exc))  # the claimant hears why, in one line
            return
        self.claims.claim(msg, lambda grant: data.answer(encode(grant)))

    def _on_exit(self, agent: int, pid: int) -> None:
        proc = self.launcher.procs.get(agent)
        if proc is None or proc.pid != pid:
            return  # the process of before a restart
        try:
            # the pidfd is readable at the exit; a fork server reports the code once it has
            # reaped the child, a moment later: wait for it, so dead() knows this agent
            code: int | None = proc.proc.wait(timeout=EXIT_CODE_WAIT_S)
        except subprocess.TimeoutExpired:
            code = None
        self.fleet.exited(agent, code)
        if self.restarter is not None and self.fleet.started and not self.fleet.stopping:
            self.restarter.on_exit(agent)

    def _on_live(self, agent: int, put: bool) -> None:
        self.router_check = True  # a DELETE may be the router's outage: judged with it
        if put and self.handshaking and self.fleet.lives[agent].state in GONE:
            self.handshake_again = True
        (self.view.alive.add if put else self.view.alive.discard)(agent)
        self.fleet.live(agent, put)

    def _router(self, up: bool) -> None:
        if not self.fleet.router(up):
            return
        start, end = self.fleet.outages[-1]
        self.rec.jsonl("lifecycle.jsonl", {"router": "lost" if end is None else "back",
                                           "wall": start if end is None else end})
        if end is None:
            self.rec.log(f"ROUTER LOST at sim t = {self._sim_at(start):.2f} s: waiting for it to "
                         "come back")
        else:
            self.rec.log(f"router back after {end - start:.2f} s")

    def _note(self, c: Change) -> None:
        """Log a transition of an agent's lifecycle; the faults on the console too."""
        life = self.fleet.lives[c.agent]
        self.rec.jsonl("lifecycle.jsonl", {"agent": c.agent, "from": c.old.value, "to": c.new.value,
                                           "why": c.why, "wall": c.at})
        if c.new is State.LOST:
            gone = life.gone_at if life.gone_at is not None else c.at
            self.rec.log(f"AGENT LOST: agent {c.agent}: {c.why} (gone at sim t = "
                         f"{self._sim_at(gone):.2f} s)")
        elif c.new in (State.AWAY, State.DIED):
            self.rec.log(f"agent {c.agent} {c.new.value}: {c.why}")
        elif c.old in (State.AWAY, State.LOST, State.RESTARTING) and c.new is not State.RESTARTING:
            self.rec.log(f"agent {c.agent} {c.why}")  # back, and how long it took
        else:
            self.rec.log(f"agent {c.agent}: {c.old.value} -> {c.new.value}: {c.why}", echo=False)

    def _on_event(self, agent: int, data: bytes) -> None:
        ev = self.inbox.event(agent, data)
        if ev is None:
            return
        if ev.step > 0:
            self.p.events_seen.setdefault(ev.agent, []).append(ev.step)
        self.fleet.record(ev.agent)
        self.rec.jsonl("events.jsonl", {"agent": ev.agent, "seq": ev.seq, "step": ev.step,
                                        "t": ev.step * self.sc.run.h, "x": ev.x, "theta": ev.theta,
                                        "wall": time.time()})

    def _on_status(self, agent: int, data: bytes) -> None:
        msg = self.inbox.other(agent, data, Status)
        if msg is None:
            return
        body, data = msg.body, data_of(msg.body)
        if isinstance(body, Ready):
            self.fleet.ready(msg.agent, data)
        elif isinstance(body, Telemetry):
            self.view.update(msg.agent, data)
            self.rec.jsonl("telemetry.jsonl", {"agent": msg.agent, **data, "wall": time.time()})
        elif isinstance(body, Summary):
            self.fleet.summarized(msg.agent, data)
            self.rec.jsonl("agent_summaries.jsonl", {"agent": msg.agent, **data})
            self.rec.log(f"agent {msg.agent}: summary at step {body.step}, {body.events} events",
                         echo=False)
        else:
            self.inbox.count("kind")  # a clock reply belongs on the clock queryable only

    def _sim_at(self, wall: float) -> float:
        return 0.0 if self.p.t0 is None else (wall - self.p.t0) * self.opts.scale

    def close(self) -> None:
        self.claims.close()  # a claim still waiting hears that the run is over
        self.link.close()
        self.rec.close()
