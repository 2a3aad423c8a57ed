"""What the supervisor does about a dead agent: ``--restart`` starts it again from its checkpoint.

Router outages, agents away or lost and the restarts' timings are judged and kept by the
agents' lifecycles (``supervisor/run/lifecycle.py``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from protocol.wire import keys
from supervisor.run.launcher import Launcher
from supervisor.run.lifecycle import Fleet
from supervisor.runfolder.recorder import Recorder

MAX_RESTARTS = 3


class Restarter:
    """``--restart``: a dead agent is started again from its checkpoint, at most 3 times.

    Parameters
    ----------
    argv_for : callable
        The agent's command line (without ``--restore``) for an agent id.
    watch : callable
        ``watch(agent, pid)``: have the new process's exit queued like the first one's.
    """

    def __init__(self, launcher: Launcher, fleet: Fleet, rec: Recorder, folder: Path,
                 argv_for: Callable[[int], list[str]], watch: Callable[[int, int], None]) -> None:
        self.launcher, self.fleet, self.rec, self.folder = launcher, fleet, rec, folder
        self.argv_for, self.watch = argv_for, watch

    def on_exit(self, agent: int) -> None:
        """``agent``'s process exited: start it again if it died before its summary."""
        done = sum(1 for r in self.fleet.restarts if r.agent == agent)
        if self.fleet.lives[agent].summary is not None or done >= MAX_RESTARTS:
            return
        slot = self.folder / keys.checkpoint_file(agent)
        if not slot.exists() or slot.stat().st_size == 0:
            # died before its first checkpoint (its writer makes the files empty at its start,
            # and writes the first checkpoint to this one): nothing to resume
            return
        proc = self.launcher.respawn(agent, self.argv_for(agent) + ["--restore"])
        r = self.fleet.restarting(agent)
        self.rec.log(f"AGENT RESTARTED: agent {agent}, pid {proc.pid}, "
                     f"{r.respawned - r.died:.3f} s after it died")
        self.rec.log(f"agent {agent}: pid {proc.pid}", echo=False)
        self.watch(agent, proc.pid)
