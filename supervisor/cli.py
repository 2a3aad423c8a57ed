"""The ``etcnet`` command line: argparse lives here, work lives in the modules."""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
from pathlib import Path
from typing import Sequence

from protocol.design import check, format_report
from supervisor.scenarios import PAPER, scenario_from_args
from protocol.errors import EtcnetError, TheoryError
from protocol.flags import OneLineParser, add_zenoh_flags, integer, number, rule_spec
from protocol.scenario import INITS, load

LONG_SIMULATION = 50_000  # agent-steps beyond which simulate draws a progress bar
RULE_HELP = ("a built-in rule (predictor, zero-input, periodic, predictor-zoh, predictor-rebase), "
             "module:Name or an installed rule, either with (key=value,...): docs/rules.md")


def cmd_check(args: argparse.Namespace) -> int:
    sc = load(args.scenario)
    rep = check(sc)
    print(format_report(sc, rep))
    return 0 if rep.ok else 2


def cmd_simulate(args: argparse.Namespace) -> int:
    from protocol.reference import simulate
    from supervisor.outputs import write_json, write_trace

    from supervisor.progress import progress_bar

    sc = scenario_from_args(args.scenario, args.rule, args.init, args.force)
    # a bar only for long simulations (the paper's example takes a tenth of a second)
    with progress_bar(sc.run.steps, f"simulate {sc.name} (N = {sc.N})",
                      show=sc.N * sc.run.steps >= LONG_SIMULATION) as advance:
        summary, trace = simulate(sc, progress=advance)
    summary = {"scenario": sc.name, "rule": sc.trigger.spec, "init": sc.init, **summary}
    if args.out:
        out = Path(args.out)
        write_trace(trace, out)
        write_json(summary, out / "summary.json")
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{sc.name} [{sc.trigger.spec}, init {sc.init}]: events {summary['events']} "
              f"(total {summary['events_total']}), final consensus error "
              f"{summary['consensus_error_final']:.3e}")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    import time

    from supervisor.outputs import fresh_folder
    from supervisor.reproduce import reproduce

    out = Path(args.out) if args.out else Path("runs") / time.strftime("%Y%m%d-%H%M%S-reproduce")
    fresh_folder(out, args.overwrite)
    report = reproduce(out, Path(args.scenario) if args.scenario else PAPER)
    print(f"wrote {report}")
    return 0


def _lazy(module: str):
    """The handler ``module.main(args)``, imported only when its command runs (fast start-up)."""
    def handler(args: argparse.Namespace) -> int:
        return importlib.import_module(module).main(args)
    return handler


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
    s.add_argument("--rule", type=rule_spec, help=RULE_HELP)
    s.add_argument("--init", choices=INITS)
    s.add_argument("--out", help="folder for CSV trajectories, errors, events")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.add_argument("--force", action="store_true", help="run even if Theorem 1 fails")
    r = sub.add_parser("reproduce", help="the paper's example: table, figures, report")
    r.add_argument("--out", help="folder (default: a new runs/<time>-reproduce; the tracked "
                   "copy is docs/reproduce, rewritten with --out docs/reproduce --overwrite)")
    r.add_argument("--overwrite", action="store_true", help="replace what --out holds")
    r.add_argument("--scenario", help="default: scenarios/paper.toml")
    from supervisor import sweep

    sw = sub.add_parser("sweep", help="reference runs over rules, a c0/c1/alpha grid and seeds: "
                        "Pareto curves, events at matched error", description=sweep.__doc__,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    sweep.add_arguments(sw)
    sub.add_parser("agent", help="one agent process (same as python -m agent)", add_help=False)
    run = sub.add_parser("run", help="run N agent processes over Zenoh and report")
    from supervisor.runcmd import add_arguments

    add_arguments(run)
    add_zenoh_flags(run)
    ro = sub.add_parser("router", help="a Zenoh router (a Python session in router mode)")
    add_zenoh_flags(ro, mode=False)
    ro.add_argument("--secure", metavar="DIR", help="authenticate every session with the "
                    "credentials in DIR (made if missing, with --agents) and apply the ACL")
    ro.add_argument("--agents", type=integer(1), metavar="N", help="agents to make credentials for")
    ro.add_argument("--exit-after-run", metavar="RUN", help="exit 0 once the supervisor of run "
                    "RUN has come and gone (a router that serves one run, as in docker-compose.yml)")
    rp = sub.add_parser("replay", help="re-render a run folder or its run.mcap: dashboard, "
                        "report, figures, Foxglove")
    rp.add_argument("run", help="a run folder, or its run.mcap")
    rp.add_argument("--out", help="folder for the re-rendered run (default RUN/replay)")
    rp.add_argument("--overwrite", action="store_true", help="replace an earlier replay in --out")
    rp.add_argument("--speed", type=number(minimum=0), default=0.0, metavar="S",
                    help="sim seconds per wall second for the dashboard (default 0: no waiting)")
    from supervisor.foxglove_live import add_foxglove_flag

    add_foxglove_flag(rp)
    wa = sub.add_parser("watch", help="the dashboard of a running run from any host, read-only")
    wa.add_argument("run_id", metavar="RUN_ID")
    wa.add_argument("--scenario", help="the run's scenario (default: scenarios/paper.toml)")
    wa.add_argument("--rule", type=rule_spec, help=RULE_HELP)
    wa.add_argument("--init", choices=INITS)
    wa.add_argument("--credentials", metavar="FILE",
                    help="'user:password' file for a --secure run, e.g. secrets/supervisor.cred")
    wa.add_argument("--for", dest="seconds", type=number(above=0), metavar="SECONDS",
                    help="stop after this long (default: when the run ends)")
    add_foxglove_flag(wa)
    add_zenoh_flags(wa, mode=False)
    cp = sub.add_parser("compare", help="two runs side by side: events, errors, settle times")
    cp.add_argument("run_a", metavar="RUN_A")
    cp.add_argument("run_b", metavar="RUN_B")
    cp.add_argument("--figure", default="compare.png",
                    help="the overlay of both consensus errors (default compare.png)")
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
                "sweep": _lazy("supervisor.sweep"), "run": cmd_run, "router": cmd_router,
                "delay-proxy": cmd_delay_proxy,
                "replay": _lazy("supervisor.replay"), "compare": _lazy("supervisor.compare"),
                "watch": _lazy("supervisor.watch")}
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
