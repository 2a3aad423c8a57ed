"""``etcnet run [SCENARIO]``: N agent processes over Zenoh, the dashboard, the run folder, the
report beside the reference (the run: supervisor/run/hosting.py, supervisor/run/network_run.py)."""

from __future__ import annotations

import argparse
import secrets
import sys
import time
from pathlib import Path

from supervisor.cli.choices import add_foxglove_flag, add_router_timeout, add_scenario_choices
from supervisor.run.launcher import LAUNCHERS
from transport.flags import ZenohFlags, add_zenoh_flags, integer, number, run_id
from transport.title import set_title

# a run longer than this in wall time is a mistyped --scale, not an experiment
MAX_WALL_S = 86400.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", help="default: scenarios/paper.toml")
    add_scenario_choices(p)
    p.add_argument("--out", help="run folder (default runs/<time>-<scenario>-<rule>-<run id>); an existing "
                   "one is refused unless --overwrite")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the run in an existing --out folder")
    add_foxglove_flag(p)
    p.add_argument("--scale", type=number(above=0), help="sim seconds per wall second (default: run.scale)")
    p.add_argument("--external", action="store_true", help="wait for N agents started elsewhere")
    p.add_argument("--run-id", type=run_id, help="run id (default: random); external agents need it")
    p.add_argument("--telemetry-every", type=integer(1), default=5, metavar="STEPS")
    p.add_argument("--grace", type=number(minimum=0), default=3.0, metavar="SECONDS")
    p.add_argument("--force", action="store_true", help="run even if Theorem 1 fails")
    p.add_argument("--restart", action="store_true",
                   help="agents checkpoint; one that dies is started again from its checkpoint")
    p.add_argument("--launcher", choices=LAUNCHERS, default="fork",
                   help="fork: agents forked from one warm interpreter (agent/forkserver.py, "
                        "default); subprocess: a fresh python per agent")
    p.add_argument("--supervisor-grace", type=number(above=0), default=5.0, metavar="SECONDS",
                   help="agents stop if this supervisor's liveliness is gone this long")
    p.add_argument("--secure", nargs="?", const="", metavar="DIR",
                   help="user/password on every session and the router's access control; "
                        "credentials in DIR (default: the run folder's secrets/)")
    add_router_timeout(p, "with -e: give up when no router answered this long")
    p.add_argument("--join-timeout", type=number(above=0), metavar="SECONDS",
                   help="give up when the agents have not all joined and become ready this long "
                   "(default 60, or 1 s per agent beyond 60 agents)")
    p.add_argument("--every-step", action="store_true",
                   help="agents wake at every boundary, even one with nothing to do")
    p.add_argument("--rt-priority", type=integer(1), metavar="P",
                   help="the records' path under SCHED_FIFO at priority P (1-99; root or "
                        "CAP_SYS_NICE): the agents' and this supervisor's Zenoh threads at P, a "
                        "sender's main thread at P - 1 from the wake before its event to the send")
    p.add_argument("--debug", action="store_true",
                   help="print the traceback of an unexpected error (always in log.txt)")
    p.add_argument("--clock-tolerance", type=number(minimum=0), metavar="SECONDS",
                   help="largest agent clock offset accepted at start (default: a tenth of a "
                        "step in wall time, h / (10 scale))")
    add_zenoh_flags(p)


def run(args: argparse.Namespace) -> int:
    from protocol.errors import ScenarioError
    from supervisor.run.hosting import Hosting, host
    from supervisor.run.network_run import RunOptions
    from supervisor.runfolder.files import label
    from supervisor.runfolder.result import ENDINGS
    from supervisor.scenarios import PAPER, scenario_from_args
    from transport import sched

    path = args.scenario or str(PAPER)
    sc = scenario_from_args(path, args.rule, args.init, args.force)
    if sc.run.delay < 1:
        raise ScenarioError("run.delay", "an integer >= 1 for a network run (no network delivers "
                            "within the step that sent)", str(sc.run.delay))
    if args.rt_priority is not None:
        if args.external:
            raise ValueError("--rt-priority: only for the agents this supervisor starts; give "
                             "'etcnet agent ... --rt-priority P' to an external agent")
        sched.check(args.rt_priority)  # before anything launches: every agent would refuse it
    if args.restart and args.external:
        raise ValueError("--restart: the supervisor restarts only the agents it starts; restart an "
                         "external agent by hand with 'etcnet agent ... --checkpoint DIR --restore'")
    scale = args.scale or sc.run.scale
    if sc.run.T / scale > MAX_WALL_S:
        raise ValueError(f"--scale: {scale:g} makes T = {sc.run.T:g} s last {sc.run.T / scale:.3g} s "
                         f"of wall time, more than a day (expected >= {sc.run.T / MAX_WALL_S:.3g})")
    rid = args.run_id or secrets.token_hex(4)
    out = Path(args.out) if args.out else Path("runs") / (
        time.strftime("%Y%m%d-%H%M%S") + f"-{sc.name}-{label(sc.trigger.spec)}-{rid}")
    flags = (*(("--rt-priority", str(args.rt_priority)) if args.rt_priority else ()),
             *(("--every-step",) if args.every_step else ()))
    opts = RunOptions(path, out, scale, args.external, args.telemetry_every, args.grace,
                      run_id=rid, clock_tolerance=args.clock_tolerance,
                      supervisor_grace=args.supervisor_grace, restart=args.restart,
                      launcher=args.launcher, join_timeout=args.join_timeout or max(60.0, float(sc.N)),
                      agent_flags=flags, rt_priority=args.rt_priority or 0)
    hosting = Hosting(ZenohFlags.of(args), args.secure, args.router_timeout, args.foxglove,
                      args.overwrite)
    set_title(f"supervisor run {rid} ({sc.name}, {sc.trigger.spec}, N = {sc.N})")
    summary, trace = host(sc, opts, hosting, lambda line: print(f"etcnet run: {line}", flush=True))
    print(f"wrote {out / 'report.md'}")
    ending = summary["ending"]
    if ending != "complete":
        # one line on stderr for every ending but a complete run (the traceback with --debug)
        what = ENDINGS[ending].text + (f" ({summary['signal']})" if summary.get("signal") else "")
        detail = f": {summary['ending_detail']}" if summary.get("ending_detail") else ""
        print(f"etcnet: {what}{detail}", file=sys.stderr)
        if args.debug and trace:
            print(trace, file=sys.stderr, end="")
    return summary["exit_code"]
