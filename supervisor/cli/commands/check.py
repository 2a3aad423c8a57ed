"""``etcnet check SCENARIO``: shapes, Laplacian, stabilizability, spanning tree, Theorem 1."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario")


def run(args: argparse.Namespace) -> int:
    from protocol.design import check, format_report
    from protocol.scenario import load

    sc = load(args.scenario)
    rep = check(sc)
    print(format_report(sc, rep))
    if sc.run.delay < 1:
        # the maths takes it (simulate does); a network cannot deliver within the sending step
        print("note: run.delay = 0: etcnet simulate runs it, etcnet run refuses it (a network "
              "run needs run.delay >= 1)")
    return 0 if rep.ok else 2
