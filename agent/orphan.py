"""An agent launched by a supervisor ends with it, even before its session is open."""

from __future__ import annotations

import ctypes
import os
import signal
import sys

PR_SET_PDEATHSIG = 1


def stop_with_parent(parent: int) -> None:
    """Ask the kernel for SIGTERM when ``parent`` goes (Linux ``prctl``); exit if it is gone.

    Before the agent's handlers are installed SIGTERM ends the process (a wait in
    ``zenoh.open`` included); afterwards it is an ordinary stop: summary, exit 0.
    """
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    if os.getppid() != parent:
        raise SystemExit(f"etcnet agent: the supervisor (pid {parent}) is gone; not starting")
