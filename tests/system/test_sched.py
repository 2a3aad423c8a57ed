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


def test_every_thread_switches_and_back():
    stop = threading.Event()
    helper = threading.Thread(target=stop.wait)
    helper.start()
    try:
        sched.realtime(3)
        assert policies() == {os.SCHED_FIFO}
        assert os.sched_getparam(helper.native_id).sched_priority == 3
        sched.ordinary()
        assert policies() == {os.SCHED_OTHER}
    finally:
        sched.ordinary()
        stop.set()
        helper.join()


class Clk:
    def __init__(self) -> None:
        self.t = 0.0

    def monotonic(self) -> float:
        return self.t


class Boundaries:
    """A runtime of three boundaries that notes the calling thread's policy at each; the
    driver's real-time loop sleeps to each deadline (1 ms apart) and takes them."""

    def __init__(self) -> None:
        self.phase, self.clk, self.seen, self.said = Phase.RUNNING, Clk(), [], []
        self.s = 0

    def begin(self) -> None:
        pass

    def say(self, line: str) -> None:
        self.said.append(line)

    def next_deadline(self) -> float | None:
        return None if self.phase is Phase.STOPPED else self.clk.t

    next_wake = next_deadline

    def catch_up(self, at: float = 0.0, mono: float | None = None) -> bool:
        return False  # no boundary is ever let pass here

    def take(self, item) -> None:
        pass

    def on_time(self, now: float) -> None:
        if self.phase is Phase.RUNNING:
            self.seen.append(os.sched_getscheduler(0))
            self.s += 1
            if self.s == 3:
                self.phase = Phase.FINISHING
        else:
            self.seen.append(os.sched_getscheduler(0))
            self.phase = Phase.STOPPED


@pytest.mark.parametrize("priority", [0, 7])
def test_the_real_time_phase_alone_runs_under_fifo(priority):
    from agent.inbound import Inbound

    rt = Boundaries()
    try:
        drive(rt, Inbound(), priority)
    finally:
        gc.unfreeze()  # the driver froze the heap at its start, as in an agent
    want = os.SCHED_FIFO if priority else os.SCHED_OTHER
    assert rt.seen == [want, want, want, os.SCHED_OTHER]  # the summary's boundary: ordinary
    assert policies() == {os.SCHED_OTHER}
    assert rt.said == ([f"real-time phase under SCHED_FIFO at priority {priority}"] if priority else [])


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
