"""Process titles: what ``ps`` and ``pgrep -af etcnet`` show of each etcnet process.

Every agent shows as ``python3 -m agent ...`` or, forked, as its fork server's command line;
its title says what it is instead (``etcnet agent 3 run 6426e099``). setproctitle rewrites the
process's argv area (``/proc/PID/cmdline``) and its name (``/proc/PID/comm``, 15 characters).
"""

from __future__ import annotations

import setproctitle

PREFIX = "etcnet"


def set_title(what: str) -> None:
    """Call this process ``etcnet <what>``."""
    setproctitle.setproctitle(f"{PREFIX} {what}")
