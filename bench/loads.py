"""Scenarios with events, for the benches that load the network (scale, soak).

A random digraph with a directed spanning tree (devkit/graphs.py), gain designed, and the
threshold ``c1 exp(-alpha t)`` with ``alpha`` fixed (:data:`ALPHA`: nearly flat over a few
seconds, so the events are spread over the run) and ``c1`` found by running the reference
simulator until the events come at about ``rate`` per agent per second over T. Deterministic:
the same N, T, rate and seed give the same scenario text.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass

import numpy as np

from protocol.core import Record
from devkit.graphs import random_scenario_text
from protocol.wire.messages import Event, encode
from protocol.reference import simulate
from protocol.scenario import Scenario, from_mapping

ALPHA = 0.05
# events within this fraction of the target count are close enough
TOLERANCE = 0.1
# reference runs at most, to find c1
SEARCHES = 8
# where the search starts: about 1.5 events per agent per second on the N = 100 digraph
C1_START = 0.025


@dataclass(frozen=True)
class Loaded:
    """A scenario with events: its text, its parsed form, c1, and the reference's events."""

    text: str
    scenario: Scenario
    c1: float
    event_steps: list[list[int]]  # per agent, the reference's event steps after t = 0

    @property
    def events(self) -> int:
        return sum(len(e) for e in self.event_steps)


def with_events(N: int, T: float, rate: float = 1.5, seed: int = 1) -> Loaded:
    """The random digraph of ``N`` agents whose reference run has about ``rate`` events per
    agent per second of simulated time: ``c1`` doubled or halved until the target is
    bracketed (a larger threshold, fewer events), then bisected on a log scale (the count is
    not smooth in c1: it can fall from hundreds to none within a factor of 4)."""
    target = rate * N * T
    lo = hi = None  # c1 with more events than the target, and with fewer
    c1, best = C1_START, None
    for _ in range(SEARCHES):
        loaded = _simulated(N, T, seed, c1)
        if best is None or abs(loaded.events - target) < abs(best.events - target):
            best = loaded
        if abs(loaded.events - target) <= TOLERANCE * target:
            break
        if loaded.events > target:
            lo = c1
        else:
            hi = c1
        c1 = math.sqrt(lo * hi) if lo is not None and hi is not None else \
            (c1 * 2 if hi is None else c1 / 2)
    return best


def _simulated(N: int, T: float, seed: int, c1: float) -> Loaded:
    text = random_scenario_text(N, T, seed, c1=c1, alpha=ALPHA)
    sc = from_mapping(tomllib.loads(text))
    _, trace = simulate(sc)
    return Loaded(text, sc, c1, trace.event_steps)


def record_size(sc: Scenario) -> int:
    """The encoded size of one record of ``sc`` (x and theta of its shapes, random reals)."""
    rng = np.random.default_rng(0)
    theta = (sc.N - 1) * sc.n if sc.trigger.instance.carries_theta else 0
    rec = Record(1, 1, 1, rng.standard_normal(sc.n), rng.standard_normal(theta))
    return len(encode(Event.of("99601e23", rec)))  # a run id of the usual length
