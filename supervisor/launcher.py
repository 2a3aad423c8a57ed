"""Starting agent processes and the shutdown ladder: stop, grace, SIGTERM, SIGKILL."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO


@dataclass
class AgentProcess:
    """One spawned agent: its own process group, its log file."""

    agent: int
    proc: subprocess.Popen
    log: IO[bytes]

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None


@dataclass
class Launcher:
    """Spawns ``python -m agent`` processes with ``subprocess`` (never fork with a session)."""

    logs: Path
    procs: dict[int, AgentProcess] = field(default_factory=dict)

    def spawn(self, agent: int, argv: list[str]) -> AgentProcess:
        self.logs.mkdir(parents=True, exist_ok=True)
        # append: a restarted agent keeps the log of the one that died
        log = (self.logs / f"agent-{agent}.log").open("ab")
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        proc = subprocess.Popen([sys.executable, "-m", "agent", *argv], stdout=log, stderr=log,
                                stdin=subprocess.DEVNULL, start_new_session=True, env=env)
        self.procs[agent] = AgentProcess(agent, proc, log)
        return self.procs[agent]

    def respawn(self, agent: int, argv: list[str]) -> AgentProcess:
        """Start ``agent`` again; whatever is left of its old process group goes first."""
        old = self.procs[agent]
        _signal_group(old.pid, signal.SIGKILL)
        old.proc.wait()
        old.log.close()
        return self.spawn(agent, argv)

    def dead(self) -> dict[int, int]:
        """Agents whose process has exited, with their exit codes."""
        return {a: p.proc.returncode for a, p in self.procs.items() if not p.alive()}

    def shutdown(self, grace: float, term_wait: float = 2.0) -> dict[int, str]:
        """Wait ``grace`` for a clean exit, then SIGTERM, then SIGKILL each process group.

        Returns how each agent ended: ``exit <code>``, ``sigterm`` or ``sigkill``.
        """
        how: dict[int, str] = {}
        self._wait(grace)
        for sig, name, wait in ((signal.SIGTERM, "sigterm", term_wait), (signal.SIGKILL, "sigkill", 5.0)):
            for a, p in self.procs.items():
                if p.alive():
                    how[a] = name
                    _signal_group(p.pid, sig)
            self._wait(wait)
        for a, p in self.procs.items():
            # the group may hold children of the agent: make sure none survives
            _signal_group(p.pid, signal.SIGKILL)
            how.setdefault(a, f"exit {p.proc.returncode}")
            p.log.close()
        return how

    def _wait(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        for p in self.procs.values():
            left = deadline - time.monotonic()
            if left <= 0:
                break
            try:
                p.proc.wait(timeout=left)
            except subprocess.TimeoutExpired:
                pass


def _signal_group(pid: int, sig: int) -> None:
    try:
        os.killpg(pid, sig)
    except (ProcessLookupError, PermissionError):
        pass
