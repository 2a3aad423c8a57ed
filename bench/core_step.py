"""Cost of one agent-core step (advance + control), median microseconds, n = 2.

Usage: python bench/core_step.py [--steps 2000] [--sizes 6,20,50,100,200]
                                 [--rules predictor,zero-input] [--one-piece]
Random directed graphs with a spanning tree (about 3 in-neighbours per agent),
the paper's oscillator, K from the gain design, predictor rule. The step cost
of one agent is what a real-time agent pays per boundary. ``--rules`` takes any rule
``--rule`` does (a user's own: docs/rules.md); ``--one-piece`` times ``AgentCore.step``, the
boundary an agent takes (its quiet steps planned ahead), instead of advance() + control().
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # devkit/ is the repo's, not installed
from devkit.graphs import random_digraph  # noqa: E402
from protocol.core import AgentCore  # noqa: E402
from protocol.model import Model  # noqa: E402
from protocol.reference import run_handshake  # noqa: E402
from protocol.scenario import from_mapping  # noqa: E402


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


def measure(N: int, rule: str, steps: int, one_piece: bool = False
            ) -> tuple[float, float, int, float]:
    model = Model(scenario(N, "predictor").with_rule(rule))
    thetas, _ = run_handshake(model)
    cores = [AgentCore(model, i + 1) for i in range(N)]
    recs = [c.initial_record(t if model.has_theta else None) for c, t in zip(cores, thetas)]
    busiest = max(range(N), key=lambda i: len(cores[i].in_nb))
    core = cores[busiest]
    for r in recs:
        core.receive_initial(r)
    core.begin()
    times = np.empty(steps)
    cpu = time.process_time()
    for s in range(steps):
        t0 = time.perf_counter()
        if one_piece:
            core.step()
        else:
            core.advance()
            core.control()
        times[s] = time.perf_counter() - t0
    # CPU per step too: a plan's steps are computed at one of them (--one-piece), which the
    # median hides, and CPU time leaves out the other processes of a loaded machine
    cpu = time.process_time() - cpu
    return (float(np.median(times) * 1e6), float(np.percentile(times, 99) * 1e6), len(core.in_nb),
            cpu / steps * 1e6)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--sizes", default="6,20,50,100,200")
    ap.add_argument("--rules", default="predictor,zero-input",
                    help="comma-separated rules; semicolon-separated when one has (key=value,...)")
    ap.add_argument("--one-piece", action="store_true", help="time AgentCore.step (the agent's)")
    args = ap.parse_args()
    print(f"{'N':>4} {'rule':>14} {'in-nbrs':>7} {'median us':>10} {'p99 us':>8} {'vs N=6':>7} "
          f"{'cpu us':>8}")
    for rule in args.rules.split(";" if ";" in args.rules else ","):
        base = None
        for N in (int(v) for v in args.sizes.split(",")):
            med, p99, k, cpu = measure(N, rule, args.steps, args.one_piece)
            base = base or med
            print(f"{N:>4} {rule:>14} {k:>7} {med:>10.1f} {p99:>8.1f} {med / base:>7.2f} {cpu:>8.1f}")


if __name__ == "__main__":
    main()
