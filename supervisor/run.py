"""One network run: launch N agents, handshake, clock check, start, record, stop, report."""

from __future__ import annotations

import os
import queue
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path

import zenoh

from protocol import keys
from protocol.model import PREDICTOR_RULES
from protocol.netconfig import agent_user
from protocol.bodies import Handshake, Ready, Start, Stop, Summary, Telemetry, data_of
from protocol.fingerprint import fingerprint
from protocol.messages import Control, Expect, Inbox, Status, encode
from protocol.scenario import Scenario
from supervisor.clocks import measure
from supervisor.dashboard import Dashboard, View
from supervisor.endings import Interrupted, NotStarted, Signals, StartRefused, guarded
from supervisor.faults import RestartLog, Restarter, RouterWatch
from supervisor.launcher import Launcher
from supervisor.recorder import Recorder
from supervisor.secrets import Secrets

# longest a wait blocks without a message: timers (DELETE judgement, router, dead agents)
TICK_S = 0.05
# a liveliness DELETE is judged this long after it came, with the router's state of then
SETTLE_S = 0.25
# while waiting for external agents, a line on who joined and who is missing this often
WHO_EVERY_S = 5.0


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


@dataclass
class Progress:
    """What the supervisor has seen of the run so far."""

    joined: set[int] = field(default_factory=set)
    ready: dict[int, dict] = field(default_factory=dict)
    summaries: dict[int, dict] = field(default_factory=dict)
    lost: dict[int, float] = field(default_factory=dict)
    events_seen: dict[int, list[int]] = field(default_factory=dict)
    ending: str = "complete"
    signal: str | None = None
    ending_detail: str | None = None
    stopping: bool = False
    left: set[int] = field(default_factory=set)
    gone: dict[int, float] = field(default_factory=dict)
    t0: float | None = None
    clocks: dict[int, dict] = field(default_factory=dict)
    outages: list[list[float | None]] = field(default_factory=list)
    restarts: list[dict] = field(default_factory=list)
    away: set[int] = field(default_factory=set)


class Supervisor:
    """One network run over an open session (the embedded router or a client of one)."""

    def __init__(self, session: zenoh.Session, sc: Scenario, opts: RunOptions) -> None:
        self.s, self.sc, self.opts = session, sc, opts
        self.run = opts.run_id
        self.rec = Recorder(opts.out)
        self.launcher = Launcher(opts.out / "agents", opts.launcher)
        self.p = Progress()
        self.trace: str | None = None  # the traceback of an unexpected error, if one ended the run
        self.view = View(sc.N, sc.run.h, sc.run.T)
        n, N = sc.n, sc.N
        theta = (N - 1) * n if sc.trigger.rule in PREDICTOR_RULES else 0
        self.inbox = Inbox(Expect(self.run, None, n, theta, N, sc.run.steps, time.time))
        self.hash = fingerprint(sc)
        # every callback only queues; the main thread blocks on the queue (no polling)
        self.q: queue.SimpleQueue[tuple[str, str, object]] = queue.SimpleQueue()
        put = self.q.put
        self.live = session.liveliness().declare_subscriber(
            keys.all_agents(self.run, "alive"),
            lambda s: put(("live", str(s.key_expr), s.kind == zenoh.SampleKind.PUT)), history=True)
        self.sub_status = session.declare_subscriber(
            keys.all_agents(self.run, "status"),
            lambda s: put(("status", str(s.key_expr), s.payload.to_bytes())))
        self.sub_event = session.declare_subscriber(
            keys.all_agents(self.run, "event"),
            lambda s: put(("event", str(s.key_expr), s.payload.to_bytes())))
        self.pub_control = session.declare_publisher(
            keys.control_key(self.run), congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE)
        self.token = session.liveliness().declare_token(keys.supervisor_alive(self.run))
        self.router = RouterWatch(session, opts.client, self.p, self.rec, self._sim_at)
        self.restarts = RestartLog(self.p, self.rec, self._sim_at, opts.external)
        self.restarter = Restarter(self.launcher, self.restarts, self.rec, self._checkpoints(),
                                   self._agent_argv) if opts.restart else None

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
        from supervisor.netreport import write_outputs

        return write_outputs(self.sc, self.opts, self.p, self.inbox.rejected, self.rec)

    def _phases(self) -> None:
        self._launch()
        self._wait(lambda: len(self.p.joined) == self.sc.N, "every agent's liveliness token")
        self.rec.log(f"all {self.sc.N} agents joined; handshake")
        self._control(Handshake(self.hash))
        self._wait(self._all_ready, "every agent ready")
        self._check_clocks()
        self.p.t0 = time.time() + self.opts.start_lead
        self.rec.log(f"start: t0 = {self.p.t0:.3f}, scale {self.opts.scale:g}")
        self._control(Start(self.p.t0, self.opts.scale))
        self._monitor()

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
        full = {a for a, s in self.p.summaries.items() if s["step"] == S}
        if self.p.ending == "complete" and (self.p.lost or len(full) < self.sc.N):
            self.p.ending = "lost"
            missing = sorted(set(range(1, self.sc.N + 1)) - full)
            self.p.ending_detail = f"agents without a summary at step {S}: {missing}"

    def _launch(self) -> None:
        if self.opts.external:
            self.rec.log(f"waiting for {self.sc.N} external agents of run {self.run}")
            return
        for i in range(1, self.sc.N + 1):
            proc = self.launcher.spawn(i, self._agent_argv(i))
            self.rec.log(f"agent {i}: pid {proc.pid}", echo=False)

    def _agent_argv(self, i: int) -> list[str]:
        argv = [self.opts.scenario_path, "--id", str(i), "--run", self.run,
                "-e", self.opts.endpoint, "--telemetry-every", str(self.opts.telemetry_every),
                "--rule", self.sc.trigger.rule, "--init", self.sc.init,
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
        for agent, ready in sorted(self.p.ready.items()):
            if ready["hash"] != self.hash:
                raise StartRefused(f"agent {agent} runs another scenario, rule or init: hash "
                                   f"{ready['hash']} against the supervisor's {self.hash}")
        return len(self.p.ready) == self.sc.N

    def _check_clocks(self) -> None:
        # t0 is a wall-clock instant: an agent whose clock is off runs its boundaries off
        tol = self.opts.clock_tolerance
        tol = self.sc.run.h / (10 * self.opts.scale) if tol is None else tol
        bad = []
        for i in range(1, self.sc.N + 1):
            reading = measure(self.s, self.run, i, self.inbox)
            if reading is None:
                raise StartRefused(f"agent {i} did not answer the clock query")
            self.p.clocks[i] = {**asdict(reading), "tolerance": tol}
            self.rec.log(reading.describe(), echo=False)
            if reading.refused(tol):
                bad.append(reading.describe())
        if bad:
            raise StartRefused("; ".join(bad) + f": beyond the tolerance of {tol * 1e3:.3f} ms "
                               "(a tenth of a step unless --clock-tolerance says otherwise)")

    def _wait(self, done, what: str) -> None:
        deadline = time.monotonic() + self.opts.join_timeout
        next_note = time.monotonic() + WHO_EVERY_S
        while not done():
            if self.opts.external and time.monotonic() >= next_note:
                # external agents are started by hand: say who is still missing
                self.rec.log(f"waiting for {what}: {self._who()}")
                next_note += WHO_EVERY_S
            self._drain()
            dead = self.launcher.dead()
            if dead:
                raise NotStarted("agent_died", f"agent process exited before the start: {dead} "
                                 f"(exit codes; see {self.opts.out / 'agents'})")
            if time.monotonic() > deadline:
                raise NotStarted("join_timeout", f"timed out after {self.opts.join_timeout:g} s "
                                 f"waiting for {what} ({self._who()})")
            self._pause()

    def _who(self) -> str:
        everyone = set(range(1, self.sc.N + 1))
        return (f"joined {sorted(self.p.joined)}, ready {sorted(self.p.ready)}, missing "
                f"{sorted(everyone - self.p.joined)}")

    def _monitor(self) -> None:
        T_wall = self.sc.run.T / self.opts.scale
        hard_end = self.p.t0 + T_wall + 10.0 + 2 * self.opts.grace
        next_line = next_watch = time.monotonic()
        with Dashboard(self.view) as dash:
            while True:
                self._drain()
                if time.monotonic() >= next_watch:
                    self.router.poll()
                    if self.restarter:
                        self.restarter.poll()
                    next_watch = time.monotonic() + TICK_S
                expected = set(range(1, self.sc.N + 1)) - self.restarts.gone(self.p.lost)
                if expected <= set(self.p.summaries) and self.restarts.pending() is None:
                    break
                if time.time() > hard_end:
                    self.rec.log("horizon passed without every summary; stopping")
                    break
                if time.monotonic() >= next_line:
                    self.rec.dashboard(dash.refresh())
                    next_line += 1.0
                self._pause()
            self.rec.dashboard(dash.refresh())

    def _stop(self) -> None:
        self.p.stopping = True
        try:
            reasons = {"complete": "end", "interrupted": "interrupted", "refused": "refused"}
            self._control(Stop(reasons.get(self.p.ending, "error")))
            # agents stopped mid-run still send a summary: give them a moment to arrive
            end = time.monotonic() + self.opts.grace
            while time.monotonic() < end:
                self._drain()
                alive = set(self.p.joined) - set(self.p.lost)
                if alive <= set(self.p.summaries) and not any(
                        p.alive() for p in self.launcher.procs.values()):
                    break
                self._pause()
        finally:
            how = self.launcher.shutdown(self.opts.grace)
            for a, end_how in sorted(how.items()):
                self.rec.log(f"agent {a}: {end_how}", echo=False)
            for agent in sorted(self.p.left - set(self.p.summaries)):
                # gone after the stop without a summary: that is a loss, not a stop
                self.p.lost[agent] = time.time()
                self.rec.log(f"AGENT LOST: agent {agent} left after the stop without a summary")

    # ---- messages ---------------------------------------------------------------
    def _control(self, body: Handshake | Start | Stop) -> None:
        self.pub_control.put(encode(Control(self.run, body)))

    def _pause(self) -> None:
        """Block until a message arrives or :data:`TICK_S` passes, then take what came."""
        try:
            self._take(*self.q.get(timeout=TICK_S))
        except queue.Empty:
            pass
        self._drain()

    def _drain(self) -> None:
        """Take every message that has arrived, in arrival order; judge the DELETEs due."""
        while True:
            try:
                self._take(*self.q.get_nowait())
            except queue.Empty:
                break
        self._judge_gone()

    def _take(self, tag: str, key: str, data) -> None:
        parsed = keys.parse_agent_key(key)
        if parsed is None:
            return
        if tag == "status":
            self._on_status(parsed[1], data)
        elif tag == "live":
            self._on_live(parsed[1], data)
        else:
            self._on_event(parsed[1], data)

    def _on_live(self, agent: int, put: bool) -> None:
        if put:
            self.p.joined.add(agent)
            self.p.away.discard(agent)
            self.restarts.on_back(agent, self.p.lost.pop(agent, None))
            self.view.alive.add(agent)
            self.p.gone.pop(agent, None)
            return
        self.view.alive.discard(agent)
        if agent in self.p.summaries:
            return
        if self.p.stopping:
            self.p.left.add(agent)  # judged once the stop is over: summary or lost
            return
        self.p.gone.setdefault(agent, time.monotonic())

    def _on_event(self, agent: int, data: bytes) -> None:
        ev = self.inbox.event(agent, data)
        if ev is None:
            return
        if ev.step > 0:
            self.p.events_seen.setdefault(ev.agent, []).append(ev.step)
        self.restarts.on_record(ev.agent)
        self.rec.jsonl("events.jsonl", {"agent": ev.agent, "seq": ev.seq, "step": ev.step,
                                        "t": ev.step * self.sc.run.h, "x": ev.x, "theta": ev.theta,
                                        "wall": time.time()})

    def _judge_gone(self) -> None:
        """A DELETE is judged :data:`SETTLE_S` after it came, together with what the router
        did meanwhile: the order in which the two were noticed decides nothing."""
        now = time.monotonic()
        for agent, since in sorted(self.p.gone.items()):
            if now - since < SETTLE_S:
                continue
            del self.p.gone[agent]
            if agent in self.p.summaries:
                continue
            if self.p.stopping:
                self.p.left.add(agent)  # judged once the stop is over: summary or lost
                continue
            if self.router.cut_off():
                self.p.away.add(agent)  # not lost: cut off with us, expected back
                continue
            self.p.lost[agent] = time.time()
            self.rec.log(f"AGENT LOST: agent {agent} liveliness gone at sim t = "
                         f"{self._sim_at(time.time() - (now - since)):.2f} s")

    def _on_status(self, agent: int, data: bytes) -> None:
        msg = self.inbox.other(agent, data, Status)
        if msg is None:
            return
        body, data = msg.body, data_of(msg.body)
        if isinstance(body, Ready):
            self.p.ready[msg.agent] = data
        elif isinstance(body, Telemetry):
            self.view.update(msg.agent, data)
            self.rec.jsonl("telemetry.jsonl", {"agent": msg.agent, **data, "wall": time.time()})
        elif isinstance(body, Summary):
            self.p.summaries[msg.agent] = data
            self.rec.jsonl("agent_summaries.jsonl", {"agent": msg.agent, **data})
            self.rec.log(f"agent {msg.agent}: summary at step {body.step}, {body.events} events",
                         echo=False)
        else:
            self.inbox.count("kind")  # a clock reply belongs on the clock queryable only

    def _sim_at(self, wall: float) -> float:
        return 0.0 if self.p.t0 is None else (wall - self.p.t0) * self.opts.scale

    def close(self) -> None:
        for obj in (self.token, self.live, self.sub_status, self.sub_event, self.pub_control):
            obj.undeclare()
        self.rec.close()
