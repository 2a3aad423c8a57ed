"""The pure Python cost of one agent-step: the runtime on the in-memory bus and a fake clock.

Usage: python bench/agent_step.py [--sizes 6,20] [--T 4] [--rule predictor] [--repeat 3]
       python bench/agent_step.py --cold [--against COMMIT] [--sizes 6,20] [--T 4] [--repeat 3]

Runs every agent of the scenario (the paper's for 6, a random digraph otherwise) through its
real-time phase with devkit/memnet.py (no Zenoh, no sleep) and prints, per N, the CPU time per
agent-step of the whole runtime (boundary, records taken, publishing, telemetry, log) beside
the core's step alone (``advance`` + ``control``, as bench/core_step.py measures it): what the
runtime costs around the maths. Minimum of ``--repeat`` runs (the machine is shared).

``--cold``: what a step costs as a real agent meets it, after a sleep (caches and TLB cold on
wake-up): agent 1's boundaries are each taken 10 ms after a sleep and timed on the wall clock
(perf_counter); median and p90 per N over its steps without an event, and over every step.
``--against COMMIT`` runs the same measurement on that commit's code (``git archive`` into a
temporary folder, in a subprocess, alternating with this tree's) and prints both side by side.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve()
# the code measured: this tree, or the commit --against exported (set by the parent process)
REPO = Path(os.environ.get("AGENT_STEP_CODE", HERE.parents[1]))
sys.path.insert(0, str(REPO))
from devkit.memnet import MemoryNet  # noqa: E402
from agent.phase import Phase  # noqa: E402
from protocol.wire.bodies import Handshake, Start  # noqa: E402
from protocol.fingerprint import fingerprint  # noqa: E402
from devkit.graphs import random_scenario_text  # noqa: E402
from protocol.reference import Reference  # noqa: E402
from protocol.scenario import load  # noqa: E402
from protocol.threads import one_blas_thread  # noqa: E402


def scenario(N: int, T: float, rule: str, folder: Path):
    if N == 6:
        sc = load(REPO / "scenarios" / "paper.toml")
    else:
        path = folder / f"random{N}.toml"
        path.write_text(random_scenario_text(N, T, seed=1))
        sc = load(path)
    return sc.replace(run={"T": T}).with_rule(rule)


def runtime_us(sc) -> float:
    """CPU us per agent-step of the runtimes' real-time phase: inside their ``on_time`` and
    ``take`` only (the discrete-event loop around them is the test harness, not the agent)."""
    net = MemoryNet(sc, "bench", stop_grace=0.0)
    net.control(Handshake(fingerprint(sc)))
    net.run(net.when(lambda rt: rt.phase is Phase.READY))
    net.control(Start(net.clock.time() + 0.1, 1.0))
    net.run(net.when(lambda rt: rt.phase is Phase.RUNNING))
    spent = [0.0]
    for rt in net.runtimes.values():
        for name in ("on_time", "take"):
            setattr(rt, name, _timed(getattr(rt, name), spent))
    net.run(net.when(lambda rt: rt.phase is not Phase.RUNNING))
    return spent[0] / (sc.N * sc.run.steps) * 1e6


def _timed(method, spent: list[float]):
    def timed(arg):
        began = time.thread_time()
        method(arg)
        spent[0] += time.thread_time() - began
    return timed


def cold_us(sc, sleep: float = 0.01) -> dict:
    """Wall us of agent 1's boundaries, each taken ``sleep`` s after a sleep: median and p90
    over the steps without an own event, and over all steps."""
    net = MemoryNet(sc, "bench", stop_grace=0.0)
    net.control(Handshake(fingerprint(sc)))
    net.run(net.when(lambda rt: rt.phase is Phase.READY))
    net.control(Start(net.clock.time() + 0.1, 1.0))
    net.run(net.when(lambda rt: rt.phase is Phase.RUNNING))
    rt, quiet, every = net.runtimes[1], [], []
    on_time = rt.on_time

    def timed(now):
        if rt.phase is not Phase.RUNNING:
            on_time(now)
            return
        events = rt.core.counters.events
        time.sleep(sleep)
        began = time.perf_counter()
        on_time(now)
        spent = (time.perf_counter() - began) * 1e6
        every.append(spent)
        if rt.core.counters.events == events:
            quiet.append(spent)
    rt.on_time = timed
    net.run(net.when(lambda rt: rt.phase is not Phase.RUNNING))
    return {"quiet": _median_p90(quiet), "all": _median_p90(every), "steps": [len(quiet), len(every)]}


def _median_p90(values: list[float]) -> tuple[float, float]:
    v = sorted(values)
    return v[len(v) // 2], v[int(len(v) * 0.9)]


def core_us(sc) -> float:
    """CPU us per agent-step of the reference (the cores' advance and control, the bus)."""
    began = time.process_time()
    Reference(sc).run()
    return (time.process_time() - began) / (sc.N * sc.run.steps) * 1e6


def cold_child(a) -> None:
    """One cold measurement per N of the code at REPO, one JSON line each."""
    with tempfile.TemporaryDirectory() as tmp, one_blas_thread():
        for N in (int(v) for v in a.sizes.split(",")):
            sc = scenario(N, a.T, a.rule, Path(tmp))
            print(json.dumps({"N": N, **cold_us(sc)}), flush=True)


def cold_main(a) -> None:
    """This tree (and ``--against``'s commit) alternately, ``--repeat`` times: the run with the
    least median per N and code (the machine is shared)."""
    codes = {"this tree": HERE.parents[1]}
    with tempfile.TemporaryDirectory() as tmp:
        if a.against:
            old = Path(tmp) / "against"
            old.mkdir()
            tar = subprocess.run(["git", "-C", str(HERE.parents[1]), "archive", a.against],
                                 check=True, capture_output=True).stdout
            subprocess.run(["tar", "-x", "-C", str(old)], input=tar, check=True)
            codes = {a.against: old, **codes}
        best: dict[tuple[str, int], dict] = {}
        for _ in range(a.repeat):
            for name, code in codes.items():
                out = subprocess.run([sys.executable, str(HERE), "--cold-child", "--sizes", a.sizes,
                                      "--T", str(a.T), "--rule", a.rule], check=True, text=True,
                                     capture_output=True, env={**os.environ, "AGENT_STEP_CODE": str(code)})
                for line in out.stdout.splitlines():
                    r = json.loads(line)
                    key = (name, r["N"])
                    if key not in best or r["quiet"][0] < best[key]["quiet"][0]:
                        best[key] = r
    print("agent 1's boundary 10 ms after a sleep, wall us (median / p90; best of "
          f"{a.repeat} runs by median), rule {a.rule}")
    print("| N | code | steps without an own event | every step |\n|---|---|---|---|")
    for (name, N), r in sorted(best.items(), key=lambda kv: (kv[0][1], kv[0][0] != a.against)):
        (q, e), (nq, ne) = (r["quiet"], r["all"]), r["steps"]
        print(f"| {N} | {name} | {q[0]:.1f} / {q[1]:.1f} ({nq}) | {e[0]:.1f} / {e[1]:.1f} ({ne}) |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="6,20")
    ap.add_argument("--T", type=float, default=4.0)
    ap.add_argument("--rule", default="predictor")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cold", action="store_true", help="boundaries after a sleep, wall time")
    ap.add_argument("--against", help="with --cold: also this commit's code, side by side")
    ap.add_argument("--cold-child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.cold_child:
        cold_child(a)
        return
    if a.cold:
        cold_main(a)
        return
    print("| N | runtime us/agent-step | reference us/agent-step | ratio |\n|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp, one_blas_thread():
        for N in (int(v) for v in a.sizes.split(",")):
            sc = scenario(N, a.T, a.rule, Path(tmp))
            rt = min(runtime_us(sc) for _ in range(a.repeat))
            ref = min(core_us(sc) for _ in range(a.repeat))
            print(f"| {N} | {rt:.1f} | {ref:.1f} | {rt / ref:.2f} |", flush=True)


if __name__ == "__main__":
    main()
