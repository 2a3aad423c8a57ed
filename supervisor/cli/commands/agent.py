"""``etcnet agent ...``: one agent process; the command line is ``python -m agent``'s own
(agent/args.py), so ``supervisor/cli/main.py`` execs it before parsing anything."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("rest", nargs=argparse.REMAINDER, help="the flags of python -m agent")


def run(args: argparse.Namespace) -> int:  # pragma: no cover - main() execs before this
    raise RuntimeError("etcnet agent is exec'd by supervisor/cli/main.py")
