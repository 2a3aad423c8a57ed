"""A short hash of what every process of a run must agree on: scenario, rule and init.

Two halves, so that a refusal can say which differs: the scenario's (matrices, graph, initial
states, threshold, init, run settings) and the rule's (its name, the parameters that differ
from their defaults, and for a user rule ``module:qualname`` and the SHA-256 of its source
file, protocol/ruleload.py).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json

import numpy as np

from protocol import ruleload
from protocol.scenario import Scenario

# hex digits kept: enough to tell two scenarios apart, short enough for one error line
LENGTH = 16
HALF = LENGTH // 2
# TriggerSpec fields the rule's half holds (or that are no content: where the file lies)
RULE_FIELDS = ("rule", "params", "folder", "instance")


def _plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    return value


def _digest(body) -> str:
    text = json.dumps(body, sort_keys=True, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def rule_body(sc: Scenario) -> dict:
    """What the rule's half hashes."""
    tr = sc.trigger
    body = {"rule": tr.rule, **ruleload.identity(tr.rule, tr.folder)}
    differing = tr.instance.differing()
    if differing:
        body["params"] = differing
    return body


def fingerprint(sc: Scenario) -> str:
    """Hex digest: the scenario's half, then the rule's (:func:`halves`).

    The time scale is left out: it is the supervisor's to choose and travels in the start.
    Name and description are left out too: they change nothing the agents compute.
    """
    body = _plain(sc)
    body.pop("name"), body.pop("description")
    body["run"].pop("scale")
    for key in RULE_FIELDS:
        body["trigger"].pop(key)
    return _digest(body)[:HALF] + _digest(rule_body(sc))[:HALF]


def halves(hash_: str) -> tuple[str, str]:
    """``(scenario, rule)`` halves of a fingerprint."""
    return hash_[:HALF], hash_[HALF:]
