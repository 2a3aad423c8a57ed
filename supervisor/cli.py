"""The ``etcnet`` command line: argparse lives here, work lives in the modules."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Sequence

from protocol.design import check, format_report
from supervisor.scenarios import PAPER, scenario_from_args
from protocol.errors import EtcnetError, TheoryError
from protocol.flags import OneLineParser, add_zenoh_flags, integer
from protocol.scenario import INITS, RULES, load

def cmd_check(args: argparse.Namespace) -> int:
    sc = load(args.scenario)
    rep = check(sc)
    print(format_report(sc, rep))
    return 0 if rep.ok else 2


def cmd_simulate(args: argparse.Namespace) -> int:
    from protocol.reference import simulate
    from supervisor.outputs import write_json, write_trace

    sc = scenario_from_args(args.scenario, args.rule, args.init, args.force)
    summary, trace = simulate(sc)
    summary = {"scenario": sc.name, "rule": sc.trigger.rule, "init": sc.init, **summary}
    if args.out:
        out = Path(args.out)
        write_trace(trace, out)
        write_json(summary, out / "summary.json")
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{sc.name} [{sc.trigger.rule}, init {sc.init}]: events {summary['events']} "
              f"(total {summary['events_total']}), final consensus error "
              f"{summary['consensus_error_final']:.3e}")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from supervisor.reproduce import reproduce

    report = reproduce(Path(args.out), Path(args.scenario) if args.scenario else PAPER)
    print(f"wrote {report}")
    return 0


def cmd_agent(args: argparse.Namespace, rest: Sequence[str]) -> int:
    # the agent is its own program: exec it instead of importing it
    os.execv(sys.executable, [sys.executable, "-m", "agent", *rest])
    return 1  # pragma: no cover


def cmd_run(args: argparse.Namespace) -> int:
    from supervisor.runcmd import main as run_main

    return run_main(args)


def cmd_router(args: argparse.Namespace) -> int:
    from supervisor.router import main as router_main

    return router_main(args)


def cmd_delay_proxy(args: argparse.Namespace) -> int:
    from supervisor.delayproxy import main as proxy_main

    return proxy_main(args)


def parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="etcnet", description=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("check", help="check a scenario against Assumption 1 and Theorem 1")
    c.add_argument("scenario")
    s = sub.add_parser("simulate", help="run the reference simulator")
    s.add_argument("scenario")
    s.add_argument("--rule", choices=RULES)
    s.add_argument("--init", choices=INITS)
    s.add_argument("--out", help="folder for CSV trajectories, errors, events")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.add_argument("--force", action="store_true", help="run even if Theorem 1 fails")
    r = sub.add_parser("reproduce", help="the paper's example: table, figures, report")
    r.add_argument("--out", default="docs/reproduce")
    r.add_argument("--scenario", help="default: scenarios/paper.toml")
    sub.add_parser("agent", help="one agent process (same as python -m agent)", add_help=False)
    run = sub.add_parser("run", help="run N agent processes over Zenoh and report")
    from supervisor.runcmd import add_arguments

    add_arguments(run)
    add_zenoh_flags(run)
    ro = sub.add_parser("router", help="a Zenoh router (a Python session in router mode)")
    add_zenoh_flags(ro, mode=False, connect=False)
    ro.add_argument("--secure", metavar="DIR", help="authenticate every session with the "
                    "credentials in DIR (made if missing, with --agents) and apply the ACL")
    ro.add_argument("--agents", type=integer(1), metavar="N", help="agents to make credentials for")
    dp = sub.add_parser("delay-proxy", help="a TCP proxy that delays every byte (tc netem stand-in)")
    from supervisor.delayproxy import add_arguments as proxy_arguments

    proxy_arguments(dp)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "agent":
        return cmd_agent(argparse.Namespace(), argv[1:])
    args = parser().parse_args(argv)
    handlers = {"check": cmd_check, "simulate": cmd_simulate, "reproduce": cmd_reproduce,
                "run": cmd_run, "router": cmd_router, "delay-proxy": cmd_delay_proxy}
    try:
        return handlers[args.cmd](args)
    except TheoryError as exc:
        print(f"etcnet: refused: {exc}", file=sys.stderr)
        return 2
    except (EtcnetError, ValueError) as exc:
        print(f"etcnet: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"etcnet: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
