"""The ``etcnet`` command line: one table of commands, each a thin module of
``supervisor/cli/commands`` (``add_arguments``, ``run``) over the library.

Only the command asked for is imported, so ``etcnet --help`` loads argparse and nothing else,
and ``etcnet check`` loads the maths but no Zenoh, Foxglove or matplotlib.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from dataclasses import dataclass
from typing import Sequence

from transport.flags import OneLineParser

DESCRIPTION = ("etcnet: the predictor-based event-triggered consensus of Liu, Sun, Dou and Chen, "
               "run as N agent processes over Eclipse Zenoh, beside its exact reference.")


@dataclass(frozen=True)
class Command:
    """One ``etcnet`` command: its name, its module under ``supervisor/cli/commands``, its help."""

    name: str
    module: str
    help: str


COMMANDS = (
    Command("check", "check", "check a scenario against Assumption 1 and Theorem 1"),
    Command("simulate", "simulate", "run the reference simulator"),
    Command("reproduce", "reproduce", "the paper's example: table, figures, report"),
    Command("sweep", "sweep", "reference runs over rules, a c0/c1/alpha grid and seeds: "
            "Pareto curves, events at matched error"),
    Command("run", "run", "run N agent processes over Zenoh and report"),
    Command("agent", "agent", "one agent process (same as python -m agent)"),
    Command("router", "router", "a Zenoh router (a Python session in router mode)"),
    Command("watch", "watch", "the dashboard of a running run from any host, read-only"),
    Command("replay", "replay", "re-render a run folder or its run.mcap: dashboard, report, "
            "figures, Foxglove"),
    Command("compare", "compare", "two runs side by side: events, errors, settle times"),
    Command("delay-proxy", "delay_proxy", "a TCP proxy that delays every byte (tc netem stand-in)"),
    Command("deploy", "deploy", "the manifests of a run for an orchestrator (k8s: Kubernetes)"),
    Command("foxglove-probe", "foxglove_probe", "check a --foxglove server without the Foxglove "
            "app: its channels and a few messages"),
)


class Version(argparse.Action):
    """``--version``: the installed package's version, looked up only when asked (the lookup
    costs as much as the rest of ``etcnet --help``)."""

    def __init__(self, option_strings, dest, **kw) -> None:
        super().__init__(option_strings, dest, nargs=0, help="print etcnet's version and exit")

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        from importlib.metadata import PackageNotFoundError, version

        try:
            found = version("etcnet")
        except PackageNotFoundError:
            found = "unknown (not installed)"
        print(f"etcnet {found}")  # on stdout, as argparse's own version action: a pipe gets it
        parser.exit(0)


def parser(chosen: str | None) -> tuple[argparse.ArgumentParser, object | None]:
    """The parser, with the arguments of the ``chosen`` command only (and its module)."""
    p = OneLineParser(prog="etcnet", description=DESCRIPTION)
    p.add_argument("--version", action=Version)
    sub = p.add_subparsers(dest="cmd", required=True, metavar="COMMAND")
    module = None
    for c in COMMANDS:
        if c.name != chosen:
            sub.add_parser(c.name, help=c.help)
            continue
        module = importlib.import_module(f"supervisor.cli.commands.{c.module}")
        sp = sub.add_parser(c.name, help=c.help, description=getattr(module, "DESCRIPTION", c.help),
                            formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(sp)
    return p, module


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "agent":
        # the agent is its own program (its flags, its exit codes): exec it, do not import it
        os.execv(sys.executable, [sys.executable, "-m", "agent", *argv[1:]])
    chosen = next((a for a in argv if not a.startswith("-")), None)
    p, module = parser(chosen if chosen in {c.name for c in COMMANDS} else None)
    args = p.parse_args(argv)
    return errors_in_one_line(module.run, args)


def errors_in_one_line(run, args: argparse.Namespace) -> int:
    """Every bad input as one line naming what was wrong, exit 2 (a refused theorem too)."""
    from protocol.errors import EtcnetError, TheoryError

    try:
        return run(args)
    except TheoryError as exc:
        print(f"etcnet: refused: {exc}", file=sys.stderr)
        return 2
    except (EtcnetError, ValueError) as exc:
        print(f"etcnet: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader went away (``etcnet compare A B | head``): nothing more to say, to anyone
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""  # a bind or connect names no file
        print(f"etcnet: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
