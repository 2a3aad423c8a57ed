"""The reference simulator: N agent cores in one process, simulated clock, in-memory bus."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from protocol.bus import Bus
from protocol.core import AgentCore, Record
from protocol.handshake import Handshake, handshake_rounds
from protocol.model import Model
from protocol.scenario import Scenario
from protocol.threads import one_blas_thread


@dataclass(frozen=True, eq=False)
class Trace:
    """Sampled trajectories: index 0 is t = 0, index s is boundary ``t_s``."""

    t: np.ndarray            # (S+1,)
    x: np.ndarray            # (S+1, N, n) plant state
    error_norm: np.ndarray   # (S+1, N) ||e_i|| at the trigger check
    threshold: np.ndarray    # (S+1,)
    event_steps: list[list[int]]  # per agent, after t = 0


def consensus_error(x: np.ndarray) -> np.ndarray:
    """``||delta||`` with ``delta_i = x_i - x_1`` stacked over i = 2..N; x is (..., N, n)."""
    d = x[..., 1:, :] - x[..., :1, :]
    return np.sqrt(np.sum(d * d, axis=(-2, -1)))


SETTLE_LEVEL = 1e-2


def settle_time(err: np.ndarray, h: float, level: float = SETTLE_LEVEL) -> float | None:
    """First time from which ``err`` (one value per step) stays below ``level``; None if never."""
    above = np.flatnonzero(np.asarray(err) >= level)
    if above.size == 0:
        return 0.0
    if above[-1] == len(err) - 1:
        return None
    return float((above[-1] + 1) * h)


def summarize(event_steps: list[list[int]], h: float, x_final: np.ndarray,
              handshake_messages: int) -> dict:
    """The keys ``simulate --json`` and ``summary.json`` share."""
    events = [len(e) for e in event_steps]
    mins = []
    for steps in event_steps:
        times = [0] + list(steps)
        gaps = np.diff(times)
        mins.append(float(gaps.min() * h) if len(gaps) else None)
    return {
        "events": events,
        "events_total": int(sum(events)),
        "min_inter_event": mins,
        "consensus_error_final": float(consensus_error(x_final)),
        "messages": int(sum(events) + len(events)),
        "handshake_messages": handshake_messages,
    }


def run_handshake(model: Model) -> tuple[list[np.ndarray], int]:
    """Synchronous relay rounds over the in-memory bus; returns ``thetahat_i(0)`` and messages."""
    sc = model.scenario
    rounds = handshake_rounds(model.adj, sc.init, model.has_theta)
    agents = [Handshake(model.adj, i + 1, sc.x0[i], rounds) for i in range(model.N)]
    sent = 0
    while not all(a.done for a in agents):
        msgs = [a.message() for a in agents]
        sent += len(msgs)
        for msg in msgs:
            for i in sc.graph.out_neighbours(msg.agent - 1):
                agents[i].receive(msg)
        for a in agents:
            a.advance()
    return [a.theta for a in agents], sent


class Reference:
    """The reference run of one scenario.

    Parameters
    ----------
    scenario : Scenario
        What to run.
    latency : int
        Extra bus latency in steps (0: on time); used to test late records.
    """

    def __init__(self, scenario: Scenario, latency: int = 0) -> None:
        self.model = Model(scenario)
        self.scenario = self.model.scenario
        self.latency = latency

    def run(self, progress: Callable[[int], None] | None = None) -> tuple[dict, Trace]:
        """Run to the horizon; return the summary dict and the trace.

        ``progress``, if given, is called with 1 after every step (a progress bar's advance).
        """
        with one_blas_thread():
            return self._run(progress)

    def _run(self, progress: Callable[[int], None] | None) -> tuple[dict, Trace]:
        sc, model = self.scenario, self.model
        N, n, S = model.N, model.n, sc.run.steps
        cores = [AgentCore(model, i + 1) for i in range(N)]
        thetas, hs_msgs = run_handshake(model)
        initial = [c.initial_record(th if model.has_theta else None) for c, th in zip(cores, thetas)]
        for rec in initial:
            for i in sc.graph.out_neighbours(rec.agent - 1):
                cores[i].receive_initial(rec)
        for c in cores:
            c.begin()
        bus = Bus(sc.graph.out_neighbours, self.latency)
        x = np.zeros((S + 1, N, n))
        en = np.zeros((S + 1, N))
        thr = np.zeros(S + 1)
        x[0] = sc.x0
        thr[0] = model.threshold(0)
        for s in range(1, S + 1):
            for c in cores:
                rec = c.advance()
                if rec is not None:
                    bus.publish(rec)
            self._deliver(bus.due(s), cores)
            for i, c in enumerate(cores):
                c.control()
                x[s, i] = c.x
                en[s, i] = c.error_norm
            thr[s] = cores[0].threshold
            if progress is not None:
                progress(1)
        steps = [c.counters.event_steps for c in cores]
        summary = summarize(steps, sc.run.h, x[S], hs_msgs)
        summary["late_records"] = [c.counters.late for c in cores]
        trace = Trace(np.arange(S + 1) * sc.run.h, x, en, thr, steps)
        self.cores = cores
        return summary, trace

    @staticmethod
    def _deliver(items: list[tuple[int, Record]], cores: list[AgentCore]) -> None:
        for i, rec in items:
            cores[i].receive(rec)


def simulate(scenario: Scenario, latency: int = 0,
             progress: Callable[[int], None] | None = None) -> tuple[dict, Trace]:
    """Shorthand for ``Reference(scenario, latency).run(progress)``."""
    return Reference(scenario, latency).run(progress)
