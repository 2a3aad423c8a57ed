"""The rules under disturbance: ``etcnet sweep`` on the paper's example and on ring10.

Usage: python bench/rules_disturbed.py [--seeds 0-19] [--jobs N] [--out docs/sweep]

sigma = 0.01, 20 seeds, each rule's Pareto curve over a c0 grid wide enough to bracket
1.14x-1.5x the noise floor (the ``periodic`` run) on both scenarios; error = RMS of
``||delta(t)||`` over the second half of the run. Writes ``<out>/<scenario>/`` (runs.csv,
table.md, pareto*.png) and prints each table: docs/sweep/ and the rules under noise in docs/performance.md.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RULES = "zero-input,predictor,predictor-zoh,predictor-rebase"
# per scenario: the c0 grid and the matched levels (ring10's 1.3x is the acceptance level)
STUDIES = {
    "paper": ("0.003,0.005,0.007,0.01,0.013,0.017,0.022,0.03,0.04,0.06", "1.14,1.26,1.5"),
    "ring10": ("0.003,0.005,0.007,0.01,0.013,0.017,0.022,0.03", "1.14,1.26,1.3,1.5"),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="0-19")
    ap.add_argument("--jobs", help="worker processes (default: every core)")
    ap.add_argument("--out", default=str(REPO / "docs" / "sweep"))
    a = ap.parse_args()
    for name, (c0, levels) in STUDIES.items():
        out = Path(a.out) / name
        cmd = [sys.executable, "-m", "supervisor", "sweep", str(REPO / "scenarios" / f"{name}.toml"),
               "--sigma", "0.01", "--rules", RULES, "--c0", c0, "--seeds", a.seeds,
               "--levels", levels, "--baseline", "zero-input", "--out", str(out)]
        cmd += ["--jobs", a.jobs] if a.jobs else []
        start = time.perf_counter()
        subprocess.run(cmd, check=True, cwd=REPO, stdout=subprocess.DEVNULL)
        print(f"## {name} ({time.perf_counter() - start:.0f} s)\n")
        print((out / "table.md").read_text())


if __name__ == "__main__":
    main()
