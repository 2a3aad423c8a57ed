"""SCHED_FIFO for the real-time phase (transport/sched.py, agent/driver.py, --rt-priority)."""

from __future__ import annotations

import gc
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from agent.driver import drive
from agent.phase import Phase
from transport import sched
REPO = Path(__file__).resolve().parents[2]


def policies() -> set[int]:
    return {os.sched_getscheduler(int(tid)) for tid in os.listdir("/proc/self/task")}


@pytest.mark.parametrize("bad", [0, 100, -3])
def test_priority_out_of_range_names_the_flag(bad):
    with pytest.raises(ValueError, match=r"--rt-priority: expected an integer 1\.\.99"):
        sched.check(bad)


def test_refused_without_the_privilege_says_what_is_needed():
    # a process with no CAP_SYS_NICE and RLIMIT_RTPRIO 0 (an ordinary user) is refused; the
    # module is imported before the uid drops (a clone in a private folder, as mktemp -d makes,
    # is not readable by that user)
    code = ("import os, resource, sys; sys.path.insert(0, '.')\n"
            "from transport import sched\n"
            "resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))\n"
            "os.getuid() == 0 and os.setuid(65534)\n"
            "try:\n    sched.check(10)\nexcept ValueError as e:\n    print(e)\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                         timeout=60)
    assert "--rt-priority: SCHED_FIFO at priority 10 refused" in out.stdout, out
    assert "CAP_SYS_NICE" in out.stdout


def test_check_leaves_the_thread_as_it_was():
    before = os.sched_getscheduler(0)
    sched.check(5)
    assert os.sched_getscheduler(0) == before


def _named(name: str, ready: threading.Event, stop: threading.Event) -> None:
    with open(f"/proc/self/task/{threading.get_native_id()}/comm", "w") as f:
        f.write(name)  # as Zenoh names its runtimes' threads
    ready.set()
    stop.wait()


def _helpers(*names: str) -> tuple[list[threading.Thread], threading.Event]:
    stop, threads = threading.Event(), []
    for name in names:
        ready = threading.Event()
        t = threading.Thread(target=_named, args=(name, ready, stop))
        t.start()
        ready.wait()
        threads.append(t)
    return threads, stop


def test_the_other_threads_switch_and_back():
    (helper,), stop = _helpers("app-0")
    try:
        assert sched.others(3) >= 1
        assert os.sched_getscheduler(helper.native_id) == os.SCHED_FIFO
        assert os.sched_getparam(helper.native_id).sched_priority == 3
        assert os.sched_getscheduler(0) == os.SCHED_OTHER  # the calling thread computes
        sched.ordinary()
        assert policies() == {os.SCHED_OTHER}
    finally:
        sched.ordinary()
        stop.set()
        helper.join()


def test_only_zenoh_threads_switch_for_a_router():
    (zenoh_thread, python_thread), stop = _helpers("rx-1", "python")
    try:
        assert sched.zenoh_threads(4) >= 1
        assert os.sched_getscheduler(zenoh_thread.native_id) == os.SCHED_FIFO
        assert os.sched_getscheduler(python_thread.native_id) == os.SCHED_OTHER
        assert os.sched_getscheduler(0) == os.SCHED_OTHER
    finally:
        sched.ordinary()
        stop.set()
        zenoh_thread.join()
        python_thread.join()


def test_the_calling_thread_switches_and_back():
    try:
        sched.this_thread(2)
        assert os.sched_getscheduler(0) == os.SCHED_FIFO
        assert os.sched_getparam(0).sched_priority == 2
        sched.this_thread(0)
        assert os.sched_getscheduler(0) == os.SCHED_OTHER
    finally:
        sched.ordinary()


@pytest.mark.parametrize("given,sender", [(1, 1), (2, 1), (10, 9), (99, 98)])
def test_the_sender_runs_just_below_the_path(given, sender):
    assert sched.sender_priority(given) == sender


class Clk:
    def __init__(self) -> None:
        self.t = 0.0

    def monotonic(self) -> float:
        return self.t


class Boundaries:
    """A runtime of three boundaries that notes the calling thread's policy at each, and that
    of a thread named as Zenoh's; the driver's real-time loop takes them at once (the clock
    stands still). The second boundary is an own event made ahead: its record is sent there
    (``after_send``)."""

    def __init__(self, path_thread: int) -> None:
        self.phase, self.clk, self.seen, self.said = Phase.RUNNING, Clk(), [], []
        self.s, self.path_thread, self.path_seen = 0, path_thread, []
        self.after_send = lambda: None

    def begin(self) -> None:
        pass

    def say(self, line: str) -> None:
        self.said.append(line)

    def next_deadline(self) -> float | None:
        return None if self.phase is Phase.STOPPED else self.clk.t

    next_wake = next_deadline

    def event_made(self) -> bool:
        return self.s == 1

    def catch_up(self, at: float = 0.0, mono: float | None = None) -> bool:
        return False  # no boundary is ever let pass here

    def take(self, item) -> None:
        pass

    def on_time(self, now: float) -> None:
        self.seen.append((os.sched_getscheduler(0), os.sched_getparam(0).sched_priority))
        self.path_seen.append(os.sched_getscheduler(self.path_thread))
        if self.phase is Phase.RUNNING:
            self.s += 1
            if self.s == 2:
                self.after_send()  # the event's record handed over
            if self.s == 3:
                self.phase = Phase.FINISHING
        else:
            self.phase = Phase.STOPPED


@pytest.mark.parametrize("priority", [0, 7])
def test_the_record_path_alone_runs_under_fifo(priority):
    from agent.inbound import Inbound

    (helper,), stop = _helpers("tx-0")
    rt = Boundaries(helper.native_id)
    try:
        drive(rt, Inbound(), priority)
    finally:
        gc.unfreeze()  # the driver froze the heap at its start, as in an agent
        sched.ordinary()
        stop.set()
        helper.join()
    other = (os.SCHED_OTHER, 0)
    if priority:
        # the sender just below the path, from the wake before its event to the send
        assert rt.seen == [other, (os.SCHED_FIFO, 6), other, other]
        assert rt.path_seen == [os.SCHED_FIFO] * 3 + [os.SCHED_OTHER]  # the summary's: ordinary
        assert len(rt.said) == 1 and "at priority 7, the sender at 6" in rt.said[0], rt.said
    else:
        assert rt.seen == [other] * 4 and rt.path_seen == [os.SCHED_OTHER] * 4 and rt.said == []


@pytest.mark.parametrize("flags,priority,coalesce", [([], 0, True), (["--rt-priority", "9"], 9, True),
                                                     (["--every-step"], 0, False)])
def test_the_agent_flags_reach_its_options(flags, priority, coalesce):
    from agent.args import options

    _, _, opts = options([str(REPO / "scenarios" / "paper.toml"), "--id", "2", "--run", "r1",
                          "-e", "tcp/127.0.0.1:7447", *flags])
    assert (opts.rt_priority, opts.coalesce) == (priority, coalesce)


def test_rt_priority_zero_is_refused_by_its_flag():
    from agent.args import options

    with pytest.raises(SystemExit) as exc:
        options([str(REPO / "scenarios" / "paper.toml"), "--id", "2", "--run", "r1",
                 "-e", "tcp/127.0.0.1:7447", "--rt-priority", "0"])
    assert exc.value.code == 2
