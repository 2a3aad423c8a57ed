"""One lifecycle per agent, as the supervisor sees it: an explicit state machine.

Every agent of a run moves through

    expected/launched -> joined -> ready -> running -> summary -> stopped

with the faults ``gone`` (liveliness or process gone without a summary, judged
:data:`SETTLE_S` later), ``lost``, ``away`` (cut off with the router, expected back),
``restarting`` and ``died`` (its process exited before it ever joined). The :class:`Fleet` is
driven by events (liveliness PUT/DELETE, status bodies, the router up or down, a process exit,
a restart, the start and the stop) and by an injected clock; it knows no Zenoh and no process.

A DELETE is not judged when it arrives but once it has settled, against the router's whole
history since :data:`COME_BACK_S` before it: a DELETE noticed before the router outage that
caused it and one noticed after give the same verdict, whatever the order of the two events.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Callable

# a liveliness DELETE is judged this long after it came, with the router's history meanwhile
SETTLE_S = 0.25
# agents cut off with the router that are not back this long after it are lost; a DELETE
# seen this long after an outage is judged with it
COME_BACK_S = 5.0
# an external agent lost is awaited this long: its host may start it again (a container's
# restart policy), and it resumes from its checkpoint
REJOIN_S = 10.0


class State(enum.Enum):
    """Where one agent is in its lifecycle."""

    EXPECTED = "expected"      # an external agent not seen yet
    LAUNCHED = "launched"      # its process started, no liveliness token yet
    JOINED = "joined"          # liveliness token seen
    READY = "ready"            # ready body received (its hash is checked by the supervisor)
    RUNNING = "running"        # the start was sent
    SUMMARY = "summary"        # its summary arrived, its token may still be live
    STOPPED = "stopped"        # gone after its summary: stopped on purpose or at T
    GONE = "gone"              # liveliness or process gone without a summary: verdict pending
    AWAY = "away"              # gone during a router outage: cut off with us, expected back
    LOST = "lost"              # liveliness gone without a summary, router up
    RESTARTING = "restarting"  # started again from its checkpoint, not back yet
    DIED = "died"              # its process exited before it ever joined


# the states an agent is in while its token is (or may be) live and no summary came
ACTIVE = (State.JOINED, State.READY, State.RUNNING)
# the states in which the run no longer waits for an agent
SETTLED = (State.SUMMARY, State.STOPPED, State.DIED)
# its token went (cut off, lost): a PUT now is the agent back
GONE = (State.GONE, State.AWAY, State.LOST)


@dataclass(frozen=True)
class Change:
    """One transition: ``agent`` went from ``old`` to ``new`` at ``at`` because of ``why``."""

    agent: int
    old: State
    new: State
    at: float
    why: str


@dataclass
class Restart:
    """One restart of an agent: when it died, was started again, came back, sent a record."""

    agent: int
    died: float
    respawned: float | None = None
    back: float | None = None
    first_record: float | None = None


@dataclass
class Life:
    """One agent's state and what came with it."""

    agent: int
    state: State
    since: float = 0.0
    ready: dict | None = None
    summary: dict | None = None
    gone_at: float | None = None    # when its liveliness or process went (GONE, AWAY)
    lost_at: float | None = None    # when it was judged lost (kept once back, for the report)
    exited: bool = False            # its process exited (agents we launched only)


@dataclass
class Fleet:
    """The lifecycles of agents 1..N of one run.

    Parameters
    ----------
    N : int
        Number of agents.
    clock : callable
        Wall-clock seconds (``time.time`` in a run, a fake clock in tests); every event is
        stamped with it.
    on_change : callable
        Told every transition (the supervisor logs the ones that matter).
    external : bool
        Agents started elsewhere: a lost one is awaited :data:`REJOIN_S` before the run gives
        up on it.
    """

    N: int
    clock: Callable[[], float]
    on_change: Callable[[Change], None] = lambda change: None
    external: bool = False
    settle: float = SETTLE_S
    come_back: float = COME_BACK_S
    rejoin: float = REJOIN_S
    lives: dict[int, Life] = field(default_factory=dict)
    outages: list[list[float | None]] = field(default_factory=list)
    restarts: list[Restart] = field(default_factory=list)
    started: bool = False
    stopping: bool = False

    def __post_init__(self) -> None:
        for a in range(1, self.N + 1):
            self.lives.setdefault(a, Life(a, State.EXPECTED, self.clock()))

    # ---- events ---------------------------------------------------------------------
    def launched(self, agent: int) -> None:
        """We started its process."""
        self._go(agent, State.LAUNCHED, "process started", State.EXPECTED)

    def live(self, agent: int, put: bool) -> None:
        """Its liveliness token appeared (``put``) or went."""
        life = self.lives[agent]
        if put:
            self._back(life)
        elif life.state is State.SUMMARY:
            self._go(agent, State.STOPPED, "liveliness gone after its summary")
        elif life.state in ACTIVE:
            self._gone(life, "liveliness gone without a summary")

    def ready(self, agent: int, body: dict) -> None:
        """Its ready body came (hash, init records sent)."""
        life = self.lives[agent]
        life.ready = body
        self._go(agent, State.READY, "ready", State.JOINED)

    def start(self) -> None:
        """The start was sent: every ready agent runs."""
        self.started = True
        for a, life in self.lives.items():
            if life.state is State.READY:
                self._go(a, State.RUNNING, "start sent")

    def summarized(self, agent: int, body: dict) -> None:
        """Its summary came: whatever it was doing, it is done (a late one after a DELETE too)."""
        life = self.lives[agent]
        life.summary = body
        if life.state in (State.EXPECTED, State.LAUNCHED, State.DIED):
            return  # never seen to join: kept, but it moves nothing
        gone = life.state in GONE or life.exited
        self._go(agent, State.STOPPED if gone else State.SUMMARY, f"summary at step {body['step']}")

    def exited(self, agent: int, code: int | None) -> None:
        """Its process exited (agents we launched): before it joined it died; after, it is gone."""
        life = self.lives[agent]
        life.exited = True
        if life.state is State.LAUNCHED:
            self._go(agent, State.DIED, f"process exited with code {code} before it joined")
        elif life.state is State.SUMMARY:
            self._go(agent, State.STOPPED, f"process exited with code {code} after its summary")
        elif life.state in (*ACTIVE, State.AWAY, State.RESTARTING):
            self._gone(life, f"process exited with code {code} without a summary")

    def restarting(self, agent: int) -> Restart:
        """We started it again from its checkpoint."""
        life = self.lives[agent]
        now = self.clock()
        died = life.lost_at or life.gone_at or now
        self.restarts.append(r := Restart(agent, died, respawned=now))
        life.exited = False
        self._go(agent, State.RESTARTING, f"started again {now - died:.3f} s after it died")
        return r

    def record(self, agent: int) -> None:
        """A record of ``agent`` arrived: the first one after a restart is noted."""
        for r in self.restarts:
            if r.agent == agent and r.back is not None and r.first_record is None:
                r.first_record = self.clock()

    def router(self, up: bool) -> bool:
        """The router this supervisor is a client of is there (``up``) or not; True when this
        opens or closes an outage."""
        now, out = self.clock(), self.outages
        if not up and (not out or out[-1][1] is not None):
            out.append([now, None])
            return True
        if up and out and out[-1][1] is None:
            out[-1][1] = now
            return True
        return False

    def stop(self) -> None:
        """The stop was sent: an agent gone without a summary is judged at :meth:`finish`."""
        self.stopping = True

    def finish(self) -> None:
        """The stop is over: every agent gone, away or restarting without its summary is lost."""
        for a, life in self.lives.items():
            if life.state in (State.GONE, State.AWAY, State.RESTARTING):
                self._lose(life, "gone after the stop without a summary")

    def tick(self) -> None:
        """Judge everything that is due: settled DELETEs, agents away too long."""
        now = self.clock()
        for life in self.lives.values():
            if life.state is State.GONE and not self.stopping and now >= life.gone_at + self.settle:
                self._judge(life)
            elif life.state is State.AWAY and self._away_over(now):
                self._lose(life, "not back after the router outage")

    # ---- what the run waits for -------------------------------------------------------
    def next_deadline(self) -> float | None:
        """The earliest instant :meth:`tick` (or the run's end) has something to decide."""
        times = [life.gone_at + self.settle for life in self.lives.values()
                 if life.state is State.GONE and not self.stopping]
        back = self._router_back()
        if back is not None and self.of(State.AWAY):
            times.append(back + self.come_back)
        if self.external:
            # only the waits still running: one over decides nothing more
            now = self.clock()
            times += [life.lost_at + self.rejoin for life in self.lives.values()
                      if life.state is State.LOST and life.lost_at + self.rejoin > now]
        return min(times, default=None)

    def done(self) -> bool:
        """Every agent settled: summary in, died, or lost for good (an external one after
        :data:`REJOIN_S`), and no restart pending."""
        now = self.clock()
        return all(life.state in SETTLED or life.state is State.LOST and not (
            self.external and now < life.lost_at + self.rejoin) for life in self.lives.values())

    def quiet(self, launched: bool) -> bool:
        """After the stop: every agent that joined sent its summary or went, and (``launched``)
        every process we started exited."""
        for life in self.lives.values():
            if life.state in ACTIVE or life.state is State.RESTARTING:
                return False
            if launched and not life.exited and life.state not in (State.EXPECTED, State.DIED):
                return False
        return True

    def of(self, *states: State) -> set[int]:
        """Agents in any of ``states``."""
        return {a for a, life in self.lives.items() if life.state in states}

    def joined(self) -> set[int]:
        """Agents whose token was seen at least once."""
        return set(self.lives) - self.of(State.EXPECTED, State.LAUNCHED, State.DIED)

    def readies(self) -> dict[int, dict]:
        return {a: life.ready for a, life in self.lives.items() if life.ready is not None}

    def summaries(self) -> dict[int, dict]:
        return {a: life.summary for a, life in self.lives.items() if life.summary is not None}

    def lost(self) -> dict[int, float]:
        """Agents lost now, with when."""
        return {a: life.lost_at for a, life in self.lives.items() if life.state is State.LOST}

    def states(self) -> dict[int, State]:
        return {a: life.state for a, life in self.lives.items()}

    # ---- transitions ------------------------------------------------------------------
    def _go(self, agent: int, new: State, why: str, *only: State) -> None:
        """Move ``agent`` to ``new`` (only from one of ``only`` when given)."""
        life = self.lives[agent]
        if (only and life.state not in only) or life.state is new:
            return
        old, life.state, life.since = life.state, new, self.clock()
        self.on_change(Change(agent, old, new, life.since, why))

    def _gone(self, life: Life, why: str) -> None:
        if life.state is not State.AWAY:
            life.gone_at = self.clock()
        if life.state is State.AWAY and life.exited:
            self._lose(life, why)  # a dead process is not cut off: it is lost
            return
        self._go(life.agent, State.GONE, why)

    def _back(self, life: Life) -> None:
        """Its token is (back) here."""
        if life.state in (State.EXPECTED, State.LAUNCHED):
            self._go(life.agent, State.JOINED, "liveliness token")
            return
        if life.state not in (State.GONE, State.AWAY, State.LOST, State.RESTARTING):
            return
        if life.state is State.LOST and self.external and self.started:
            # an external agent started again by its host: we learn of it only now
            self.restarts.append(Restart(life.agent, life.lost_at))
        r = next((r for r in self.restarts if r.agent == life.agent and r.back is None), None)
        if r is not None:
            r.back = self.clock()
        life.gone_at = None
        new = State.RUNNING if self.started else State.READY if life.ready else State.JOINED
        self._go(life.agent, new, "back" if r is None else
                 f"back: recovered {r.back - r.died:.3f} s after it died")

    def _judge(self, life: Life) -> None:
        """A settled DELETE: away if the router was out around it, else lost."""
        if not life.exited and self._cut_off(life.gone_at):
            self._go(life.agent, State.AWAY, "gone with the router: expected back")
        else:
            self._lose(life, "liveliness gone without a summary, router up")

    def _lose(self, life: Life, why: str) -> None:
        life.lost_at = self.clock()
        self._go(life.agent, State.LOST, why)

    def _cut_off(self, since: float) -> bool:
        """Whether an outage overlaps ``[since - come_back, now]``."""
        return any(end is None or end >= since - self.come_back for _, end in self.outages)

    def _router_back(self) -> float | None:
        """When the router came back from its last outage (None while out or never out)."""
        return self.outages[-1][1] if self.outages else None

    def _away_over(self, now: float) -> bool:
        back = self._router_back()
        return back is not None and now >= back + self.come_back
