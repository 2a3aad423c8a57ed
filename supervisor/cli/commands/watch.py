"""``etcnet watch RUN_ID -e ENDPOINT``: the dashboard of a running run from any host, read-only
(supervisor/view/watcher.py); the run's scenario comes from the run's supervisor."""

from __future__ import annotations

import argparse

from supervisor.cli.choices import add_foxglove_flag, add_router_timeout, add_scenario_choices
from transport.flags import ZenohFlags, add_zenoh_flags, number, readable_file


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_id", metavar="RUN_ID", help="the run's id: `etcnet run` says it in its "
                   "first lines (and in the first line of the run folder's log.txt)")
    p.add_argument("--scenario", help="refuse to watch unless the run runs this scenario file "
                   "(default: whatever the run's supervisor says it runs)")
    add_scenario_choices(p)
    p.add_argument("--credentials", type=readable_file, metavar="FILE",
                   help="'user:password' file for a --secure run, e.g. secrets/supervisor.cred")
    p.add_argument("--for", dest="seconds", type=number(above=0), metavar="SECONDS",
                   help="stop after this long, whatever it waits for (default: when the run ends)")
    add_router_timeout(p, "give up when no router, or no supervisor of the run, answered this long")
    add_foxglove_flag(p)
    add_zenoh_flags(p, mode=False)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from supervisor.view.watcher import Expected, watch
    from transport.title import set_title

    if not args.connect:
        raise ValueError("-e/--connect: the endpoint of the run's router, e.g. tcp/10.0.0.1:7447 "
                         "(`etcnet run` says it in its first lines)")
    set_title(f"watch {args.run_id}")
    print(watch(Expected(args.scenario, args.rule, args.init), args.run_id, ZenohFlags.of(args),
                Path(args.credentials) if args.credentials else None, args.seconds, args.foxglove,
                args.router_timeout), flush=True)
    return 0
