"""``etcnet reproduce``: the paper's example under every rule: Table 1, figures, report."""

from __future__ import annotations

import argparse
import time
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", help="folder (default: a new runs/<time>-reproduce; the tracked "
                   "copy is docs/reproduce, rewritten with --out docs/reproduce --overwrite)")
    p.add_argument("--overwrite", action="store_true", help="replace what --out holds")
    p.add_argument("--scenario", help="default: scenarios/paper.toml")


def run(args: argparse.Namespace) -> int:
    from supervisor.analysis.reproduction import reproduce
    from supervisor.runfolder.files import fresh_folder
    from supervisor.scenarios import PAPER

    out = Path(args.out) if args.out else Path("runs") / time.strftime("%Y%m%d-%H%M%S-reproduce")
    fresh_folder(out, args.overwrite)
    report = reproduce(out, Path(args.scenario) if args.scenario else PAPER)
    print(f"wrote {report}")
    return 0
