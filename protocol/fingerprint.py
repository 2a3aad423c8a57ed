"""A short hash of what every process of a run must agree on: scenario, rule and init."""

from __future__ import annotations

import dataclasses
import hashlib
import json

import numpy as np

from protocol.scenario import Scenario

# hex digits kept: enough to tell two scenarios apart, short enough for one error line
LENGTH = 16


def _plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    return value


def fingerprint(sc: Scenario) -> str:
    """Hex digest of the matrices, graph, initial states, trigger, init and run settings.

    The time scale is left out: it is the supervisor's to choose and travels in the start.
    Name and description are left out too: they change nothing the agents compute.
    """
    body = _plain(sc)
    body.pop("name"), body.pop("description")
    body["run"].pop("scale")
    text = json.dumps(body, sort_keys=True, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:LENGTH]
