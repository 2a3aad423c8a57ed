"""Starting agent processes and the shutdown ladder: stop, grace, SIGTERM, SIGKILL.

Two ways to start an agent (``etcnet run --launcher``):

- ``fork`` (the default): one ``python -m agent.forkserver`` per run imports numpy, scipy and
  the protocol once and forks each agent from there (agent/forkserver.py); an agent's start
  costs a few tens of ms of CPU instead of about half a second (bench/start.py).
- ``subprocess``: each agent is a fresh ``python -m agent`` interpreter.

Either way each agent is its own session and process group, logs to ``agents/agent-<i>.log``
(the fork server to ``forkserver.log`` in the run folder) and
stops when the supervisor is gone; the supervisor never forks itself (its Zenoh session is
open).
"""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Protocol

from transport import forkwire
LAUNCHERS = ("fork", "subprocess")
# the fork server's imports take about 0.5 s of CPU; far more on a saturated machine
SERVER_READY_S = 60.0
# a fork and its answer take milliseconds; this is a server that stopped answering
SPAWN_REPLY_S = 30.0
RESPAWN_WAIT_S = 5.0  # at most this long for the exit of an agent killed to be restarted
# exit code of an agent whose fork server died before it could report it
UNKNOWN_EXIT = 255


class Process(Protocol):
    """What the launcher needs of a started agent: ``subprocess.Popen`` or :class:`ForkedProcess`."""

    pid: int
    returncode: int | None

    def poll(self) -> int | None: ...

    def wait(self, timeout: float | None = None) -> int: ...


@dataclass
class AgentProcess:
    """One spawned agent: its own process group, its log file (ours when we opened it)."""

    agent: int
    proc: Process
    log: IO[bytes] | None = None

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None


@dataclass
class Launcher:
    """Spawns agents, restarts them, reports the dead and stops them all.

    Parameters
    ----------
    logs : Path
        Folder of the agents' log files.
    kind : str
        ``fork`` or ``subprocess`` (module docstring).
    """

    logs: Path
    kind: str = "fork"
    procs: dict[int, AgentProcess] = field(default_factory=dict)
    server: ForkServer | None = None

    def __post_init__(self) -> None:
        if self.kind not in LAUNCHERS:
            raise ValueError(f"--launcher: expected one of {', '.join(LAUNCHERS)}, found {self.kind!r}")

    def spawn(self, agent: int, argv: list[str]) -> AgentProcess:
        self.logs.mkdir(parents=True, exist_ok=True)
        path = self.logs / f"agent-{agent}.log"
        if self.kind == "fork":
            if self.server is None:
                # beside agents/, which holds one log per agent
                self.server = ForkServer(self.logs.parent / "forkserver.log")
            self.procs[agent] = AgentProcess(agent, self.server.spawn(agent, argv, path.resolve()))
            return self.procs[agent]
        # append: a restarted agent keeps the log of the one that died
        log = path.open("ab")
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        proc = subprocess.Popen([sys.executable, "-m", "agent", *argv], stdout=log, stderr=log,
                                stdin=subprocess.DEVNULL, start_new_session=True, env=env)
        self.procs[agent] = AgentProcess(agent, proc, log)
        return self.procs[agent]

    def respawn(self, agent: int, argv: list[str]) -> AgentProcess:
        """Start ``agent`` again; whatever is left of its old process group goes first."""
        old = self.procs[agent]
        _signal_group(old.pid, signal.SIGKILL)
        try:
            old.proc.wait(timeout=RESPAWN_WAIT_S)
        except subprocess.TimeoutExpired:
            pass  # a stuck fork server's report; the old group had its SIGKILL
        if old.log is not None:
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
            if p.log is not None:
                p.log.close()
        if self.server is not None:
            self.server.close()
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


class ForkedProcess:
    """An agent forked by the fork server: not our child, so its exit comes from the server."""

    def __init__(self, pid: int, server: ForkServer) -> None:
        self.pid, self.server = pid, server
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is None and self.server.gone and not _exists(self.pid):
            self.returncode = UNKNOWN_EXIT
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        with self.server.changed:
            while self.poll() is None:
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    raise subprocess.TimeoutExpired(f"agent pid {self.pid}", timeout or 0.0)
                # a gone server reports nothing more: look again now and then
                self.server.changed.wait(0.05 if self.server.gone else left)
        return self.returncode  # type: ignore[return-value]


class ForkServer:
    """The supervisor's end of ``python -m agent.forkserver``: requests, pids, exit codes.

    A reader thread takes the server's lines; ``spawn`` waits for its answer.
    """

    def __init__(self, log_path: Path) -> None:
        self.log = log_path.open("ab")
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "agent.forkserver", "--parent", str(os.getpid())],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.log,
            start_new_session=True, env=env)
        self.log_path = log_path
        self.gone = False
        self.changed = threading.Condition()
        self.live: dict[int, ForkedProcess] = {}
        self.answers: queue.SimpleQueue[dict] = queue.SimpleQueue()
        threading.Thread(target=self._read, name="forkserver", daemon=True).start()
        self._answer("ready", SERVER_READY_S)

    def spawn(self, agent: int, argv: list[str], log: Path) -> ForkedProcess:
        try:
            self.proc.stdin.write(forkwire.spawn(agent, argv, str(log)))  # type: ignore[union-attr]
            self.proc.stdin.flush()  # type: ignore[union-attr]
        except OSError as exc:
            raise OSError(f"the fork server is gone ({exc.strerror}); see {self.log_path}") from None
        msg = self._answer("spawned", SPAWN_REPLY_S)
        # made by the reader thread: it may already hold the exit code of a child that died at once
        return msg["process"]

    def close(self) -> None:
        """End the server (it exits when its stdin closes) and reap it."""
        try:
            self.proc.stdin.close()  # type: ignore[union-attr]
        except OSError:
            pass
        try:
            self.proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            _signal_group(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
        self.log.close()

    def _answer(self, kind: str, timeout: float) -> dict:
        try:
            msg = self.answers.get(timeout=timeout)
        except queue.Empty:
            raise OSError(f"the fork server did not answer in {timeout:g} s; see {self.log_path}") from None
        if msg["kind"] == "failed":
            raise OSError(f"the fork server could not start agent {msg['agent']}: {msg['error']}")
        if msg["kind"] != kind:
            raise OSError(f"the fork server {msg.get('why', f'answered {msg}')}; see {self.log_path}")
        return msg

    def _read(self) -> None:
        for line in self.proc.stdout:  # type: ignore[union-attr]
            try:
                msg = forkwire.decode(line)
            except ValueError:
                continue
            with self.changed:
                if msg["kind"] == "spawned":
                    # registered here, before any exit of that pid can be read
                    msg["process"] = self.live[msg["pid"]] = ForkedProcess(msg["pid"], self)
                elif msg["kind"] == "exited" and msg["pid"] in self.live:
                    self.live.pop(msg["pid"]).returncode = msg["code"]
                self.changed.notify_all()
            if msg["kind"] != "exited":
                self.answers.put(msg)
        with self.changed:
            self.gone = True
            self.changed.notify_all()
        self.answers.put({"kind": "gone", "why": "exited"})


def _exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _signal_group(pid: int, sig: int) -> None:
    try:
        os.killpg(pid, sig)
    except (ProcessLookupError, PermissionError):
        pass
