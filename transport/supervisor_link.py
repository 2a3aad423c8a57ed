"""Everything a supervisor (or a read-only watcher) declares on its Zenoh session.

``supervisor/run/network_run.py`` and ``supervisor/view/watcher.py`` know only these methods and the items their
queue receives; every callback here only converts and queues (one session thread runs them
all), so the supervisor blocks on one queue with a timeout up to its next deadline.

Items put on the queue, as ``(tag, key, data)``:

- ``live``: an agent's liveliness token, ``data`` True on PUT, False on DELETE;
- ``supervisor``: the run's supervisor token (a watcher only), same data;
- ``control``: the supervisor's control message (a watcher only), ``data`` the payload bytes;
- ``router``: an ``etcnet router`` token (a client supervisor only), same data;
- ``status`` and ``event``: an agent's message, ``data`` the payload bytes;
- ``claimant``: a claimant token (a supervisor only), ``data`` True on PUT, False on DELETE;
- ``claim``: an id claim (a supervisor only), ``data`` a :class:`ClaimQuery` to answer.
"""

from __future__ import annotations

import time
from typing import Any, Callable

import zenoh

from protocol.wire import keys
from transport.samples import PUT
from transport.samples import liveliness as _liveliness
from transport.samples import payload as _payload

Put = Callable[[tuple[str, str, Any]], None]
CLOCK_TIMEOUT_S = 2.0


def _to(put: Put, tag: str,
        convert: Callable[[zenoh.Sample], Any]) -> Callable[[zenoh.Sample], None]:
    return lambda sample: put((tag, str(sample.key_expr), convert(sample)))


def _kind(sample: zenoh.Sample) -> bool:
    return _liveliness(sample)[1]


class Listener:
    """Subscribers on run ``run``: agents' tokens, status and event keys (and, with
    ``supervisor``, the supervisor's token and control key: what ``etcnet watch`` follows).
    Declares no publisher, queryable or token."""

    def __init__(self, session: zenoh.Session, run: str, put: Put,
                 supervisor: bool = False) -> None:
        live = session.liveliness()
        self.decl: list[Any] = [
            live.declare_subscriber(keys.all_agents(run, "alive"), _to(put, "live", _kind),
                                    history=True),
            session.declare_subscriber(keys.all_agents(run, "status"),
                                       _to(put, "status", _payload)),
            session.declare_subscriber(keys.all_agents(run, "event"), _to(put, "event", _payload)),
        ]
        if supervisor:
            self.decl.append(session.declare_subscriber(keys.control_key(run),
                                                        _to(put, "control", _payload)))
            # last: once the supervisor's token is seen, every subscriber above exists
            self.decl.append(live.declare_subscriber(keys.supervisor_alive(run),
                                                     _to(put, "supervisor", _kind), history=True))

    def close(self) -> None:
        """Undeclare everything (docs/design.md section 8: a declared callback hangs the exit)."""
        for obj in reversed(self.decl):
            obj.undeclare()
        self.decl = []


class ClaimQuery:
    """An agent's id claim, held until the supervisor's main loop answers it.

    A Zenoh query stays open until it is dropped: the reply may come from any thread, later
    than the callback that received it (supervisor/run/claims.py defers it to the main loop).
    """

    def __init__(self, query: zenoh.Query) -> None:
        self.query = query
        payload = query.payload
        self.payload = b"" if payload is None else payload.to_bytes()

    def answer(self, payload: bytes) -> None:
        """Reply once and close the query (the claimant may have stopped waiting: no matter)."""
        try:
            self.query.reply(self.query.key_expr, payload)
        finally:
            self.query.drop()

    def reject(self, reason: str) -> None:
        """An error reply (a claim that does not decode) and close the query."""
        try:
            self.query.reply_err(reason)
        finally:
            self.query.drop()


def query_scenario(session: zenoh.Session, run: str, timeout: float) -> bytes | None:
    """Ask the supervisor of ``run`` what the run is (:meth:`SupervisorLink._serve_scenario`):
    the payload of its reply, or None when no supervisor answered within ``timeout``."""
    for reply in session.get(keys.supervisor_scenario(run), timeout=timeout):
        if reply.ok is not None:
            return reply.ok.payload.to_bytes()
    return None


class SupervisorLink(Listener):
    """A supervisor's session: the listener, the control publisher, the clock queries, the
    scenario queryable, the supervisor's token and (``client``) the routers' tokens.

    Parameters
    ----------
    client : bool
        The session is a client of a router: its outages matter (:meth:`router_up`).
    scenario : callable, optional
        The encoded reply of the run's ``scenario`` queryable, made when asked.
    """

    def __init__(self, session: zenoh.Session, run: str, put: Put, client: bool,
                 scenario: Callable[[], bytes] | None = None) -> None:
        super().__init__(session, run, put)
        self.s, self.run, self.client = session, run, client
        if client:
            # an etcnet router's token goes when our link to it does: a wake-up at once
            self.decl.append(session.liveliness().declare_subscriber(
                keys.router_alive(), _to(put, "router", _kind), history=True))
        if scenario is not None:
            self._serve_scenario(scenario)
        self.control = zenoh.KeyExpr(keys.control_key(run))  # put on the session (samples.PUT)
        self._declare_claims(put)
        # the token comes last: agents that see it can be sure we listen
        self.decl.append(session.liveliness().declare_token(keys.supervisor_alive(run)))

    def _declare_claims(self, put: Put) -> None:
        """The claimants' tokens, then the claim queryable (docs/wire.md section 8): an agent
        claims only once it sees our token, declared after both."""
        self.decl += [
            self.s.liveliness().declare_subscriber(keys.all_claimants(self.run),
                                                   _to(put, "claimant", _kind), history=True),
            self.s.declare_queryable(keys.claim_key(self.run), lambda q: put(
                ("claim", str(q.key_expr), ClaimQuery(q)))),
        ]

    def _serve_scenario(self, scenario: Callable[[], bytes]) -> None:
        """``etcnet/<run>/supervisor/scenario``: a watcher learns the run from the run itself;
        answered from the callback (a read of what the supervisor holds, no wait)."""
        key = keys.supervisor_scenario(self.run)
        self.decl.append(self.s.declare_queryable(key, lambda q: q.reply(key, scenario())))

    def publish(self, payload: bytes) -> None:
        """Put one control message (reliable, congestion control BLOCK)."""
        self.s.put(self.control, payload, **PUT)

    def clock_replies(self, agent: int,
                      timeout: float = CLOCK_TIMEOUT_S) -> list[tuple[float, bytes]]:
        """Query ``agent``'s clock once: ``(receipt wall time, payload)`` of each reply."""
        out = []
        for reply in self.s.get(keys.agent_key(self.run, agent, "clock"), timeout=timeout):
            t4 = time.time()
            if reply.ok is not None:
                out.append((t4, reply.ok.payload.to_bytes()))
        return out

    def router_up(self) -> bool:
        """A router is connected (always True when this session is the router)."""
        return not self.client or bool(list(self.s.info.routers_zid()))


class RouterPresence:
    """An ``etcnet router``'s token and, with ``run``, a watch on that run's supervisor.

    Parameters
    ----------
    run : str or None
        Call ``gone()`` once the supervisor of ``run`` has come and gone (its token deleted).
    """

    def __init__(self, session: zenoh.Session, run: str | None, gone: Callable[[], None]) -> None:
        self.decl: list[Any] = [session.liveliness().declare_token(keys.router_alive())]
        if run is not None:
            seen = [False]

            def on_sample(sample: zenoh.Sample) -> None:
                if _kind(sample):
                    seen[0] = True
                elif seen[0]:
                    gone()
            self.decl.append(session.liveliness().declare_subscriber(
                keys.supervisor_alive(run), on_sample, history=True))

    def close(self) -> None:
        for obj in reversed(self.decl):
            obj.undeclare()
