"""``etcnet compare RUN_A RUN_B``: two runs side by side, and both consensus errors in one figure."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_a", metavar="RUN_A")
    p.add_argument("run_b", metavar="RUN_B")
    p.add_argument("--figure", default="compare.png",
                   help="the overlay of both consensus errors (default compare.png)")


def run(args: argparse.Namespace) -> int:
    from supervisor.analysis.comparison import compare

    for line in compare(Path(args.run_a), Path(args.run_b), Path(args.figure)):
        print(line)
    return 0
