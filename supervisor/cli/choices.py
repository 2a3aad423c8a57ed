"""Flags several commands share: the rule and initialisation a scenario runs with, Foxglove."""

from __future__ import annotations

import argparse


def add_scenario_choices(p: argparse.ArgumentParser) -> None:
    """``--rule`` and ``--init``, overriding the scenario file's ``[trigger] rule`` and
    ``[predictor] init``."""
    from protocol.scenario import INITS, RULES

    p.add_argument("--rule", choices=RULES, help="the trigger rule (default: the scenario's)")
    p.add_argument("--init", choices=INITS, help="the predictor's initialisation "
                   "(default: the scenario's)")


FOXGLOVE_PORT = 8765  # Foxglove's own default for a WebSocket connection


def add_foxglove_flag(p: argparse.ArgumentParser) -> None:
    """``--foxglove [PORT]``: serve the topics live (supervisor/view/foxglove_live.py)."""
    p.add_argument("--foxglove", nargs="?", type=int, const=FOXGLOVE_PORT, metavar="PORT",
                   help=f"serve the run live to Foxglove on ws://127.0.0.1:PORT (default "
                        f"{FOXGLOVE_PORT}; 0 picks a free port)")


ROUTER_TIMEOUT_S = 30.0


def add_router_timeout(p: argparse.ArgumentParser, what: str) -> None:
    """``--router-timeout SECONDS`` (``run`` with ``-e``, ``watch``): how long to wait for an answer."""
    from transport.flags import number

    p.add_argument("--router-timeout", type=number(above=0), default=ROUTER_TIMEOUT_S,
                   metavar="SECONDS", help=f"{what} (default {ROUTER_TIMEOUT_S:g})")
