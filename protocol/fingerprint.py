"""A short hash of what every process of a run must agree on: scenario, rule and init, and
its parts, so that a mismatch can say what differs."""

from __future__ import annotations

import dataclasses
import hashlib
import json

import numpy as np

from protocol.scenario import Scenario

# hex digits kept: enough to tell two scenarios apart, short enough for one error line
LENGTH = 16
# the parts of a fingerprint, as the scenario file names them; rule and init as they are,
# each section by a short hash of its own
PARTS = ("system", "graph", "agents", "trigger", "rule", "init", "run")
PART_LENGTH = 8
_AS_THEY_ARE = ("rule", "init")


def _plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    return value


def _digest(value) -> str:
    text = json.dumps(value, sort_keys=True, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def fingerprint_parts(sc: Scenario) -> tuple[str, dict[str, str]]:
    """The fingerprint (hex) and its parts (:data:`PARTS`), from one pass over the scenario.

    The time scale is left out: it is the supervisor's to choose and travels in the start.
    Name and description are left out too: they change nothing the agents compute.
    """
    body = _plain(sc)
    body["run"].pop("scale")
    rule = body["trigger"].pop("rule")
    sections = {"system": body["system"], "graph": body["graph"], "agents": body["x0"],
                "trigger": body["trigger"], "run": body["run"]}
    full = {**{k: _digest(v) for k, v in sections.items()}, "rule": rule, "init": body["init"]}
    parts = {k: full[k] if k in _AS_THEY_ARE else full[k][:PART_LENGTH] for k in PARTS}
    return _digest(full)[:LENGTH], parts


def fingerprint(sc: Scenario) -> str:
    """Hex digest of the matrices, graph, initial states, trigger, init and run settings."""
    return fingerprint_parts(sc)[0]


def difference(ours: dict, theirs: dict) -> str:
    """What differs between two fingerprints' parts, in a few words: ``rule zero-input (not
    predictor), [run]``; sections by name (their values are in the files)."""
    said = []
    for k in PARTS:
        if ours.get(k) == theirs.get(k):
            continue
        said.append(f"{k} {theirs.get(k)} (not {ours.get(k)})" if k in _AS_THEY_ARE else
                    "[agents] x0" if k == "agents" else f"[{k}]")
    return ", ".join(said) or "no part (the same sections, rule and init)"
