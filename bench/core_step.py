"""Cost of one agent-core step (advance + control), median microseconds, n = 2.

Usage: python bench/core_step.py [--steps 2000] [--sizes 6,20,50,100,200]
Random directed graphs with a spanning tree (about 3 in-neighbours per agent),
the paper's oscillator, K from the gain design, predictor rule. The step cost
of one agent is what a real-time agent pays per boundary.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from protocol.core import AgentCore
from devkit.graphs import random_digraph
from protocol.model import Model
from protocol.reference import run_handshake
from protocol.scenario import from_mapping


def scenario(N: int, rule: str, seed: int = 0):
    rng = np.random.default_rng(seed)
    adj = random_digraph(N, rng)
    lap = np.diag(adj.sum(1)) - adj
    return from_mapping({
        "system": {"A": [[0.0, 1.0], [-1.0, 0.0]], "B": [[1.0], [1.0]]},
        "graph": {"laplacian": lap.tolist()},
        "agents": {"x0": rng.uniform(-1, 1, (N, 2)).tolist()},
        "trigger": {"rule": rule, "c1": 0.6, "alpha": 0.01},
        "run": {"h": 0.01, "T": 1000.0},
    })


def measure(N: int, rule: str, steps: int) -> tuple[float, float, int]:
    model = Model(scenario(N, rule))
    thetas, _ = run_handshake(model)
    cores = [AgentCore(model, i + 1) for i in range(N)]
    recs = [c.initial_record(t if model.has_theta else None) for c, t in zip(cores, thetas)]
    busiest = max(range(N), key=lambda i: len(cores[i].in_nb))
    core = cores[busiest]
    for r in recs:
        core.receive_initial(r)
    core.begin()
    times = np.empty(steps)
    for s in range(steps):
        t0 = time.perf_counter()
        core.advance()
        core.control()
        times[s] = time.perf_counter() - t0
    return float(np.median(times) * 1e6), float(np.percentile(times, 99) * 1e6), len(core.in_nb)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--sizes", default="6,20,50,100,200")
    args = ap.parse_args()
    print(f"{'N':>4} {'rule':>14} {'in-nbrs':>7} {'median us':>10} {'p99 us':>8} {'vs N=6':>7}")
    for rule in ("predictor", "zero-input"):
        base = None
        for N in (int(v) for v in args.sizes.split(",")):
            med, p99, k = measure(N, rule, args.steps)
            base = base or med
            print(f"{N:>4} {rule:>14} {k:>7} {med:>10.1f} {p99:>8.1f} {med / base:>7.2f}")


if __name__ == "__main__":
    main()
