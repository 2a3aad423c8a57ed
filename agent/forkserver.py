"""``python -m agent.forkserver [--parent PID]``: agents forked from one warm interpreter.

A fresh ``python -m agent`` spends about 0.4-0.5 s of CPU importing numpy, scipy.linalg and the
protocol before it does anything (bench/start.py). This process imports all that once, loads
each scenario once, and forks one child per agent; the child imports Zenoh and runs the agent.
Zenoh never runs here: a session opened in a child hangs when the parent had Zenoh going
(docs/design.md section 8), while a parent that never imported it forked 1,500 children, 100 at a time,
that all opened a session (measured here). The server is single-threaded (BLAS on one thread,
SIGCHLD through a wakeup pipe), so nothing is locked at fork time.

It reads spawn requests on stdin and answers on stdout (transport/forkwire.py); it reports
every child it reaps with its exit code. Each child is its own session and process group
(the launcher's SIGTERM and SIGKILL reach it and its children alone), writes to its log file,
and stops when the server is gone, as the server does when its ``--parent`` is gone: the
``--parent`` an agent is given (the supervisor, the server's own parent) becomes the server.
"""

from __future__ import annotations

import contextlib
import gc
import importlib
import io
import os
import select
import signal
import sys
import traceback
from typing import TYPE_CHECKING, NoReturn

from transport import forkwire
if TYPE_CHECKING:
    from protocol.scenario import Scenario

# no BLAS threads to fork around; the agents compute on one thread anyway (protocol/threads.py)
# and share two cores with a hundred others. Set by main() before numpy loads.
ONE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
# what every agent imports but Zenoh: loaded here once, shared by every child (copy on write)
PRELOAD = ("numpy", "scipy.linalg", "msgpack", "agent.node", "agent.checkpoint", "agent.orphan",
           "agent.stepclock", "protocol.core", "protocol.wire.messages", "transport.settings")


class Scenarios:
    """Scenario files loaded once per version of the file (path, size, mtime, inode)."""

    def __init__(self) -> None:
        self._loaded: dict[tuple, Scenario] = {}

    def load(self, path: str) -> Scenario:
        from protocol.scenario import load

        st = os.stat(path)
        key = (os.path.realpath(path), st.st_size, st.st_mtime_ns, st.st_ino)
        if key not in self._loaded:
            self._loaded[key] = load(path)
        return self._loaded[key]

    def warm(self, argv: list[str]) -> None:
        """Load the scenario of an agent's command line and build its model now, before the
        fork, so that the child finds both done (protocol/model.py ``prebuild``).

        A command line or scenario with an error is left to the child, which says so in its log.
        """
        from agent.args import options
        from protocol.model import prebuild

        try:
            with contextlib.redirect_stderr(io.StringIO()):
                _a, sc, _opts = options(argv, self.load)
            prebuild(sc)
        except (SystemExit, Exception):  # noqa: BLE001  (the child reports it)
            pass


def as_server_child(argv: list[str], server: int, supervisor: int) -> list[str]:
    """``argv`` with ``--parent SUPERVISOR`` replaced by ``--parent SERVER``.

    The agent then stops when the server is gone, and the server when the supervisor is.
    Any other ``--parent`` is kept: that agent refuses to start, as it should.
    """
    out = list(argv)
    for k, arg in enumerate(out[:-1]):
        if arg == "--parent" and out[k + 1] == str(supervisor):
            out[k + 1] = str(server)
    return out


class Server:
    """The request loop: read spawns, fork, report pids and exits."""

    def __init__(self, supervisor: int) -> None:
        self.supervisor = supervisor
        self.scenarios = Scenarios()
        # replies get a descriptor of their own; stray prints (ours, a library's) go to stderr
        self.reply_fd = os.dup(1)
        os.dup2(2, 1)
        self.wake_r, self.wake_w = os.pipe()
        os.set_blocking(self.wake_w, False)
        os.set_blocking(self.wake_r, False)
        signal.signal(signal.SIGCHLD, lambda *_: None)
        signal.set_wakeup_fd(self.wake_w)
        self.pending = b""

    def reply(self, line: bytes) -> None:
        os.write(self.reply_fd, line)

    def serve(self) -> None:
        """Until stdin closes (the launcher is done, or gone)."""
        self.reply(forkwire.ready(os.getpid()))
        while True:
            readable, _, _ = select.select([0, self.wake_r], [], [])
            if self.wake_r in readable:
                self._drain_wakeups()
            self.reap()
            if 0 in readable and not self._read_requests():
                break
        self.reap()

    def _drain_wakeups(self) -> None:
        try:
            while os.read(self.wake_r, 512):
                pass
        except BlockingIOError:
            pass

    def _read_requests(self) -> bool:
        chunk = os.read(0, 65536)
        if not chunk:
            return False
        self.pending += chunk
        *lines, self.pending = self.pending.split(b"\n")
        for line in lines:
            if line.strip():
                self.handle(line)
        return True

    def handle(self, line: bytes) -> None:
        try:
            msg = forkwire.decode(line)
            if msg["kind"] != "spawn":
                raise ValueError(f"fork server: expected a spawn request, found {msg['kind']!r}")
            agent, argv, log = int(msg["agent"]), [str(a) for a in msg["argv"]], str(msg["log"])
        except (ValueError, KeyError, TypeError) as exc:
            print(f"etcnet fork server: rejected a request: {exc}", file=sys.stderr, flush=True)
            self.reply(forkwire.failed(0, str(exc)))
            return
        self.scenarios.warm(argv)
        self.fork(agent, as_server_child(argv, os.getpid(), self.supervisor), log)

    def fork(self, agent: int, argv: list[str], log: str) -> None:
        sys.stdout.flush()
        sys.stderr.flush()
        gc.freeze()  # what the server holds is never scanned in a child: fewer copied pages
        grouped_r, grouped_w = os.pipe()
        try:
            pid = os.fork()
        except OSError as exc:
            os.close(grouped_r)
            os.close(grouped_w)
            self.reply(forkwire.failed(agent, f"fork: {exc.strerror}"))
            return
        if pid == 0:
            os.close(grouped_r)
            self.child(argv, log, grouped_w)
        os.close(grouped_w)
        gc.unfreeze()  # the server's own garbage stays collectable (freezing is for the child)
        # answer once the child is its own process group: a signal to the group at once
        # must reach it (EOF: the child closed its end after setsid, or died)
        os.read(grouped_r, 1)
        os.close(grouped_r)
        self.reply(forkwire.spawned(agent, pid))

    def child(self, argv: list[str], log: str, grouped: int) -> NoReturn:
        """The agent process: its own session, its log, the server's fds closed; never returns.

        ``grouped`` is closed once the child leads its own session (the server waits for it).
        """
        code = 1
        try:
            os.setsid()
            os.close(grouped)
            signal.set_wakeup_fd(-1)
            signal.signal(signal.SIGCHLD, signal.SIG_DFL)
            for fd in (self.reply_fd, self.wake_r, self.wake_w):
                os.close(fd)
            _redirect(log)
            sys.argv = ["agent", *argv]
            from agent.__main__ import run  # Zenoh loads here, in the child only

            code = run(argv, self.scenarios.load)
        except SystemExit as exc:
            code = _exit_code(exc)
        except BaseException:  # noqa: BLE001  (a child must never return into the server loop)
            traceback.print_exc()
        finally:
            for stream in (sys.stdout, sys.stderr):
                try:
                    stream.flush()
                except (OSError, ValueError):
                    pass
            os._exit(code)

    def reap(self) -> None:
        while True:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                return
            if pid == 0:
                return
            self.reply(forkwire.exited(pid, os.waitstatus_to_exitcode(status)))


def _redirect(log: str) -> None:
    """stdin from /dev/null, stdout and stderr appended to ``log`` (a restart keeps the old)."""
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.close(null)
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)


def _exit_code(exc: SystemExit) -> int:
    """What the interpreter would exit with for ``exc`` (a text is printed, then 1)."""
    if exc.code is None:
        return 0
    if isinstance(exc.code, int):
        return exc.code
    print(exc.code, file=sys.stderr)
    return 1


def main(argv: list[str]) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m agent.forkserver", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--parent", type=int, metavar="PID",
                   help="stop when this process (the supervisor) is gone")
    a = p.parse_args(argv)
    for var, value in ONE_THREAD.items():
        os.environ[var] = value  # a BLAS thread pool alive at fork() would be copied half-held
    if a.parent:
        from agent.orphan import stop_with_parent

        stop_with_parent(a.parent)
    for name in PRELOAD:
        importlib.import_module(name)
    if "zenoh" in sys.modules:
        raise SystemExit("etcnet fork server: zenoh was imported before the fork; refusing to fork")
    from transport.title import set_title

    supervisor = a.parent or os.getppid()
    set_title(f"fork server of supervisor {supervisor}")  # each child says which agent it is
    Server(supervisor).serve()
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
