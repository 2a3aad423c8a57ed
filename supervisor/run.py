"""``etcnet run``: validate, launch N agents, handshake, start, record, stop, report."""

from __future__ import annotations

import argparse
import secrets
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import zenoh

from protocol import keys
from protocol.errors import ScenarioError
from protocol.model import PREDICTOR_RULES
from protocol.netconfig import SUPERVISOR_USER, agent_user, client_credentials, router_security, tls
from protocol.messages import Control, Expect, Inbox, Status, encode
from protocol.scenario import INITS, RULES, Scenario
from supervisor.clocks import measure
from supervisor.dashboard import Dashboard, View
from supervisor.launcher import Launcher
from supervisor.recorder import Recorder
from supervisor.scenarios import scenario_from_args
from supervisor.secrets import load_secrets, make_secrets, read_credentials
from supervisor.session import free_port, make_config

POLL_S = 0.002
MAX_RESTARTS = 3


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
    secrets_dir: Path | None = None
    supervisor_grace: float = 5.0
    client: bool = False
    restart: bool = False


@dataclass
class Progress:
    """What the supervisor has seen of the run so far."""

    joined: set[int] = field(default_factory=set)
    ready: dict[int, dict] = field(default_factory=dict)
    summaries: dict[int, dict] = field(default_factory=dict)
    lost: dict[int, float] = field(default_factory=dict)
    events_seen: dict[int, list[int]] = field(default_factory=dict)
    interrupted: bool = False
    t0: float | None = None
    clocks: dict[int, dict] = field(default_factory=dict)
    refused: str | None = None
    outages: list[list[float | None]] = field(default_factory=list)
    restarts: list[dict] = field(default_factory=list)
    away: set[int] = field(default_factory=set)


class StartRefused(Exception):
    """A check before the start failed; the message says which agent and why."""


class Supervisor:
    """One network run over an open session (the embedded router or a client of one)."""

    def __init__(self, session: zenoh.Session, sc: Scenario, opts: RunOptions) -> None:
        self.s, self.sc, self.opts = session, sc, opts
        self.run = opts.run_id
        self.client = opts.client
        self.rec = Recorder(opts.out)
        self.launcher = Launcher(opts.out / "agents")
        self.p = Progress()
        self.view = View(sc.N, sc.run.h, sc.run.T)
        n, N = sc.n, sc.N
        theta = (N - 1) * n if sc.trigger.rule in PREDICTOR_RULES else 0
        self.inbox = Inbox(Expect(self.run, None, n, theta, N))
        self.live = session.liveliness().declare_subscriber(keys.all_agents(self.run, "alive"),
                                                            history=True)
        self.sub_status = session.declare_subscriber(keys.all_agents(self.run, "status"))
        self.sub_event = session.declare_subscriber(keys.all_agents(self.run, "event"))
        self.pub_control = session.declare_publisher(
            keys.control_key(self.run), congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE)
        self.token = session.liveliness().declare_token(keys.supervisor_alive(self.run))

    # ---- phases -----------------------------------------------------------------
    def execute(self) -> dict:
        """Run every phase; whatever happens, stop everyone and write the report."""
        try:
            self._launch()
            self._wait(lambda: len(self.p.joined) == self.sc.N, "every agent's liveliness token")
            self.rec.log(f"all {self.sc.N} agents joined; handshake")
            self._control("handshake")
            self._wait(lambda: len(self.p.ready) == self.sc.N, "every agent ready")
            self._check_clocks()
            self.p.t0 = time.time() + self.opts.start_lead
            self.rec.log(f"start: t0 = {self.p.t0:.3f}, scale {self.opts.scale:g}")
            self._control("start", {"t0": self.p.t0, "scale": self.opts.scale})
            self._monitor()
        except KeyboardInterrupt:
            self.p.interrupted = True
            self.rec.log("interrupted (SIGINT): stopping every agent")
        except StartRefused as exc:
            self.p.refused = str(exc)
            self.rec.log(f"START REFUSED: {exc}")
        finally:
            self._stop()
        from supervisor.netreport import write_outputs

        return write_outputs(self.sc, self.opts, self.p, self.inbox.rejected, self.rec)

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
                "--supervisor-grace", str(self.opts.supervisor_grace), *self.opts.agent_flags]
        if self.opts.secrets_dir is not None:
            argv += ["--credentials", str(self.opts.secrets_dir / f"{agent_user(i)}.cred")]
        if self.opts.restart:
            argv += ["--checkpoint", str(self._checkpoints())]
        return argv

    def _checkpoints(self) -> Path:
        folder = (self.opts.out / "checkpoints").resolve()
        folder.mkdir(parents=True, exist_ok=True)
        return folder

    def _restart_dead(self) -> None:
        """``--restart``: start a dead agent again from its checkpoint (at most 3 times)."""
        for a in self.launcher.dead():
            done = sum(1 for r in self.p.restarts if r["agent"] == a)
            if a in self.p.summaries or done >= MAX_RESTARTS:
                continue
            now = time.time()
            if not (self._checkpoints() / keys.checkpoint_file(a)).exists():
                continue  # died before its first checkpoint: nothing to resume
            proc = self.launcher.respawn(a, self._agent_argv(a) + ["--restore"])
            died = self.p.lost.get(a, now)
            self.p.restarts.append({"agent": a, "died": died, "died_sim": self._sim_at(died),
                                    "respawned": now, "back": None, "first_record": None})
            self.rec.log(f"AGENT RESTARTED: agent {a}, pid {proc.pid}, "
                         f"{now - died:.3f} s after it died")
            self.rec.log(f"agent {a}: pid {proc.pid}", echo=False)

    def _pending_restart(self, agent: int | None = None) -> dict | None:
        for r in self.p.restarts:
            if r["back"] is None and agent in (None, r["agent"]):
                return r
        return None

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
        while not done():
            self._drain()
            dead = self.launcher.dead()
            if dead:
                raise RuntimeError(f"agent process exited before the start: {dead} "
                                   f"(see {self.opts.out / 'agents'})")
            if time.monotonic() > deadline:
                raise RuntimeError(f"timed out after {self.opts.join_timeout:g} s waiting for {what}")
            time.sleep(POLL_S)

    def _monitor(self) -> None:
        T_wall = self.sc.run.T / self.opts.scale
        hard_end = self.p.t0 + T_wall + 10.0 + 2 * self.opts.grace
        next_line = next_watch = time.monotonic()
        with Dashboard(self.view) as dash:
            while True:
                self._drain()
                if time.monotonic() >= next_watch:
                    self._watch_router()
                    if self.opts.restart:
                        self._restart_dead()
                    next_watch += 0.02
                expected = set(range(1, self.sc.N + 1)) - set(self.p.lost)
                if expected <= set(self.p.summaries) and self._pending_restart() is None:
                    break
                if time.time() > hard_end:
                    self.rec.log("horizon passed without every summary; stopping")
                    break
                if time.monotonic() >= next_line:
                    self.rec.dashboard(dash.refresh())
                    next_line += 1.0
                time.sleep(POLL_S)
            self.rec.dashboard(dash.refresh())

    def _stop(self) -> None:
        try:
            self._control("stop")
            # agents stopped mid-run still send a summary: give them a moment to arrive
            end = time.monotonic() + self.opts.grace
            while time.monotonic() < end:
                self._drain()
                alive = set(range(1, self.sc.N + 1)) - set(self.p.lost)
                if alive <= set(self.p.summaries) and not any(
                        p.alive() for p in self.launcher.procs.values()):
                    break
                time.sleep(POLL_S)
        except KeyboardInterrupt:
            self.p.interrupted = True
        how = self.launcher.shutdown(self.opts.grace)
        for a, end_how in sorted(how.items()):
            self.rec.log(f"agent {a}: {end_how}", echo=False)

    # ---- messages ---------------------------------------------------------------
    def _control(self, kind: str, data: dict | None = None) -> None:
        self.pub_control.put(encode(Control(self.run, kind, data or {})))

    def _drain(self) -> None:
        while (sample := self.live.try_recv()) is not None:
            parsed = keys.parse_agent_key(str(sample.key_expr))
            if parsed is None:
                continue
            agent = parsed[1]
            if sample.kind == zenoh.SampleKind.PUT:
                self.p.joined.add(agent)
                self.p.away.discard(agent)
                back = self._pending_restart(agent)
                if back is not None:
                    back["back"] = time.time()
                    self.rec.log(f"agent {agent} back: recovered {back['back'] - back['died']:.3f} s "
                                 "after it died")
                self.view.alive.add(agent)
                self.p.lost.pop(agent, None)
            else:
                self.view.alive.discard(agent)
                if agent in self.p.summaries:
                    continue
                if self._router_down():
                    self.p.away.add(agent)  # not lost: cut off with us, expected back
                    continue
                self.p.lost[agent] = time.time()
                self.rec.log(f"AGENT LOST: agent {agent} liveliness gone at sim t = "
                             f"{self._sim_now():.2f} s")
        while (sample := self.sub_status.try_recv()) is not None:
            self._on_status(sample)
        while (sample := self.sub_event.try_recv()) is not None:
            parsed = keys.parse_agent_key(str(sample.key_expr))
            ev = self.inbox.event(parsed[1], sample.payload.to_bytes()) if parsed else None
            if ev is not None:
                if ev.step > 0:
                    self.p.events_seen.setdefault(ev.agent, []).append(ev.step)
                for r in self.p.restarts:
                    if r["agent"] == ev.agent and r["first_record"] is None:
                        r["first_record"], r["first_record_step"] = time.time(), ev.step
                self.rec.jsonl("events.jsonl", {"agent": ev.agent, "seq": ev.seq, "step": ev.step,
                                                "t": ev.step * self.sc.run.h, "x": ev.x,
                                                "wall": time.time()})

    def _on_status(self, sample: zenoh.Sample) -> None:
        parsed = keys.parse_agent_key(str(sample.key_expr))
        msg = self.inbox.other(parsed[1] if parsed else None, sample.payload.to_bytes(), Status)
        if msg is None:
            return
        if msg.kind == "ready":
            self.p.ready[msg.agent] = msg.data
        elif msg.kind == "telemetry":
            self.view.update(msg.agent, msg.data)
            self.rec.jsonl("telemetry.jsonl", {"agent": msg.agent, **msg.data})
        else:
            self.p.summaries[msg.agent] = msg.data
            self.rec.jsonl("agent_summaries.jsonl", {"agent": msg.agent, **msg.data})
            self.rec.log(f"agent {msg.agent}: summary at step {msg.data['step']}, "
                         f"{msg.data['events']} events", echo=False)

    def _router_down(self) -> bool:
        """A client of a router that has none connected: cut off from every agent."""
        return bool(self.opts.endpoint) and self.client and not list(self.s.info.routers_zid())

    def _watch_router(self) -> None:
        if not self.client:
            return
        down, now = self._router_down(), time.time()
        if down and (not self.p.outages or self.p.outages[-1][1] is not None):
            self.p.outages.append([now, None])
            self.rec.log(f"ROUTER LOST at sim t = {self._sim_now():.2f} s: waiting for it to come back")
        elif not down and self.p.outages and self.p.outages[-1][1] is None:
            self.p.outages[-1][1] = now
            self.rec.log(f"router back after {now - self.p.outages[-1][0]:.2f} s")
        elif not down and self.p.away and self.p.outages and now - self.p.outages[-1][1] > 3.0:
            for agent in sorted(self.p.away):
                self.p.lost[agent] = now
                self.rec.log(f"AGENT LOST: agent {agent} did not come back after the router outage")
            self.p.away.clear()

    def _sim_now(self) -> float:
        return self._sim_at(time.time())

    def _sim_at(self, wall: float) -> float:
        return 0.0 if self.p.t0 is None else (wall - self.p.t0) * self.opts.scale

    def close(self) -> None:
        for obj in (self.token, self.live, self.sub_status, self.sub_event, self.pub_control):
            obj.undeclare()
        self.rec.close()


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", help="default: scenarios/paper.toml")
    p.add_argument("--rule", choices=RULES)
    p.add_argument("--init", choices=INITS)
    p.add_argument("--out", help="run folder (default runs/<time>-<scenario>-<rule>)")
    p.add_argument("--scale", type=float, help="sim seconds per wall second (default: run.scale)")
    p.add_argument("--external", action="store_true", help="wait for N agents started elsewhere")
    p.add_argument("--run-id", help="run id (default: random); external agents need it")
    p.add_argument("--telemetry-every", type=int, default=5, metavar="STEPS")
    p.add_argument("--grace", type=float, default=3.0, metavar="SECONDS")
    p.add_argument("--force", action="store_true", help="run even if Theorem 1 fails")
    p.add_argument("--restart", action="store_true",
                   help="agents checkpoint; one that dies is started again from its checkpoint")
    p.add_argument("--supervisor-grace", type=float, default=5.0, metavar="SECONDS",
                   help="agents stop if this supervisor's liveliness is gone this long")
    p.add_argument("--secure", nargs="?", const="", metavar="DIR",
                   help="user/password on every session and the router's access control; "
                        "credentials in DIR (default: the run folder's secrets/)")
    p.add_argument("--clock-tolerance", type=float, metavar="SECONDS",
                   help="largest agent clock offset accepted at start (default: a tenth of a "
                        "step in wall time, h / (10 scale))")


def _security(args: argparse.Namespace, out: Path, N: int,
              embedded: bool) -> tuple[list[tuple[str, str]], Path | None]:
    """Session settings for ``--secure`` and TLS, and the credentials folder if any."""
    extra = tls(args.tls_ca, args.tls_cert, args.tls_key)
    if args.secure is None:
        return extra, None
    folder = Path(args.secure) if args.secure else out / "secrets"
    if embedded:
        found = make_secrets(folder, N)
        return extra + router_security(str(found.dictionary.resolve()), N), found.folder.resolve()
    found = load_secrets(folder)
    return extra + client_credentials(*read_credentials(found.cred(SUPERVISOR_USER))), found.folder


def main(args: argparse.Namespace) -> int:
    from supervisor.scenarios import PAPER

    path = args.scenario or str(PAPER)
    sc = scenario_from_args(path, args.rule, args.init, args.force)
    if sc.run.delay < 1:
        raise ScenarioError("run.delay", "an integer >= 1 for a network run (no network delivers "
                            "within the step that sent)", str(sc.run.delay))
    scale = args.scale or sc.run.scale
    run_id = args.run_id or secrets.token_hex(4)
    out = Path(args.out) if args.out else Path("runs") / (
        time.strftime("%Y%m%d-%H%M%S") + f"-{sc.name}-{sc.trigger.rule}-{run_id}")
    if args.connect:
        mode, endpoint, listen = args.mode or "client", args.connect[0], args.listen
    else:
        listen = args.listen or [f"tcp/127.0.0.1:{free_port()}"]
        endpoint = listen[0].replace("0.0.0.0", "127.0.0.1")
        mode = args.mode or "router"
    extra, secrets_dir = _security(args, out, sc.N, embedded=not args.connect)
    conf = make_config(mode, args.connect, listen, args.config, args.cfg, extra)
    opts = RunOptions(path, out, scale, args.external, args.telemetry_every, args.grace,
                      endpoint=endpoint, run_id=run_id, clock_tolerance=args.clock_tolerance,
                      secrets_dir=secrets_dir, supervisor_grace=args.supervisor_grace,
                      client=mode == "client", restart=args.restart)
    zenoh.init_log_from_env_or("error")
    with zenoh.open(conf) as session:
        sup = Supervisor(session, sc, opts)
        sup.rec.log(f"run {run_id}: {sc.name}, rule {sc.trigger.rule}, N = {sc.N}, scale {scale:g}, "
                    f"{mode} session on {endpoint}; folder {out}")
        try:
            summary = sup.execute()
        finally:
            sup.close()
    print(f"wrote {out / 'report.md'}")
    if summary.get("refused"):
        print(f"etcnet: start refused: {summary['refused']}", file=sys.stderr)
        return 3
    return 130 if summary.get("interrupted") else 0
