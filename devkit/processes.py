"""Child processes of a bench or a test stopped for good: never one left running after it."""

from __future__ import annotations

import subprocess
import time
from typing import Iterable


def stop(procs: Iterable[subprocess.Popen], grace: float) -> None:
    """SIGTERM to every process still running, then SIGKILL to each that has not exited
    ``grace`` seconds later (one deadline for all: a stuck one does not add its wait to
    the next's); every one is reaped."""
    procs = list(procs)
    for p in procs:
        if p.poll() is None:
            p.terminate()
    deadline = time.monotonic() + grace
    for p in procs:
        try:
            p.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:  # stuck in its exit (a router was once left so)
            p.kill()
            p.wait()
