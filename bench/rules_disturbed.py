"""The rules under disturbance: ``etcnet sweep`` on the paper's example and on ring10.

Usage: python bench/rules_disturbed.py [--seeds 0-19] [--jobs N] [--out docs/sweep]
                                       [--studies paper,ring10,paper-periodic]

sigma = 0.01, 20 seeds, each rule's Pareto curve over a c0 grid wide enough to bracket
1.14x-1.5x the noise floor (the ``periodic`` run) on both scenarios; error = RMS of
``||delta(t)||`` over the second half of the run. ``paper-periodic``: the time-triggered
baseline tuned to the same error (every agent every p steps, zero-input and sampled-data
prediction) beside ``predictor-rebase``, on the paper's example. Writes ``<out>/<study>/``
(runs.csv, table.md, pareto*.png) and prints each table: docs/sweep/ and the rules under noise
in docs/performance.md.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RULES = "zero-input,predictor,predictor-zoh,predictor-rebase"
PAPER_C0 = "0.003,0.005,0.007,0.01,0.013,0.017,0.022,0.03,0.04,0.06"
# per study: the scenario, the c0 grid, the matched levels (ring10's 1.3x is the acceptance
# level) and what else to give etcnet sweep
STUDIES = {
    "paper": ("paper", PAPER_C0, "1.14,1.26,1.5", ["--rules", RULES, "--baseline", "zero-input"]),
    "ring10": ("ring10", "0.003,0.005,0.007,0.01,0.013,0.017,0.022,0.03", "1.14,1.26,1.3,1.5",
               ["--rules", RULES, "--baseline", "zero-input"]),
    # periods up to past the levels (and the instability): every step is the floor, always run
    "paper-periodic": ("paper", PAPER_C0, "1.08,1.14,1.26,1.5",
                       ["--rules", "periodic,periodic(prediction=sampled),predictor-rebase",
                        "--periods", "4,8,12,14,16,18,19,20,22,24,26,28,30,35,40",
                        "--baseline", "periodic"]),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="0-19")
    ap.add_argument("--jobs", help="worker processes (default: every core)")
    ap.add_argument("--out", default=str(REPO / "docs" / "sweep"))
    ap.add_argument("--studies", default=",".join(STUDIES), help=f"some of {list(STUDIES)}")
    a = ap.parse_args()
    for name in a.studies.split(","):
        scenario, c0, levels, extra = STUDIES[name]
        out = Path(a.out) / name
        cmd = [sys.executable, "-m", "supervisor", "sweep", str(REPO / "scenarios" / f"{scenario}.toml"),
               "--sigma", "0.01", "--c0", c0, "--seeds", a.seeds, "--levels", levels, *extra,
               "--out", str(out)]
        cmd += ["--jobs", a.jobs] if a.jobs else []
        start = time.perf_counter()
        subprocess.run(cmd, check=True, cwd=REPO, stdout=subprocess.DEVNULL)
        print(f"## {name} ({time.perf_counter() - start:.0f} s)\n")
        print((out / "table.md").read_text())


if __name__ == "__main__":
    main()
