"""The pure Python cost of one agent-step: the runtime on the in-memory bus and a fake clock.

Usage: python bench/agent_step.py [--sizes 6,20] [--T 4] [--rule predictor] [--repeat 3]

Runs every agent of the scenario (the paper's for 6, a random digraph otherwise) through its
real-time phase with agent/memory.py (no Zenoh, no sleep) and prints, per N, the CPU time per
agent-step of the whole runtime (boundary, records taken, publishing, telemetry, log) beside
the core's step alone (``advance`` + ``control``, as bench/core_step.py measures it): what the
runtime costs around the maths. Minimum of ``--repeat`` runs (the machine is shared).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from agent.memory import MemoryNet  # noqa: E402
from agent.phase import Phase  # noqa: E402
from protocol.bodies import Handshake, Start  # noqa: E402
from protocol.fingerprint import fingerprint  # noqa: E402
from protocol.generate import random_scenario_text  # noqa: E402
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


def core_us(sc) -> float:
    """CPU us per agent-step of the reference (the cores' advance and control, the bus)."""
    began = time.process_time()
    Reference(sc).run()
    return (time.process_time() - began) / (sc.N * sc.run.steps) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="6,20")
    ap.add_argument("--T", type=float, default=4.0)
    ap.add_argument("--rule", default="predictor")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    print(f"| N | runtime us/agent-step | reference us/agent-step | ratio |\n|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp, one_blas_thread():
        for N in (int(v) for v in a.sizes.split(",")):
            sc = scenario(N, a.T, a.rule, Path(tmp))
            rt = min(runtime_us(sc) for _ in range(a.repeat))
            ref = min(core_us(sc) for _ in range(a.repeat))
            print(f"| {N} | {rt:.1f} | {ref:.1f} | {rt / ref:.2f} |", flush=True)


if __name__ == "__main__":
    main()
