"""A short hash of what every process of a run must agree on: scenario, rule and init, and
its parts, so that a mismatch can say what differs.

The rule is three parts: its name (a built-in's, or ``module:qualname`` of a user rule), its
parameters that differ from their defaults, and the SHA-256 of the file that defines a user
rule (protocol/ruleload.py): agents whose rule code differs by a byte are refused at the
handshake, and the refusal says that it is the rule's source, or its parameters, that differ.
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
# the parts of a fingerprint, as the scenario file names them; rule and init as they are,
# each section and the rule's parameters by a short hash of their own, the rule's source by
# the first hex digits of its file's SHA-256 (what `sha256sum` prints)
PARTS = ("system", "graph", "agents", "trigger", "rule", "rule_params", "rule_source", "init", "run")
PART_LENGTH = 8
_AS_THEY_ARE = ("rule", "init")
# a built-in rule's source part: it is etcnet's own code, the same as the rest of the process
BUILTIN_SOURCE = "builtin"
# TriggerSpec fields that are the rule's parts, or no content at all (where the file lies)
_RULE_FIELDS = ("rule", "params", "folder", "instance")


def _plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    return value


def _digest(value) -> str:
    text = json.dumps(value, sort_keys=True, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _rule_parts(sc: Scenario) -> dict[str, str]:
    """The rule's name, its parameters' digest (those that differ from their defaults: a
    default given or left out is the same rule) and its source's SHA-256, in full."""
    tr = sc.trigger
    who = ruleload.identity(tr.rule, tr.folder)
    return {"rule": who["rule"], "rule_params": _digest(tr.instance.differing()),
            "rule_source": who["source"] or BUILTIN_SOURCE}


def fingerprint_parts(sc: Scenario) -> tuple[str, dict[str, str]]:
    """The fingerprint (hex) and its parts (:data:`PARTS`), from one pass over the scenario.

    The time scale is left out: it is the supervisor's to choose and travels in the start.
    Name and description are left out too: they change nothing the agents compute.
    """
    body = _plain(sc)
    body["run"].pop("scale")
    for key in _RULE_FIELDS:
        body["trigger"].pop(key)
    sections = {"system": body["system"], "graph": body["graph"], "agents": body["x0"],
                "trigger": body["trigger"], "run": body["run"]}
    full = {**{k: _digest(v) for k, v in sections.items()}, **_rule_parts(sc), "init": body["init"]}
    parts = {k: full[k] if k in _AS_THEY_ARE else full[k][:PART_LENGTH] for k in PARTS}
    parts["rule_source"] = full["rule_source"][:ruleload.SHORT]
    return _digest(full)[:LENGTH], parts


def fingerprint(sc: Scenario) -> str:
    """Hex digest of the matrices, graph, initial states, trigger, rule, init and run settings."""
    return fingerprint_parts(sc)[0]


def difference(ours: dict, theirs: dict) -> str:
    """What differs between two fingerprints' parts, in a few words: ``rule zero-input (not
    predictor), [run]``, ``rule source 3f1c... (not 9a0b...) of needs:Gain``; sections and the
    rule's parameters by name (their values are in the files). Another rule's name says it
    all: its parameters and source are not named then."""
    said = []
    other_rule = ours.get("rule") != theirs.get("rule")
    for k in PARTS:
        if ours.get(k) == theirs.get(k) or (other_rule and k.startswith("rule_")):
            continue
        if k in _AS_THEY_ARE:
            said.append(f"{k} {theirs.get(k)} (not {ours.get(k)})")
        elif k == "rule_source":
            said.append(f"rule source {theirs.get(k)} (not {ours.get(k)}) of {ours.get('rule')}")
        elif k == "rule_params":
            said.append(f"rule params of {ours.get('rule')}")
        else:
            said.append("[agents] x0" if k == "agents" else f"[{k}]")
    return ", ".join(said) or "no part (the same sections, rule and init)"
