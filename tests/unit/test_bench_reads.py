"""The benches' reads of /proc in the middle of a run: every thread's run time, read from a
thread of its own under SCHED_IDLE (bench/realtime.py)."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

import pytest

from bench.realtime import run_ns, when_idle
from bench.scale import cpu_of

BUSY = """
import threading, time
spun = threading.Barrier(3)
def spin(seconds):
    end = time.thread_time() + seconds
    while time.thread_time() < end:
        pass
    spun.wait()
    threading.Event().wait()  # alive, and idle, until the process ends
for _ in range(2):
    threading.Thread(target=spin, args=(0.15,), daemon=True).start()
spun.wait()
print("done", flush=True)
input()
"""


def test_run_ns_counts_every_thread_of_a_process():
    # the child spun 0.15 s of CPU in each of two threads, which stay alive: both are counted
    child = subprocess.Popen([sys.executable, "-c", BUSY], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "done"
        assert run_ns(child.pid) >= 0.3e9
        assert cpu_of([child.pid]) == pytest.approx(run_ns(child.pid) / 1e9, rel=0.05)
        assert cpu_of([child.pid], idle=False) == pytest.approx(run_ns(child.pid) / 1e9, rel=0.05)
    finally:
        child.stdin.close()
        child.wait(timeout=10)
    with pytest.raises(FileNotFoundError):
        run_ns(child.pid)  # reaped: nothing to read
    assert cpu_of([child.pid]) == 0.0  # a process gone is skipped, not an error


def test_run_ns_grows_by_the_cpu_a_thread_spends():
    before = run_ns(os.getpid())
    end = time.thread_time() + 0.05
    while time.thread_time() < end:
        pass
    assert run_ns(os.getpid()) - before >= 0.045e9


def test_when_idle_reads_under_sched_idle_and_leaves_the_caller_as_it_was():
    policy = os.sched_getscheduler(0)
    seen = when_idle(lambda: (os.sched_getscheduler(0), threading.get_native_id()))
    assert seen[0] == os.SCHED_IDLE and seen[1] != threading.get_native_id()
    assert os.sched_getscheduler(0) == policy


def test_when_idle_raises_what_the_read_raised():
    def read() -> int:
        raise FileNotFoundError("/proc/1/task/x")
    with pytest.raises(FileNotFoundError, match="/proc/1/task/x"):
        when_idle(read)
