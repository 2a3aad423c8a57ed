"""Everything one agent declares on its Zenoh session, and the handlers that feed its queue.

The agent runtime (``agent/runtime.py``) knows only the :class:`AgentLink` methods and the items
its inbound queue receives; ``devkit/memnet.py`` is the same link in memory, for unit tests.
Every callback here only converts and queues (one session thread runs them all).
"""

from __future__ import annotations

import time
from typing import Any, Callable

import zenoh

from protocol.wire import keys
from transport.samples import BLOCK, PUT
from transport.samples import liveliness as _liveliness
from transport.samples import payload as _payload

FETCH_TIMEOUT_S = 1.0


class LatestQuery:
    """A query on this agent's ``latest`` queryable: ``?from=K`` or nothing."""

    def __init__(self, query: zenoh.Query, key: str) -> None:
        self.query, self.key = query, key

    def first(self) -> int | None:
        """The ``from`` parameter; ValueError names it if it is not an integer >= 0."""
        raw = self.query.parameters.get("from")
        if raw is None:
            return None
        if not raw.isdigit():
            raise ValueError(f"from: expected an integer >= 0, found {raw!r}")
        return int(raw)

    def answer(self, payloads: list[bytes], error: str | None = None) -> None:
        if error is not None:
            self.query.reply_err(error)
        for data in payloads:
            self.query.reply(self.key, data)
        self.query.drop()


class AgentLink:
    """Publishers, subscribers, queryables and liveliness of agent ``agent`` of ``run``.

    Parameters
    ----------
    put : callable
        ``put(tag, agent, data[, at])`` of the agent's inbound queue; items: ``event``/``relay``
        (bytes, from in-neighbour ``agent``; a record with its arrival wall time ``at``), ``control`` (bytes), ``query``
        (:class:`LatestQuery`), ``alive``/``supervisor``/``router`` ((key, is_put)), ``matching`` (bool),
        ``fetched`` (bytes from ``agent``), ``fetch_done`` (``agent``'s query is over).
    clock_reply : callable
        Called in the callback (a clock reading is only worth something taken on arrival):
        the encoded reply to a clock query.
    """

    def __init__(self, session: zenoh.Session, run: str, agent: int, neighbours: list[int],
                 put: Callable[..., None], clock_reply: Callable[[], bytes]) -> None:
        self.s, self.run, self.id, self.put = session, run, agent, put
        key = lambda topic, j=agent: keys.agent_key(run, j, topic)  # noqa: E731
        handler = lambda tag, j=None, convert=_payload: (  # noqa: E731
            lambda obj: put(tag, j, convert(obj)))
        # a record's arrival is stamped here, where it enters the process (bench/latency.py)
        stamped = lambda j: (  # noqa: E731
            lambda sample: put("event", j, sample.payload.to_bytes(), time.time()))
        # declared for its matching status only (a restored agent waits for it); every put goes
        # on the session (transport/samples.py: PUT)
        self.pubs = {"event": session.declare_publisher(key("event"), **BLOCK)}
        self.keys = {t: zenoh.KeyExpr(key(t)) for t in ("event", "handshake", "status")}
        self.decl: list[Any] = [
            *(session.declare_subscriber(key("event", j), stamped(j)) for j in neighbours),
            *(session.declare_subscriber(key("handshake", j), handler("relay", j)) for j in neighbours),
            session.declare_subscriber(keys.control_key(run), handler("control")),
            session.declare_queryable(key("latest"), handler(
                "query", convert=lambda q: LatestQuery(q, key("latest")))),
            self.pubs["event"].declare_matching_listener(
                handler("matching", convert=lambda status: status.matching)),
            # only the in-neighbours' tokens: the whole run's would be N^2 samples at the join
            *(session.liveliness().declare_subscriber(key("alive", j), handler(
                "alive", convert=_liveliness), history=True) for j in neighbours),
            session.liveliness().declare_subscriber(keys.supervisor_alive(run), handler(
                "supervisor", convert=_liveliness), history=True),
            # an etcnet router's token: gone when our link to it is, back when it is
            session.liveliness().declare_subscriber(keys.router_alive(), handler(
                "router", convert=_liveliness), history=True),
            session.declare_queryable(key("clock"), lambda q: q.reply(key("clock"), clock_reply())),
        ]
        # the token comes last: when the supervisor sees it, every subscriber above exists
        self.decl.append(session.liveliness().declare_token(key("alive")))

    def publish(self, topic: str, payload: bytes) -> None:
        """``topic``: event, handshake or status (reliable, congestion control BLOCK)."""
        self.s.put(self.keys[topic], payload, **PUT)

    def matching(self) -> bool:
        """Whether the router knows a subscriber of our records yet."""
        return self.pubs["event"].matching_status.matching

    def fetch(self, agent: int, first: int | None) -> None:
        """Ask ``agent``'s ``latest`` queryable for its records from ``first`` (None: newest)."""
        key = keys.agent_key(self.run, agent, "latest")
        selector = key if first is None else f"{key}?from={first}"
        self.s.get(selector, zenoh.handlers.Callback(
            lambda reply: self.put("fetched", agent, reply.ok.payload.to_bytes(), time.time())
            if reply.ok is not None else None,
            lambda: self.put("fetch_done", agent, None)),
            timeout=FETCH_TIMEOUT_S, consolidation=zenoh.ConsolidationMode.NONE)

    def close(self) -> None:
        """Undeclare everything, token first (docs/design.md section 8: a declared callback hangs the exit)."""
        for obj in [*reversed(self.decl), *self.pubs.values()]:
            obj.undeclare()
