"""``etcnet watch RUN_ID -e ENDPOINT``: the dashboard of a running run, from any host, read-only.

A client session that only listens: subscribers on the agents' ``status`` and ``event`` keys and
liveliness subscribers on the agents' and the supervisor's tokens. It declares no publisher, no
queryable and no token and sends no query, so the run (and its supervisor, which counts tokens)
cannot tell it is there. Under ``--secure`` it authenticates with any credentials file of the
run (``--credentials secrets/supervisor.cred``); the access control lets every authenticated
user listen. It ends when the run's supervisor goes away after it was seen, or every agent has
sent its summary, or after ``--for`` seconds.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import zenoh

from protocol import keys
from protocol.bodies import data_of
from protocol.messages import Expect, Inbox, Status
from protocol.model import PREDICTOR_RULES
from protocol.netconfig import client_credentials, tls
from supervisor.dashboard import Dashboard, View
from supervisor.foxglove_live import LiveServer
from supervisor.scenarios import scenario_from_args
from supervisor.secrets import read_credentials
from transport.config import make_config
from transport.session import open_session

POLL_S = 0.01


class Watcher:
    """What one read-only session sees of run ``run``."""

    def __init__(self, session: zenoh.Session, run: str, view: View, n: int, theta: int,
                 steps: int) -> None:
        self.view = view
        # the same checks as the run's own supervisor: shapes, step count, our clock
        self.inbox = Inbox(Expect(run, None, n, theta, view.N, steps, time.time))
        self.subs = [session.liveliness().declare_subscriber(keys.all_agents(run, "alive"),
                                                             history=True),
                     session.liveliness().declare_subscriber(keys.supervisor_alive(run),
                                                             history=True),
                     session.declare_subscriber(keys.all_agents(run, "status")),
                     session.declare_subscriber(keys.all_agents(run, "event"))]
        self.supervisor_seen = self.supervisor_gone = False
        self.summaries: set[int] = set()
        self.records = 0
        self.live: LiveServer | None = None

    def drain(self) -> None:
        agents, supervisor, status, events = self.subs
        while (sample := agents.try_recv()) is not None:
            parsed = keys.parse_agent_key(str(sample.key_expr))
            if parsed is not None:
                alive = sample.kind == zenoh.SampleKind.PUT
                (self.view.alive.add if alive else self.view.alive.discard)(parsed[1])
        while (sample := supervisor.try_recv()) is not None:
            here = sample.kind == zenoh.SampleKind.PUT
            self.supervisor_seen |= here
            self.supervisor_gone = self.supervisor_seen and not here
        while (sample := status.try_recv()) is not None:
            parsed = keys.parse_agent_key(str(sample.key_expr))
            msg = self.inbox.other(parsed[1] if parsed else None, sample.payload.to_bytes(), Status)
            if msg is not None and msg.kind == "telemetry":
                data = data_of(msg.body)
                self.view.update(msg.agent, data)
                self._tap("telemetry.jsonl", {"agent": msg.agent, **data, "wall": time.time()})
            elif msg is not None and msg.kind == "summary":
                self.summaries.add(msg.agent)
        while (sample := events.try_recv()) is not None:
            parsed = keys.parse_agent_key(str(sample.key_expr))
            ev = self.inbox.event(parsed[1], sample.payload.to_bytes()) if parsed else None
            if ev is not None:
                self.records += 1
                self._tap("events.jsonl", {"agent": ev.agent, "seq": ev.seq, "step": ev.step,
                                           "x": ev.x, "theta": ev.theta, "wall": time.time()})

    def _tap(self, name: str, rec: dict) -> None:
        if self.live is not None:
            self.live.on_record(name, rec)

    def done(self) -> bool:
        return self.supervisor_gone or len(self.summaries) == self.view.N

    def undeclare(self) -> None:
        for sub in self.subs:
            sub.undeclare()


def main(args: argparse.Namespace) -> int:
    sc = scenario_from_args(args.scenario, args.rule, args.init, force=True)
    if not args.connect:
        raise ValueError("-e/--connect: the endpoint of the run's router, e.g. tcp/10.0.0.1:7447")
    extra = tls(args.tls_ca, args.tls_cert, args.tls_key)
    if args.credentials:
        extra += client_credentials(*read_credentials(Path(args.credentials)))
    conf = make_config("client", args.connect, args.listen, args.config, args.cfg, extra)
    zenoh.init_log_from_env_or("error")
    view = View(sc.N, sc.run.h, sc.run.T)
    theta = (sc.N - 1) * sc.n if sc.trigger.rule in PREDICTOR_RULES else 0
    end = None if args.seconds is None else time.monotonic() + args.seconds
    with open_session(conf, args.connect, lambda line: print(f"etcnet watch: {line}", flush=True)) as session:
        w = Watcher(session, args.run_id, view, sc.n, theta, sc.run.steps)
        try:
            if args.foxglove is not None:
                w.live = LiveServer(view, args.foxglove)
                print(f"foxglove: serving ws://127.0.0.1:{w.live.port}", flush=True)
            print(f"watching run {args.run_id} ({sc.name}, N = {sc.N}) via "
                  f"{', '.join(args.connect)}", flush=True)
            _loop(w, end)
        except KeyboardInterrupt:
            pass
        finally:
            if w.live is not None:
                w.live.close()
            w.undeclare()
    rejected = sum(w.inbox.rejected.values())
    print(f"watch: {w.records} records, {len(w.summaries)} summaries, {rejected} rejected; "
          + ("the run's supervisor is gone" if w.supervisor_gone else
             "every summary seen" if w.done() else "stopped"), flush=True)
    return 0


def _loop(w: Watcher, end: float | None) -> None:
    next_line = time.monotonic()
    with Dashboard(w.view) as dash:
        while not w.done() and (end is None or time.monotonic() < end):
            w.drain()
            if time.monotonic() >= next_line:
                dash.refresh()
                next_line += 1.0
            time.sleep(POLL_S)
        w.drain()
        dash.refresh()
