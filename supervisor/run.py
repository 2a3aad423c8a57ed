"""``etcnet run``: the network run (placeholder until the network lands)."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?")


def main(args: argparse.Namespace) -> int:
    raise SystemExit("etcnet run: not implemented yet")
