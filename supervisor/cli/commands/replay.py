"""``etcnet replay RUN``: a run folder (or its run.mcap) again: the dashboard at a speed, the
report, figures, run.mcap and Foxglove, made by the code of ``etcnet run``
(supervisor/view/playback.py)."""

from __future__ import annotations

import argparse

from supervisor.cli.choices import add_foxglove_flag
from transport.flags import number


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run", help="a run folder, or its run.mcap")
    p.add_argument("--out", help="folder for the re-rendered run (default RUN/replay)")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier replay in --out")
    p.add_argument("--speed", type=number(minimum=0), default=0.0, metavar="S",
                   help="sim seconds per wall second for the dashboard (default 0: no waiting)")
    add_foxglove_flag(p)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from supervisor.view.playback import replay

    out, net = replay(Path(args.run), Path(args.out) if args.out else None, args.overwrite,
                      args.speed, args.foxglove)
    print(f"wrote {out / 'report.md'}: events {net['events_total']}, final consensus error "
          f"{net['consensus_error_final']}, settle time {net.get('settle_time')}")
    return 0
