"""``etcnet watch RUN_ID -e ENDPOINT``: the dashboard of a running run from any host, read-only
(supervisor/view/watcher.py)."""

from __future__ import annotations

import argparse

from supervisor.cli.choices import add_foxglove_flag, add_scenario_choices
from transport.flags import ZenohFlags, add_zenoh_flags, number


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_id", metavar="RUN_ID")
    p.add_argument("--scenario", help="the run's scenario (default: scenarios/paper.toml)")
    add_scenario_choices(p)
    p.add_argument("--credentials", metavar="FILE",
                   help="'user:password' file for a --secure run, e.g. secrets/supervisor.cred")
    p.add_argument("--for", dest="seconds", type=number(above=0), metavar="SECONDS",
                   help="stop after this long (default: when the run ends)")
    add_foxglove_flag(p)
    add_zenoh_flags(p, mode=False)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from supervisor.scenarios import scenario_from_args
    from supervisor.view.watcher import watch

    sc = scenario_from_args(args.scenario, args.rule, args.init, force=True)
    if not args.connect:
        raise ValueError("-e/--connect: the endpoint of the run's router, e.g. tcp/10.0.0.1:7447")
    print(watch(sc, args.run_id, ZenohFlags.of(args),
                Path(args.credentials) if args.credentials else None, args.seconds, args.foxglove),
          flush=True)
    return 0
