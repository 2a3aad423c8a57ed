"""CPU of agents waiting for a supervisor that has not come: 20 clients of an ``etcnet router``.

Each agent holds an open session, its subscribers and its token, and blocks on its inbound
queue (agent/inbound.py). CPU time per agent is read at the start and the end of a 5 s window,
once every agent waits for the supervisor (its claimant token is seen): from /proc/<pid>/stat (utime +
stime, in clock ticks of 10 ms: one tick over 5 s is already 0.2 %, so a process is charged a
whole tick whenever it happens to run at one) and from /proc/<pid>/task/*/schedstat (the
scheduler's run time of every thread, in nanoseconds: the precise figure). Target: at most
0.2 % of a core each.

    .venv/bin/python bench/waiting.py [--agents 20] [--window 5]
"""

from __future__ import annotations

import argparse
import queue
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import zenoh

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.realtime import TICKS, cpu_seconds, random_scenario, run_ns  # noqa: E402
from devkit.processes import stop  # noqa: E402
from protocol.wire import keys  # noqa: E402
from transport.config import free_port, make_config  # noqa: E402
from transport.samples import liveliness  # noqa: E402


def joined(endpoint: str, run: str, n: int, timeout: float = 120.0) -> None:
    """Return once ``n`` agents wait for the supervisor of ``run``: each holds its claimant
    token until one comes (agent/ids.py), seen here as it is declared."""
    seen: queue.SimpleQueue = queue.SimpleQueue()
    with zenoh.open(make_config("client", [endpoint], [], None, [])) as s:
        sub = s.liveliness().declare_subscriber(keys.all_claimants(run),
                                                lambda smp: seen.put(liveliness(smp)), history=True)
        try:
            tokens: set[str] = set()
            deadline = time.monotonic() + timeout
            while len(tokens) < n:
                try:
                    key, put = seen.get(timeout=max(0.0, deadline - time.monotonic()))
                except queue.Empty:
                    raise SystemExit(f"{len(tokens)} of {n} agents waiting within {timeout:g} s")
                (tokens.add if put else tokens.discard)(key)
        finally:
            sub.undeclare()  # a callback subscriber left declared hangs the session's close


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--agents", type=int, default=20)
    ap.add_argument("--window", type=float, default=5.0)
    a = ap.parse_args()
    port, run = free_port(), "waiting1"
    endpoint = f"tcp/127.0.0.1:{port}"
    with tempfile.TemporaryDirectory() as tmp:
        sc = Path(tmp) / "s.toml"
        sc.write_text(random_scenario(a.agents, 4.0))
        procs = [subprocess.Popen([sys.executable, "-m", "supervisor", "router", "-l", endpoint],
                                  cwd=REPO, stdout=subprocess.DEVNULL)]
        try:
            procs += [subprocess.Popen([sys.executable, "-m", "agent", str(sc), "--id", str(i),
                                        "--run", run, "-e", endpoint], cwd=REPO,
                                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                      for i in range(1, a.agents + 1)]
            joined(endpoint, run, a.agents)
            time.sleep(1.0)  # let the joins' own work settle before the window
            agents = procs[1:]
            before = {p.pid: (cpu_seconds(p.pid), cpu_seconds(p.pid, True)) for p in agents}
            ns0 = {p.pid: run_ns(p.pid) for p in agents}
            t0 = time.monotonic()
            time.sleep(a.window)
            wall = time.monotonic() - t0
            precise = sorted((run_ns(p.pid) - ns0[p.pid]) / 1e9 / wall * 100 for p in agents)
            for k, what in ((0, "whole process (Zenoh's threads included)"), (1, "main thread")):
                used = sorted((cpu_seconds(p.pid, k == 1) - before[p.pid][k]) / wall * 100
                              for p in agents)
                print(f"{a.agents} waiting agents over {wall:.1f} s, {what}: CPU per agent mean "
                      f"{sum(used) / len(used):.3f} %, max {used[-1]:.3f} %, min {used[0]:.3f} % "
                      f"of a core")
            print(f"{a.agents} waiting agents over {wall:.1f} s, whole process from schedstat "
                  f"(ns): CPU per agent mean {sum(precise) / len(precise):.3f} %, max "
                  f"{precise[-1]:.3f} %, min {precise[0]:.3f} % of a core")
            print(f"(clock tick {1000 / TICKS:.0f} ms: one tick over the window is "
                  f"{100 / TICKS / wall:.2f} %)")
        finally:
            stop(procs, 10.0)


if __name__ == "__main__":
    main()
