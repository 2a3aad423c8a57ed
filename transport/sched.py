"""Real-time scheduling of a process's threads: ``SCHED_FIFO`` for the real-time phase.

On a small machine every agent process shares two cores with the others, the router and the
supervisor. Under the default scheduler a boundary waits behind whatever the kernel chose to
run first; with ``SCHED_FIFO`` an agent's thread that wakes for its deadline preempts every
ordinary thread at once (docs/performance.md). The kernel's real-time throttling
(``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by default) still leaves the ordinary threads
their share. It needs root or ``CAP_SYS_NICE`` (``cap_add: [SYS_NICE]`` in docker compose).
"""

from __future__ import annotations

import os

PRIORITY_MAX = 99


def check(priority: int, flag: str = "--rt-priority") -> None:
    """Raise ValueError naming ``flag`` if this process may not use ``SCHED_FIFO`` at
    ``priority`` (it tries it on the calling thread and goes back)."""
    if not 1 <= priority <= PRIORITY_MAX:
        raise ValueError(f"{flag}: expected an integer 1..{PRIORITY_MAX}, found {priority}")
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        raise ValueError(f"{flag}: SCHED_FIFO at priority {priority} refused ({exc.strerror}): "
                         "run as root or with CAP_SYS_NICE, or leave the flag out") from None
    os.sched_setscheduler(0, policy, param)


def _all_threads(policy: int, priority: int) -> None:
    # every thread of the process (Zenoh's included); a thread gone meanwhile is skipped
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setscheduler(int(tid), policy, os.sched_param(priority))
        except ProcessLookupError:
            continue


def realtime(priority: int) -> None:
    """Every thread of this process under ``SCHED_FIFO`` at ``priority``."""
    _all_threads(os.SCHED_FIFO, priority)


def ordinary() -> None:
    """Every thread of this process back under the default scheduler."""
    _all_threads(os.SCHED_OTHER, 0)
