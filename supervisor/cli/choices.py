"""Flags several commands share: the rule and initialisation a scenario runs with, Foxglove."""

from __future__ import annotations

import argparse


RULE_HELP = ("the trigger rule (default: the scenario's): a built-in (predictor, zero-input, "
             "periodic, predictor-zoh, predictor-rebase), module:Name or an installed rule, "
             "either with (key=value,...): docs/rules.md")


def add_scenario_choices(p: argparse.ArgumentParser) -> None:
    """``--rule`` and ``--init``, overriding the scenario file's ``[trigger] rule`` and
    ``[predictor] init``."""
    from protocol.scenario import INITS
    from transport.flags import rule_spec

    p.add_argument("--rule", type=rule_spec, metavar="RULE", help=RULE_HELP)
    p.add_argument("--init", choices=INITS, help="the predictor's initialisation "
                   "(default: the scenario's)")


FOXGLOVE_PORT = 8765  # Foxglove's own default for a WebSocket connection


def add_foxglove_flag(p: argparse.ArgumentParser) -> None:
    """``--foxglove [PORT]``: serve the topics live (supervisor/view/foxglove_live.py)."""
    from transport.flags import port

    p.add_argument("--foxglove", nargs="?", type=port, const=FOXGLOVE_PORT, metavar="PORT",
                   help=f"serve the run live to Foxglove on ws://127.0.0.1:PORT (default "
                        f"{FOXGLOVE_PORT}; 0 picks a free port)")


ROUTER_TIMEOUT_S = 30.0


def add_router_timeout(p: argparse.ArgumentParser, what: str) -> None:
    """``--router-timeout SECONDS`` (``run`` with ``-e``, ``watch``): how long to wait for an answer."""
    from transport.flags import number

    p.add_argument("--router-timeout", type=number(above=0), default=ROUTER_TIMEOUT_S,
                   metavar="SECONDS", help=f"{what} (default {ROUTER_TIMEOUT_S:g})")
