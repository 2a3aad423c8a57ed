"""A process exit as an item on the supervisor's queue, the moment it happens.

One small thread per process waits on a pidfd (Linux): readable once the process has exited,
without reaping it, so ``subprocess.Popen`` still collects its exit code. The supervisor thus
blocks on its queue instead of polling its children.
"""

from __future__ import annotations

import os
import select
import threading
from typing import Any, Callable


def watch_exit(agent: int, pid: int, put: Callable[[tuple[str, str, Any]], None]) -> None:
    """Put ``("exit", str(agent), pid)`` once process ``pid`` has exited."""
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        put(("exit", str(agent), pid))  # already gone and reaped
        return

    def wait() -> None:
        try:
            select.select([fd], [], [])
        finally:
            os.close(fd)
        put(("exit", str(agent), pid))

    threading.Thread(target=wait, name=f"exit-{agent}", daemon=True).start()
