"""Agent runtimes in memory on one fake clock: every phase and fault without Zenoh or sleep.

:class:`MemoryNet` is a discrete-event loop over several :class:`~agent.runtime.AgentRuntime`:
it hands every queued item to its runtime, and when none is left moves the :class:`FakeClock`
to the earliest deadline and calls ``on_time`` on every runtime due then, in id order. What a
runtime publishes reaches the queues of its out-neighbours (records, relays), the test (statuses,
``statuses``) or its neighbour's ``latest`` store (refetch), after an optional latency.
Nothing to take and no deadline is :class:`Idle` (a real agent would block forever).
"""

from __future__ import annotations

import heapq
import itertools
from collections import deque
from typing import Any, Callable

from agent.inbound import Item
from agent.options import AgentOptions
from agent.phase import Phase
from agent.runtime import AgentRuntime
from protocol.wire import keys
from protocol.wire.messages import Control, encode
from protocol.scenario import Scenario


class Idle(Exception):
    """The runtimes wait for something that nothing will send."""


class FakeClock:
    """Wall and monotonic time that move only when told."""

    def __init__(self, wall: float = 1.8e9) -> None:
        self.t = 0.0
        self.wall0 = wall

    def time(self) -> float:
        return self.wall0 + self.t

    def monotonic(self) -> float:
        return self.t

    def advance_to(self, monotonic: float) -> None:
        self.t = max(self.t, monotonic)


class MemoryInbound:
    """One runtime's queue."""

    def __init__(self) -> None:
        self.items: deque[Item] = deque()

    def put(self, tag: str, agent: int | None = None, data: Any = None, at: float = 0.0) -> None:
        self.items.append(Item(tag, agent, data, at))


class MemoryQuery:
    """A query on an agent's ``latest``: the replies go back to the asker's queue."""

    def __init__(self, first: int | None, agent: int, reply_to: MemoryInbound) -> None:
        self._first, self.agent, self.reply_to = first, agent, reply_to

    def first(self) -> int | None:
        return self._first

    def answer(self, payloads: list[bytes], error: str | None = None) -> None:
        for data in payloads:
            self.reply_to.put("fetched", self.agent, data)
        self.reply_to.put("fetch_done", self.agent, None)


class MemoryLink:
    """What one runtime sends, routed by its :class:`MemoryNet`; ``published[topic]`` keeps it."""

    def __init__(self, net: MemoryNet, agent: int, put, clock_reply, neighbours: list[int]) -> None:
        self.net, self.id, self.put, self.clock_reply = net, agent, put, clock_reply
        self.neighbours = neighbours
        self.published: dict[str, list[bytes]] = {"event": [], "handshake": [], "status": []}
        self.fetches: list[tuple[int, int | None]] = []
        self.closed = False

    def publish(self, topic: str, payload: bytes) -> None:
        self.published[topic].append(payload)
        self.net.route(self.id, topic, payload)

    def matching(self) -> bool:
        return True

    def fetch(self, agent: int, first: int | None) -> None:
        self.fetches.append((agent, first))
        if agent in self.net.inbound:
            self.net.inbound[agent].put("query", None, MemoryQuery(first, agent, self.net.inbound[self.id]))
        else:
            self.put("fetch_done", agent, None)

    def close(self) -> None:
        self.closed = True


class MemoryNet:
    """Runtimes of ``agents`` (default all) of ``scenario`` on one bus and one fake clock.

    Parameters
    ----------
    scenario : Scenario
        What every runtime runs.
    run : str
        The run id.
    agents : list of int, optional
        1-based ids given a runtime; records to the others are dropped.
    **opts
        Further :class:`AgentOptions` fields, for every runtime.
    """

    def __init__(self, scenario: Scenario, run: str, agents: list[int] | None = None,
                 clock: FakeClock | None = None, say: Callable[[str], None] | None = None,
                 wake: bool = False, **opts: Any) -> None:
        self.sc, self.run_id, self.opts = scenario, run, opts
        # wake: each runtime woken as agent/driver.py does, at next_wake (boundaries with
        # nothing to do let pass, caught up before an item is taken); else at every deadline
        self.wake = wake
        self.clock = clock or FakeClock()
        self.say = say or (lambda line: None)
        self.inbound: dict[int, MemoryInbound] = {}
        self.links: dict[int, MemoryLink] = {}
        self.runtimes: dict[int, AgentRuntime] = {}
        self.statuses: list[tuple[int, bytes]] = []
        self.latency = 0.0      # seconds a record takes on the bus
        self.cut: set[int] = set()  # agents whose records are lost
        self.later: list[tuple[float, int, int, str, bytes]] = []  # (due, order, sender, ...)
        self._order = itertools.count()
        for i in agents or range(1, scenario.N + 1):
            self.add(i)

    def add(self, agent: int, **opts: Any) -> AgentRuntime:
        """A (new) runtime for ``agent``: at the start, or restarted from its checkpoint."""
        inbound = self.inbound[agent] = MemoryInbound()

        def connect(put, clock_reply, neighbours):
            self.links[agent] = MemoryLink(self, agent, put, clock_reply, neighbours)
            return self.links[agent]

        rt = AgentRuntime(self.sc, AgentOptions(agent, self.run_id, **{**self.opts, **opts}),
                          connect, inbound.put, self.clock, say=self.say)
        self.runtimes[agent] = rt
        rt.begin()
        return rt

    def remove(self, agent: int) -> AgentRuntime:
        """``agent``'s process is gone (a crash): its queue and what it would receive too."""
        self.inbound.pop(agent)
        return self.runtimes.pop(agent)

    # ---- the bus ------------------------------------------------------------------
    def route(self, sender: int, topic: str, payload: bytes) -> None:
        if topic == "status":
            self.statuses.append((sender, payload))
            return
        if sender in self.cut:
            return
        if topic == "event" and self.latency > 0:
            heapq.heappush(self.later, (self.clock.t + self.latency, next(self._order),
                                        sender, topic, payload))
            return
        self._deliver(sender, topic, payload)

    def _deliver(self, sender: int, topic: str, payload: bytes) -> None:
        tag, at = ("event", self.clock.time()) if topic == "event" else ("relay", 0.0)
        for k in self.sc.graph.out_neighbours(sender - 1):
            if k + 1 in self.inbound:
                self.inbound[k + 1].put(tag, sender, payload, at)

    def control(self, body: Any) -> None:
        """The supervisor's control message to every agent."""
        self.put_all("control", None, encode(Control(self.run_id, body)))

    def put_all(self, tag: str, agent: int | None, data: Any) -> None:
        for q in self.inbound.values():
            q.put(tag, agent, data)

    def liveliness(self, agent: int, alive: bool) -> None:
        """``agent``'s token appears or goes, as every other agent sees it."""
        self.put_all("alive", None, (keys.agent_key(self.run_id, agent, "alive"), alive))

    # ---- the loop -----------------------------------------------------------------
    def run(self, until: Callable[[], bool] | None = None) -> None:
        """Events until ``until()`` or every runtime is stopped; Idle if nothing can happen."""
        while not (until is not None and until()):
            if all(rt.phase is Phase.STOPPED for rt in self.runtimes.values()):
                return
            if self._take_all():
                continue
            self._advance()

    def _take_all(self) -> bool:
        took = False
        for i in sorted(self.runtimes):
            rt, q = self.runtimes[i], self.inbound[i]
            while q.items:
                item = q.items.popleft()
                if self.wake:
                    rt.catch_up(item.at)
                rt.take(item)
                took = True
        return took

    def _advance(self) -> None:
        due = [(rt.next_wake() if self.wake else rt.next_deadline(), i)
               for i, rt in self.runtimes.items()]
        due = [(t, i) for t, i in due if t is not None]
        if self.later:
            due.append((self.later[0][0], 0))
        if not due:
            raise Idle("nothing queued and no deadline")
        t = min(due)[0]
        self.clock.advance_to(t)
        for d, i in sorted(due, key=lambda x: x[1]):
            if i and d <= t and i in self.runtimes:
                rt = self.runtimes[i]
                # as agent/driver.py: the boundaries let pass first, in one go
                if not (self.wake and rt.catch_up(mono=t)):
                    rt.on_time(t)
        # records on the bus arrive after the boundaries of their instant
        while self.later and self.later[0][0] <= t:
            _, _, sender, topic, payload = heapq.heappop(self.later)
            self._deliver(sender, topic, payload)

    def when(self, predicate: Callable[[AgentRuntime], bool]) -> Callable[[], bool]:
        """``until`` for :meth:`run`: every runtime satisfies ``predicate``."""
        return lambda: all(predicate(rt) for rt in self.runtimes.values())
