"""``etcnet router``: a Zenoh router (a Python session in router mode, no zenohd needed) for
several hosts; ``-e`` joins other routers (supervisor/tools/router_node.py)."""

from __future__ import annotations

import argparse

from transport.flags import ZenohFlags, add_zenoh_flags, integer


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_zenoh_flags(p, mode=False)
    p.add_argument("--secure", metavar="DIR", help="authenticate every session with the "
                   "credentials in DIR (made if missing, with --agents) and apply the ACL")
    p.add_argument("--agents", type=integer(1), metavar="N", help="agents to make credentials for")
    p.add_argument("--rt-priority", type=integer(1), metavar="P", help="the router's Zenoh threads "
                   "under SCHED_FIFO at priority P (1-99; root or CAP_SYS_NICE), as a supervisor's "
                   "under 'etcnet run --rt-priority P'")
    p.add_argument("--exit-after-run", metavar="RUN", help="exit 0 once the supervisor of run "
                   "RUN has come and gone (a router that serves one run, as in docker-compose.yml)")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from supervisor.tools.router_node import route

    from transport import sched

    if args.agents is not None and args.secure is None:
        raise ValueError("--agents: only with --secure (it makes the agents' credentials)")
    if args.rt_priority is not None:
        sched.check(args.rt_priority)
    route(ZenohFlags.of(args), Path(args.secure) if args.secure else None, args.agents,
          args.exit_after_run, args.rt_priority or 0)
    return 0
