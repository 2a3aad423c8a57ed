"""``etcnet watch RUN_ID -e ENDPOINT``: the dashboard of a running run, from any host, read-only.

A client session that only listens (``transport.supervisor.Listener``, feeding one queue the
watcher blocks on): subscribers on the agents' ``status`` and ``event`` keys and
liveliness subscribers on the agents' and the supervisor's tokens. It declares no publisher, no
queryable and no token and sends no query, so the run (and its supervisor, which counts tokens)
cannot tell it is there. Under ``--secure`` it authenticates with any credentials file of the
run (``--credentials secrets/supervisor.cred``); the access control lets every authenticated
user listen. It ends when the run's supervisor goes away after it was seen, or every agent has
sent its summary, or after ``--for`` seconds.
"""

from __future__ import annotations

import argparse
import queue
import time
from pathlib import Path
from typing import Any

from protocol import keys
from protocol.bodies import data_of
from protocol.messages import Expect, Inbox, Status
from protocol.netconfig import client_credentials, tls
from supervisor.dashboard import Dashboard, View
from supervisor.foxglove_live import LiveServer
from supervisor.scenarios import scenario_from_args
from supervisor.secrets import read_credentials
from transport.config import make_config
from transport.session import open_session, quiet_logs
from transport.supervisor import Listener

# the dashboard is drawn again this often (seconds)
REFRESH_S = 1.0


class Watcher:
    """What one read-only session sees of run ``run``: its listener's items, taken in order."""

    def __init__(self, view: View, run: str, n: int, theta: int, steps: int) -> None:
        self.view = view
        # the same checks as the run's own supervisor: shapes, step count, our clock
        self.inbox = Inbox(Expect(run, None, n, theta, view.N, steps, time.time))
        self.q: queue.SimpleQueue[tuple[str, str, Any]] = queue.SimpleQueue()
        self.supervisor_seen = self.supervisor_gone = False
        self.summaries: set[int] = set()
        self.records = 0
        self.live: LiveServer | None = None

    def wait(self, until: float) -> None:
        """Block until an item arrives or ``until`` (wall seconds), then take all that came."""
        try:
            self.take(*self.q.get(timeout=max(0.0, until - time.time())))
        except queue.Empty:
            return
        while True:
            try:
                self.take(*self.q.get_nowait())
            except queue.Empty:
                return

    def take(self, tag: str, key: str, data: Any) -> None:
        if tag == "supervisor":
            self.supervisor_seen |= data
            self.supervisor_gone = self.supervisor_seen and not data
            return
        parsed = keys.parse_agent_key(key)
        agent = parsed[1] if parsed else None
        if tag == "live" and agent is not None:
            (self.view.alive.add if data else self.view.alive.discard)(agent)
        elif tag == "status":
            self._status(agent, data)
        elif tag == "event" and agent is not None:
            ev = self.inbox.event(agent, data)
            if ev is not None:
                self.records += 1
                self._tap("events.jsonl", {"agent": ev.agent, "seq": ev.seq, "step": ev.step,
                                           "x": ev.x, "theta": ev.theta, "wall": time.time()})

    def _status(self, agent: int | None, data: bytes) -> None:
        msg = self.inbox.other(agent, data, Status)
        if msg is not None and msg.kind == "telemetry":
            body = data_of(msg.body)
            self.view.update(msg.agent, body)
            self._tap("telemetry.jsonl", {"agent": msg.agent, **body, "wall": time.time()})
        elif msg is not None and msg.kind == "summary":
            self.summaries.add(msg.agent)

    def _tap(self, name: str, rec: dict) -> None:
        if self.live is not None:
            self.live.on_record(name, rec)

    def done(self) -> bool:
        return self.supervisor_gone or len(self.summaries) == self.view.N


def main(args: argparse.Namespace) -> int:
    sc = scenario_from_args(args.scenario, args.rule, args.init, force=True)
    if not args.connect:
        raise ValueError("-e/--connect: the endpoint of the run's router, e.g. tcp/10.0.0.1:7447")
    extra = tls(args.tls_ca, args.tls_cert, args.tls_key)
    if args.credentials:
        extra += client_credentials(*read_credentials(Path(args.credentials)))
    conf = make_config("client", args.connect, args.listen, args.config, args.cfg, extra)
    quiet_logs()
    view = View(sc.N, sc.run.h, sc.run.T)
    theta = (sc.N - 1) * sc.n if sc.trigger.instance.carries_theta else 0
    end = None if args.seconds is None else time.time() + args.seconds
    say = lambda line: print(f"etcnet watch: {line}", flush=True)  # noqa: E731
    with open_session(conf, args.connect, say) as session:
        w = Watcher(view, args.run_id, sc.n, theta, sc.run.steps)
        listener = Listener(session, args.run_id, w.q.put, supervisor=True)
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
            listener.close()
    rejected = sum(w.inbox.rejected.values())
    print(f"watch: {w.records} records, {len(w.summaries)} summaries, {rejected} rejected; "
          + ("the run's supervisor is gone" if w.supervisor_gone else
             "every summary seen" if w.done() else "stopped"), flush=True)
    return 0


def _loop(w: Watcher, end: float | None) -> None:
    next_line = time.time()
    with Dashboard(w.view) as dash:
        while not w.done() and (end is None or time.time() < end):
            if time.time() >= next_line:
                dash.refresh()
                next_line += REFRESH_S
            w.wait(next_line if end is None else min(next_line, end))
        w.wait(time.time())
        dash.refresh()
