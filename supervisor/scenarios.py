"""Loading a scenario the way every supervisor command does."""

from __future__ import annotations

import sys
from pathlib import Path

from protocol.design import check
from protocol.errors import ScenarioError
from protocol.scenario import Scenario, load

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "scenarios" / "paper.toml"


def scenario_from_args(path: str | None, rule: str | None = None, init: str | None = None,
                       force: bool = False, overrides: dict | None = None) -> Scenario:
    """Load, override and check a scenario; refuse a Theorem 1 violation unless forced."""
    sc = load(path or PAPER)
    if rule:
        try:
            sc = sc.with_rule(rule)
        except ScenarioError as exc:  # named as the user gave it
            raise ScenarioError(f"--rule {exc.field}", exc.expected, exc.found) from None
    if init:
        sc = sc.replace(init=init)
    if overrides:
        sc = sc.replace(**overrides)
    rep = check(sc)
    if rep.failures and not force:
        raise rep.failures[0]
    if rep.failures:
        for f in rep.failures:
            print(f"etcnet: warning: running anyway (--force): {f}", file=sys.stderr)
    return sc
