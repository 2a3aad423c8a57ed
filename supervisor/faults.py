"""What the supervisor does about faults: router outages and restarts of dead agents."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import zenoh

from protocol import keys
from supervisor.launcher import Launcher
from supervisor.recorder import Recorder

if TYPE_CHECKING:
    from supervisor.run import Progress

MAX_RESTARTS = 3
# agents cut off with the router that are not back this long after it are lost; a DELETE
# seen this long after an outage is judged with it (it may be drained after the router is back)
COME_BACK_S = 5.0
# an external agent lost is awaited this long: its host may start it again (a container's
# restart policy), and it resumes from its checkpoint
REJOIN_S = 10.0


class RouterWatch:
    """Outages of the router this supervisor is a client of (none when it is the router)."""

    def __init__(self, session: zenoh.Session, client: bool, p: "Progress", rec: Recorder,
                 sim_at: Callable[[float], float]) -> None:
        self.s, self.client, self.p, self.rec, self.sim_at = session, client, p, rec, sim_at

    def down(self) -> bool:
        """A client of a router that has none connected: cut off from every agent."""
        return self.client and not list(self.s.info.routers_zid())

    def cut_off(self) -> bool:
        """Down now, or back from an outage less than :data:`COME_BACK_S` ago: a DELETE seen
        now belongs to the outage, whatever order the two were noticed in."""
        if self.down():
            return True
        out = self.p.outages
        return bool(out) and out[-1][1] is not None and time.time() - out[-1][1] < COME_BACK_S

    def poll(self) -> None:
        """Open or close an outage; agents not back in time after one are lost."""
        if not self.client:
            return
        down, now, out = self.down(), time.time(), self.p.outages
        if down and (not out or out[-1][1] is not None):
            out.append([now, None])
            self.rec.log(f"ROUTER LOST at sim t = {self.sim_at(now):.2f} s: waiting for it to come back")
        elif not down and out and out[-1][1] is None:
            out[-1][1] = now
            self.rec.log(f"router back after {now - out[-1][0]:.2f} s")
        elif not down and self.p.away and out and now - out[-1][1] > COME_BACK_S:
            for agent in sorted(self.p.away):
                self.p.lost[agent] = now
                self.rec.log(f"AGENT LOST: agent {agent} did not come back after the router outage")
            self.p.away.clear()


class RestartLog:
    """The restarts of a run as the supervisor sees them: died, started again, back, first record.

    A restart the supervisor made itself (``--restart``) is logged when it starts the process; an
    external agent that comes back by itself (a container restarted by Docker's restart policy,
    resuming from its checkpoint) is logged when its token reappears after it was lost.
    """

    def __init__(self, p: "Progress", rec: Recorder, sim_at: Callable[[float], float],
                 external: bool) -> None:
        self.p, self.rec, self.sim_at, self.external = p, rec, sim_at, external

    def gone(self, lost: dict[int, float]) -> set[int]:
        """The lost agents the run no longer waits for (an external one only after REJOIN_S)."""
        now = time.time()
        return {a for a, t in lost.items() if not self.external or now - t > REJOIN_S}

    def respawned(self, agent: int, died: float, now: float) -> None:
        self.p.restarts.append({"agent": agent, "died": died, "died_sim": self.sim_at(died),
                                "respawned": now, "back": None, "first_record": None})

    def pending(self, agent: int | None = None) -> dict | None:
        """The restart of ``agent`` (any agent if None) whose agent is not back yet."""
        for r in self.p.restarts:
            if r["back"] is None and agent in (None, r["agent"]):
                return r
        return None

    def on_back(self, agent: int, died: float | None) -> None:
        """Its liveliness token is back; ``died`` is when it was lost (None if it was not)."""
        r = self.pending(agent)
        now = time.time()
        if r is None and died is not None and self.external and self.p.t0 is not None:
            # an external agent started again by its host: we learn of it only now
            self.p.restarts.append(r := {"agent": agent, "died": died, "died_sim": self.sim_at(died),
                                         "respawned": None, "back": None, "first_record": None})
        if r is not None:
            r["back"] = now
            self.rec.log(f"agent {agent} back: recovered {r['back'] - r['died']:.3f} s after it died")

    def on_record(self, agent: int) -> None:
        for r in self.p.restarts:
            if r["agent"] == agent and r["first_record"] is None:
                r["first_record"] = time.time()


class Restarter:
    """``--restart``: a dead agent is started again from its checkpoint, at most 3 times.

    Parameters
    ----------
    argv_for : callable
        The agent's command line (without ``--restore``) for an agent id.
    """

    def __init__(self, launcher: Launcher, log: RestartLog, rec: Recorder, folder: Path,
                 argv_for: Callable[[int], list[str]]) -> None:
        self.launcher, self.log, self.p, self.rec, self.folder = launcher, log, log.p, rec, folder
        self.argv_for = argv_for

    def poll(self) -> None:
        for a in self.launcher.dead():
            done = sum(1 for r in self.p.restarts if r["agent"] == a)
            if a in self.p.summaries or done >= MAX_RESTARTS:
                continue
            if not (self.folder / keys.checkpoint_file(a)).exists():
                continue  # died before its first checkpoint: nothing to resume
            now = time.time()
            proc = self.launcher.respawn(a, self.argv_for(a) + ["--restore"])
            died = self.p.lost.get(a, now)
            self.log.respawned(a, died, now)
            self.rec.log(f"AGENT RESTARTED: agent {a}, pid {proc.pid}, {now - died:.3f} s after it died")
            self.rec.log(f"agent {a}: pid {proc.pid}", echo=False)
