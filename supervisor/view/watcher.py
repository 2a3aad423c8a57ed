"""``etcnet watch RUN_ID -e ENDPOINT``: the dashboard of a running run, from any host, read-only.

A client session that listens (``transport.supervisor_link.Listener``, feeding one queue the
watcher blocks on): subscribers on the agents' ``status`` and ``event`` keys and the control key,
liveliness subscribers on the agents' and the supervisor's tokens. Once the supervisor's token
is seen it asks the supervisor's ``scenario`` queryable what the run is (docs/wire.md section
3.6): the scenario, rule and init (N and the record shapes it decodes strictly), their hash, and
the start's ``t0``, from which its wall time and ETA count. A ``--scenario`` (or ``--rule``,
``--init``) whose hash is not the run's is refused, naming what differs. It declares no
publisher, queryable or token, so the run (and its supervisor, which counts tokens) cannot tell
it is there. Under ``--secure`` it authenticates with any credentials file of the run
(``--credentials secrets/supervisor.cred``); the access control lets every authenticated user
listen and query. Every wait is bounded: the router by ``--router-timeout``, the run's
supervisor by the same, everything by ``--for``. It ends when the run's supervisor goes away
after it was seen, or every agent has sent its summary, or after ``--for`` seconds.
"""

from __future__ import annotations

import queue
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from protocol.errors import RejectError
from protocol.fingerprint import difference, fingerprint_parts
from protocol.wire import keys
from protocol.wire.bodies import Start, data_of
from protocol.wire.messages import Control, Expect, Inbox, RunScenario, Status, decode
from protocol.scenario import Scenario, from_text, load
from transport.settings import client_credentials, tls
from supervisor.view.dashboard import Dashboard, View
from supervisor.view.foxglove_live import LiveServer
from supervisor.credentials import read_credentials
from transport.config import make_config
from transport.flags import ZenohFlags
from transport.session import open_session, quiet_logs
from transport.supervisor_link import Listener, query_scenario

# the dashboard is drawn again this often (seconds)
REFRESH_S = 1.0
# a supervisor whose token is seen answers its scenario query at once, from a callback
QUERY_S = 5.0
Item = tuple[str, str, Any]


@dataclass(frozen=True)
class Expected:
    """What the user said the run is (``--scenario``, ``--rule``, ``--init``; None: not said)."""

    scenario: str | None = None
    rule: str | None = None
    init: str | None = None

    def given(self) -> bool:
        return any(v is not None for v in (self.scenario, self.rule, self.init))

    def flags(self) -> str:
        return "/".join(f for f, v in (("--scenario", self.scenario), ("--rule", self.rule),
                                       ("--init", self.init)) if v is not None)

    def of(self, served: Scenario) -> Scenario:
        """The scenario said: the file (or else the served one) under the rule and init said."""
        sc = load(self.scenario) if self.scenario is not None else served
        sc = sc.with_rule(self.rule) if self.rule else sc
        return sc.replace(init=self.init) if self.init else sc


class Watcher:
    """What one read-only session sees of run ``run``: its listener's items, taken in order."""

    def __init__(self, view: View, run: str, n: int, theta: int, steps: int,
                 q: "queue.SimpleQueue[Item]") -> None:
        self.view = view
        # the same checks as the run's own supervisor: shapes, step count, our clock
        self.inbox = Inbox(Expect(run, None, n, theta, view.N, steps, time.time))
        self.q = q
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
        if tag == "control":
            msg = self.inbox.other(None, data, Control)
            if msg is not None and isinstance(msg.body, Start):
                self.view.wall0 = msg.body.t0  # the run's wall time counts from its t0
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


def watch(expected: Expected, run_id: str, flags: ZenohFlags, credentials: Path | None,
          seconds: float | None, foxglove: int | None, router_timeout: float) -> str:
    """Watch run ``run_id`` through the router at ``flags.connect`` until it ends (or
    ``seconds``), waiting at most ``router_timeout`` for a router and for the run's
    supervisor; the last line to say. ValueError (one line) when no router or no supervisor
    of the run answers in time, or the run is not the one ``expected``."""
    end = None if seconds is None else time.time() + seconds
    wait = router_timeout if seconds is None else min(router_timeout, seconds)
    extra = tls(flags.tls_ca, flags.tls_cert, flags.tls_key)
    if credentials is not None:
        extra += client_credentials(*read_credentials(credentials))
    # no router within the wait: Zenoh gives up, open_session says so in one line naming -e
    extra += [("connect/timeout_ms", str(max(1, int(wait * 1000))))]
    conf = make_config("client", flags.connect, flags.listen, flags.config, flags.cfg, extra)
    quiet_logs()
    say = lambda line: print(f"etcnet watch: {line}", flush=True)  # noqa: E731
    with open_session(conf, flags.connect, say) as session:
        q: queue.SimpleQueue[Item] = queue.SimpleQueue()
        listener = Listener(session, run_id, q.put, supervisor=True)
        w = None
        try:
            early = _supervisor_seen(q, run_id, flags, time.time() + wait if end is None else
                                     min(end, time.time() + wait))
            info = _served(session, run_id, end)
            sc = _scenario_of(info, expected)
            w = _watcher(sc, info, run_id, q)
            for item in early:
                w.take(*item)
            if foxglove is not None:
                w.live = LiveServer(w.view, foxglove)
                print(f"foxglove: serving ws://127.0.0.1:{w.live.port}", flush=True)
            print(f"watching run {run_id} ({sc.name}, {sc.trigger.spec}, N = {sc.N}, T = "
                  f"{sc.run.T:g} s) via {', '.join(flags.connect)}", flush=True)
            if info.t0 is not None and time.time() > info.t0 + sc.run.T / info.scale:
                # its agents are done: what they sent is in the run folder, not on the wire
                say(f"run {run_id} reached T = {sc.run.T:g} s "
                    f"{time.time() - info.t0 - sc.run.T / info.scale:.1f} s ago; its supervisor is "
                    "writing its report: read it in its run folder (or etcnet replay it)")
            _loop(w, end)
        except KeyboardInterrupt:
            pass
        finally:
            if w is not None and w.live is not None:
                w.live.close()
            listener.close()
    if w is None:
        return "watch: stopped before the run's supervisor answered"
    rejected = sum(w.inbox.rejected.values())
    return (f"watch: {w.records} records, {len(w.summaries)} summaries, {rejected} rejected; "
            + ("the run's supervisor is gone" if w.supervisor_gone else
               "every summary seen" if w.done() else "stopped"))


def _supervisor_seen(q: "queue.SimpleQueue[Item]", run_id: str, flags: ZenohFlags,
                     until: float) -> list[Item]:
    """Wait for the token of the run's supervisor; what came meanwhile, in order."""
    early: list[Item] = []
    began = time.time()
    while True:
        try:
            item = q.get(timeout=max(0.0, until - time.time()))
        except queue.Empty:
            raise ValueError(
                f"RUN_ID {run_id}: no supervisor of this run on {', '.join(flags.connect)} "
                f"within {until - began:.3g} s (a local run says its id and endpoint in its "
                "first lines and in the first line of its log.txt)") from None
        early.append(item)
        if item[0] == "supervisor" and item[2]:
            return early


def _served(session: Any, run_id: str, end: float | None) -> RunScenario:
    """The run as its supervisor tells it."""
    timeout = QUERY_S if end is None else max(0.1, min(QUERY_S, end - time.time()))
    payload = query_scenario(session, run_id, timeout)
    if payload is None:
        raise ValueError(f"RUN_ID {run_id}: its supervisor did not answer the scenario query "
                         f"within {timeout:g} s")
    try:
        return decode(payload, Expect(run_id, now=time.time), RunScenario)
    except RejectError as exc:
        raise ValueError(f"RUN_ID {run_id}: its supervisor's scenario reply was refused: {exc}") from None


def _scenario_of(info: RunScenario, expected: Expected) -> Scenario:
    """The served scenario, checked against its hash and against what the user said."""
    # a user rule's module: beside the --scenario said, else in the current directory or PYTHONPATH
    folder = str(Path(expected.scenario).resolve().parent) if expected.scenario else None
    served = from_text(info.text, info.name, folder=folder).with_rule(info.rule).replace(init=info.init)
    whole, parts = fingerprint_parts(served)
    if whole != info.hash:
        raise ValueError(f"RUN_ID {info.run}: its supervisor served a scenario whose hash {whole} "
                         f"is not the run's {info.hash} (the file changed since the run began?)")
    if expected.given():
        said, said_parts = fingerprint_parts(expected.of(served))
        if said != whole:
            raise ValueError(f"{expected.flags()}: not the scenario of run {info.run}, which runs "
                             f"{difference(said_parts, parts)}; hash {said} against the run's {whole}")
    return served


def _watcher(sc: Scenario, info: RunScenario, run_id: str, q: "queue.SimpleQueue[Item]") -> Watcher:
    """The watcher of the served scenario; its wall time from the run's t0 if it has started."""
    view = View(sc.N, sc.run.h, sc.run.T, clock=time.time)
    view.wall0 = info.t0
    theta = (sc.N - 1) * sc.n if sc.trigger.instance.carries_theta else 0
    return Watcher(view, run_id, sc.n, theta, sc.run.steps, q)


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
