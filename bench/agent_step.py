"""The pure Python cost of one agent-step: the runtime on the in-memory bus and a fake clock.

Usage: python bench/agent_step.py [--sizes 6,20] [--load quiet,events] [--T 4] [--rule predictor]
                                  [--repeat 3] [--against COMMIT] [--cold]

Runs every agent of the scenario through its real-time phase with devkit/memnet.py (no Zenoh,
no sleep) and prints, per N and load, the CPU time per agent-step of the whole runtime
(boundary, records taken, publishing, telemetry, log) beside the reference simulator's (the
cores' ``advance`` + ``control`` and its bus): what the runtime costs around the maths.
``--load``: ``quiet`` is the paper for 6 and a random digraph with ``c1 = 0.6`` otherwise (few
or no events after t = 0); ``events`` the random digraph of bench/loads.py whose reference has
about 1.5 events per agent per second (what bench/scale.py's ``events`` load runs; for 6 the
paper, which has its own events). Minimum of ``--repeat`` runs (the machine is shared).

``--cold``: what a step costs as a real agent meets it, after a sleep (caches and TLB cold on
wake-up): agent 1's boundaries are each taken 10 ms after a sleep and timed on the wall clock
(perf_counter); median and p90 per N over its steps without an event, and over every step.
``--against COMMIT`` runs the same measurement on that commit's code (``git archive`` into a
temporary folder), each run in a subprocess of its own, alternating with this tree's (A B A B),
and prints both side by side.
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
from protocol.scenario import load as load_file  # noqa: E402
from bench.loads import with_events  # noqa: E402
from protocol.threads import one_blas_thread  # noqa: E402


def scenario(N: int, T: float, rule: str, load: str, folder: Path):
    if N == 6:
        sc = load_file(REPO / "scenarios" / "paper.toml")
    elif load == "events":
        sc = with_events(N, T).scenario
    else:
        path = folder / f"random{N}.toml"
        path.write_text(random_scenario_text(N, T, seed=1))
        sc = load_file(path)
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


def child(a) -> None:
    """One measurement per N and load of the code at REPO, one JSON line each."""
    with tempfile.TemporaryDirectory() as tmp, one_blas_thread():
        for N in (int(v) for v in a.sizes.split(",")):
            for load in a.load.split(","):
                sc = scenario(N, a.T, a.rule, load, Path(tmp))
                if a.cold:
                    r = cold_us(sc)
                else:
                    r = {"runtime": runtime_us(sc), "reference": core_us(sc)}
                print(json.dumps({"N": N, "load": load, **r}), flush=True)


def _codes(tmp: str, against: str | None) -> dict[str, Path]:
    codes = {"this tree": HERE.parents[1]}
    if against:
        old = Path(tmp) / "against"
        old.mkdir()
        tar = subprocess.run(["git", "-C", str(HERE.parents[1]), "archive", against],
                             check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(old)], input=tar, check=True)
        codes = {against: old, **codes}
    return codes


def measure(a) -> dict[tuple[str, int, str], dict]:
    """Each code in turn (A B A B), ``--repeat`` times, each run a subprocess: per (code, N,
    load) the run with the least runtime cost (median with ``--cold``)."""
    best: dict[tuple[str, int, str], dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        codes = _codes(tmp, a.against)
        for _ in range(a.repeat):
            for name, code in codes.items():
                argv = [sys.executable, str(HERE), "--child", "--sizes", a.sizes, "--load", a.load,
                        "--T", str(a.T), "--rule", a.rule] + (["--cold"] if a.cold else [])
                out = subprocess.run(argv, check=True, text=True, capture_output=True,
                                     env={**os.environ, "AGENT_STEP_CODE": str(code)})
                for line in out.stdout.splitlines():
                    r = json.loads(line)
                    key, cost = (name, r["N"], r["load"]), _cost(r)
                    if key not in best or cost < _cost(best[key]):
                        best[key] = r
    return best


def _cost(r: dict) -> float:
    return r["quiet"][0] if "quiet" in r else r["runtime"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="6,20")
    ap.add_argument("--load", default="quiet,events", help="quiet, events or both")
    ap.add_argument("--T", type=float, default=4.0)
    ap.add_argument("--rule", default="predictor")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cold", action="store_true", help="boundaries after a sleep, wall time")
    ap.add_argument("--against", help="also this commit's code, side by side")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if set(a.load.split(",")) - {"quiet", "events"}:
        ap.error(f"--load: expected quiet, events or quiet,events, found {a.load!r}")
    if a.child:
        child(a)
        return
    best = measure(a)
    order = sorted(best.items(), key=lambda kv: (kv[0][1], kv[0][2], kv[0][0] != a.against))
    if a.cold:
        print("agent 1's boundary 10 ms after a sleep, wall us (median / p90; best of "
              f"{a.repeat} runs by median), rule {a.rule}")
        print("| N | load | code | steps without an own event | every step |\n|---|---|---|---|---|")
        for (name, N, load), r in order:
            (q, e), (nq, ne) = (r["quiet"], r["all"]), r["steps"]
            print(f"| {N} | {load} | {name} | {q[0]:.1f} / {q[1]:.1f} ({nq}) "
                  f"| {e[0]:.1f} / {e[1]:.1f} ({ne}) |")
        return
    print(f"CPU us per agent-step, least of {a.repeat} runs, rule {a.rule}")
    print("| N | load | code | runtime | reference | ratio |\n|---|---|---|---|---|---|")
    for (name, N, load), r in order:
        print(f"| {N} | {load} | {name} | {r['runtime']:.1f} | {r['reference']:.1f} "
              f"| {r['runtime'] / r['reference']:.2f} |")


if __name__ == "__main__":
    main()
