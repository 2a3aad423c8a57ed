"""Every rule on the disturbed scenario: events and final consensus error, several seeds.

Usage: python bench/rules_disturbed.py [--seeds 0,1,2,3,4]
Reference simulator, sigma = 0.01, c0 = 0.005 and 0.02 (the floor of DESIGN.md
section 5); prints a Markdown table (mean over seeds, min-max in brackets).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from protocol.reference import simulate
from protocol.scenario import RULES, load

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", default="0,1,2,3,4")
    a = ap.parse_args()
    seeds = [int(s) for s in a.seeds.split(",")]
    base = load(REPO / "scenarios" / "disturbed.toml")
    print(f"disturbed scenario, sigma = {base.run.sigma}, T = {base.run.T} s, seeds {seeds}\n")
    print("| rule | c0 | events (mean, min-max) | final consensus error (mean, min-max) |")
    print("|---|---|---|---|")
    for c0 in (0.005, 0.02):
        for rule in RULES:
            ev, err = [], []
            for seed in seeds:
                s, _ = simulate(base.with_rule(rule).replace(trigger={"c0": c0}, run={"seed": seed}))
                ev.append(s["events_total"])
                err.append(s["consensus_error_final"])
            print(f"| {rule} | {c0} | {np.mean(ev):.0f} ({min(ev)}-{max(ev)}) | "
                  f"{np.mean(err):.2e} ({min(err):.1e}-{max(err):.1e}) |")


if __name__ == "__main__":
    main()
