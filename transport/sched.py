"""Real-time scheduling: ``SCHED_FIFO`` for the path a record takes, in the real-time phase.

On a small machine every agent process shares two cores with the others, the router and the
supervisor. The boundaries come in a burst (every agent within a quarter of a step), and a
record's hops (the sender's Zenoh threads, the router's, the receiver's and the Python thread
that stamps its arrival) used to wait behind the other agents' main threads for a CPU: that
wait, not the network, made records late at 100 agents (docs/performance.md, "The record's path
under SCHED_FIFO"). So with ``--rt-priority P`` the threads a record passes through run under
``SCHED_FIFO`` at P (each takes a few microseconds a message and blocks again), an agent's main
thread at P - 1 only from the wake before an own event whose record is made ahead to the
moment that record is handed over, and the computing (plans, catch-ups, other boundaries) stays
under the default scheduler. The kernel's real-time throttling
(``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by default) still leaves the ordinary threads
their share. It needs root or ``CAP_SYS_NICE`` (``cap_add: [SYS_NICE]`` in docker compose).
"""

from __future__ import annotations

import os
import threading
from typing import Callable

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


# the threads of Zenoh's runtimes are named for their runtime and numbered (rx-0, app-1, ...)
ZENOH_THREADS = ("rx-", "tx-", "app-", "acc-", "net-")


def _threads(keep: Callable[[int, str], bool]) -> list[int]:
    """This process's thread ids for which ``keep(tid, name)`` holds."""
    found = []
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/comm") as f:
                name = f.read().strip()
        except FileNotFoundError:  # gone meanwhile
            continue
        if keep(int(tid), name):
            found.append(int(tid))
    return found


def _set(tids: list[int], policy: int, priority: int) -> int:
    done = 0
    for tid in tids:
        try:
            os.sched_setscheduler(tid, policy, os.sched_param(priority))
            done += 1
        except ProcessLookupError:  # a thread gone meanwhile is skipped
            continue
    return done


def others(priority: int) -> int:
    """Every thread of this process but the calling one under ``SCHED_FIFO`` at ``priority``:
    an agent's Zenoh threads and the Python threads that run its subscribers' callbacks (its
    computing is all on its main thread). How many."""
    me = threading.get_native_id()
    return _set(_threads(lambda tid, _name: tid != me), os.SCHED_FIFO, priority)


def zenoh_threads(priority: int) -> int:
    """The threads of this process's Zenoh runtimes under ``SCHED_FIFO`` at ``priority``, and
    none of its Python threads: in a supervisor or a router the Zenoh threads forward the
    records, the Python threads do the process's own (heavier) work. How many."""
    return _set(_threads(lambda _tid, name: name.startswith(ZENOH_THREADS)), os.SCHED_FIFO,
                priority)


def this_thread(priority: int) -> None:
    """The calling thread under ``SCHED_FIFO`` at ``priority``, or (0) the default scheduler."""
    if priority:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    else:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def ordinary() -> None:
    """Every thread of this process back under the default scheduler."""
    _set(_threads(lambda _tid, _name: True), os.SCHED_OTHER, 0)


def sender_priority(priority: int) -> int:
    """The priority of an agent's main thread while its record waits to go out, under
    ``--rt-priority P``: below the path it is sent on (P - 1), and at least 1."""
    return max(1, priority - 1)
