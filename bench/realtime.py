"""Largest time scale with zero overruns and zero late records, N = 6, 20, 50.

Usage: python bench/realtime.py [--T 4] [--sizes 6,20,50] [--scales 0.5,1,2,4,8,16]

For each size, ``etcnet run`` (real agent processes, embedded router) at
increasing scales until a run shows an overrun or a late record; the largest
clean scale is printed. N = 6 is the paper's example; 20 and 50 are random
directed graphs with a spanning tree (about 3 in-neighbours each), the paper's
oscillator, K designed, predictor rule with relay initialisation.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Callable, TypeVar

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # devkit/ is the repo's, not installed
from devkit.graphs import random_scenario_text  # noqa: E402
# CPU from /proc, for every bench that reads it
TICKS = os.sysconf("SC_CLK_TCK")
T_ = TypeVar("T_")


def cpu_seconds(pid: int, thread: bool = False) -> float:
    """utime + stime of the process (or of its main thread only)."""
    path = f"/proc/{pid}/task/{pid}/stat" if thread else f"/proc/{pid}/stat"
    fields = Path(path).read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


def run_ns(pid: int) -> int:
    """Nanoseconds every thread of ``pid`` has run (the scheduler's own account).

    Plain ``os`` calls, not pathlib: the benches read this in the middle of the runs they
    measure, and at 100 agents (about 2,300 threads) pathlib's reads took 100 ms of CPU.
    """
    total, base = 0, f"/proc/{pid}/task/"
    for tid in os.listdir(base):
        try:
            fd = os.open(f"{base}{tid}/schedstat", os.O_RDONLY)
        except (FileNotFoundError, ProcessLookupError):
            continue  # a thread that ended between the listing and the read
        try:
            total += int(os.read(fd, 128).split(maxsplit=1)[0])
        except (ProcessLookupError, IndexError):
            continue  # ended between the open and the read
        finally:
            os.close(fd)
    return total


def run_ns_or_0(pid: int) -> int:
    """:func:`run_ns`, 0 for a process that is gone."""
    try:
        return run_ns(pid)
    except (FileNotFoundError, ProcessLookupError):
        return 0


def _idle_priority() -> None:
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except OSError:
        pass  # not offered here: read at the normal priority


def when_idle(fn: Callable[[], T_]) -> T_:
    """``fn()`` in a thread of its own under ``SCHED_IDLE``, its result or its exception.

    A bench's reads of /proc in the middle of a run must not take a core from the run: under
    ``SCHED_IDLE`` they get the CPU the run leaves idle (about half of it at 100 agents). The
    policy is the new thread's alone, so nothing the bench launches inherits it, and this
    thread never has to come back from it (unprivileged, it could not).
    """
    with ThreadPoolExecutor(1, thread_name_prefix="idle-reader", initializer=_idle_priority) as pool:
        return pool.submit(fn).result()


def random_scenario(N: int, T: float, seed: int = 1) -> str:
    return random_scenario_text(N, T, seed)


def paper(T: float) -> str:
    return (REPO / "scenarios" / "paper.toml").read_text().replace("T = 20.0", f"T = {T}")


def run_once(text: str, scale: float, tmp: Path) -> dict:
    sc = tmp / f"s{time.monotonic_ns()}.toml"
    sc.write_text(text)
    out = tmp / f"run{time.monotonic_ns()}"
    t0 = time.monotonic()
    res = subprocess.run([sys.executable, "-m", "supervisor", "run", str(sc), "--scale", str(scale),
                          "--out", str(out)], capture_output=True, text=True)
    if res.returncode != 0:
        return {"ok": False, "error": res.stderr.strip().splitlines()[-1:], "wall": time.monotonic() - t0}
    s = json.loads((out / "summary.json").read_text())
    over, late = sum(s["overruns"]), sum(s["late_records"])
    return {"ok": over == 0 and late == 0, "overruns": over, "late": late,
            "max_lag_ms": 1e3 * max(s["max_lag_s"]), "equal": s.get("events_equal_reference"),
            "wall": time.monotonic() - t0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--T", type=float, default=4.0)
    ap.add_argument("--sizes", default="6,20,50")
    ap.add_argument("--scales", default="0.5,1,2,4,8,16")
    a = ap.parse_args()
    scales = [float(s) for s in a.scales.split(",")]
    print(f"{'N':>4} {'scale':>6} {'overruns':>9} {'late':>5} {'max lag ms':>10} {'=ref':>5} {'wall s':>7}")
    best = {}
    with tempfile.TemporaryDirectory() as tmp:
        for N in (int(n) for n in a.sizes.split(",")):
            text = paper(a.T) if N == 6 else random_scenario(N, a.T)
            best[N] = None
            for scale in scales:
                r = run_once(text, scale, Path(tmp))
                if "error" in r:
                    print(f"{N:>4} {scale:>6g} failed: {r['error']}")
                    break
                print(f"{N:>4} {scale:>6g} {r['overruns']:>9} {r['late']:>5} {r['max_lag_ms']:>10.2f} "
                      f"{str(r['equal']):>5} {r['wall']:>7.1f}", flush=True)
                if not r["ok"]:
                    break
                best[N] = scale
    for N, s in best.items():
        print(f"N = {N}: largest clean scale {s if s is not None else '< ' + str(scales[0])}")


if __name__ == "__main__":
    main()
