"""The prediction model of each trigger rule: one-step maps of records and predictor.

A record of agent j is the vector ``zeta_j``: ``[x_j; thetahat_j]`` under the
predictor rules, ``[x_j]`` under the zero-input rules. Its prediction one step
ahead is ``record_step(j) @ zeta_j``; the predictor ``thetahat_i`` advances by
``theta_step(i)``. Every map is exact: an ``expm`` of the paper's generator,
or for ``predictor-zoh`` and ``predictor-rebase`` the sampled-data loop itself.
The cores run all of them as one map of network vectors, ``net``
(protocol/network.py); ``record_step`` and ``theta_step`` are the paper's form of it,
kept for the tests that check the two agree. Which map a rule uses is its ``prediction``
(protocol/rules.py).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from protocol.design import resolve_gain
from protocol.fingerprint import fingerprint, fingerprint_parts
from protocol.matrices import m_matrix, omega, zoh
from protocol.network import NetworkMap
from protocol.scenario import Scenario
from protocol.threads import one_blas_thread

# prediction models advanced by a one-step map as it is (the sampled-data loop, Ad and Bd K;
# a held state, the identity), not by the expm of a generator
DISCRETE = ("sampled", "none")


# models built ahead, by fingerprint: filled only by prebuild() (agent/forkserver.py)
_PREBUILT: dict[str, "Model"] = {}


def prebuild(scenario: Scenario) -> None:
    """Build ``scenario``'s model now: every later ``Model`` of a scenario with the same
    fingerprint in this process, or in a process forked from it, starts from its matrices."""
    key = fingerprint(scenario)
    if key not in _PREBUILT:
        _PREBUILT[key] = model = Model(scenario)
        model.net.warm(range(model.N), every_power=True)  # shared by every agent forked after this


class Model:
    """Matrices one scenario needs, computed once per agent and cached.

    Parameters
    ----------
    scenario : Scenario
        The scenario; ``K`` is designed here when the file omits it.
    """

    def __init__(self, scenario: Scenario) -> None:
        # the scenario's fingerprint (with rule and init): the key of a prebuilt model, and
        # what an agent compares with its supervisor's at the handshake (and its parts, which
        # the supervisor's refusal names)
        self.hash, self.parts = fingerprint_parts(scenario)
        built = _PREBUILT.get(self.hash) if _PREBUILT else None
        if built is not None:
            # the same matrices, computed once before this process was forked; own lazy caches
            self.__dict__.update(built.__dict__, _record={}, _theta={},
                                 _threshold=dict(built._threshold))
            return
        with one_blas_thread():
            self._build(scenario)

    def _build(self, scenario: Scenario) -> None:
        sc = resolve_gain(scenario)
        self.scenario = sc
        self.A, self.B, self.K = sc.system.A, sc.system.B, sc.system.K
        self.BK = self.B @ self.K
        self.adj = sc.graph.adjacency
        self.N, self.n, self.m = sc.N, sc.n, sc.system.m
        self.h = sc.run.h
        self.rule = sc.trigger.instance
        self.prediction = self.rule.prediction
        self.Ad, self.Bd = zoh(self.A, self.B, self.h)
        self._record: dict[int, np.ndarray] = {}
        self._theta: dict[int, np.ndarray] = {}
        # one value per step, shared by the agents; the run's steps at once (one np.exp for
        # all, the same bits as one per step): an agent's step then makes no numpy call for it
        tr, steps = sc.trigger, np.arange(sc.run.steps + 1)
        self._threshold: dict[int, float] = dict(enumerate(
            (tr.c0 + tr.c1 * np.exp(-tr.alpha * steps * self.h)).tolist()))
        # the error reaches the loop only through K e_i: trigger on it, scaled by the
        # spectral norm so that c0, c1 keep the units of ||e_i||
        self.rebase = self.rule.rebase
        input_error = self.rule.error == "input"
        self.error_map = self.K / np.linalg.norm(self.K, 2) if input_error else None
        lap = sc.graph.laplacian if self.has_theta else None
        self.net = NetworkMap(*self._pair(), lap, self.h,
                              discrete=self.prediction in DISCRETE, steps=sc.run.steps)

    @property
    def has_theta(self) -> bool:
        """Whether records carry ``thetahat`` and agents run the predictor (9)."""
        return self.rule.carries_theta

    @property
    def theta_size(self) -> int:
        return (self.N - 1) * self.n if self.has_theta else 0

    def _pair(self) -> tuple[np.ndarray, np.ndarray]:
        if self.prediction == "sampled":
            return self.Ad, self.Bd @ self.K
        if self.prediction == "none":
            return np.eye(self.n), np.zeros_like(self.BK)  # the state held: F = I
        return self.A, self.BK

    def record_step(self, j: int) -> np.ndarray:
        """One-step map of agent j's record (0-based j)."""
        if j not in self._record:
            if not self.has_theta:
                self._record[j] = self.net.F
            elif self.prediction == "sampled":
                Ad, BdK = self._pair()
                self._record[j] = m_matrix(Ad, BdK, self.adj, j, self.theta_step(j))
            else:
                self._record[j] = expm(m_matrix(self.A, self.BK, self.adj, j) * self.h)
        return self._record[j]

    def theta_step(self, i: int) -> np.ndarray:
        """One-step map of ``thetahat_i``: ``expm(Omega_i h)`` or ``Omega_i^d``."""
        if i not in self._theta:
            if self.prediction == "sampled":
                self._theta[i] = omega(*self._pair(), self.adj, i)
            else:
                self._theta[i] = expm(omega(self.A, self.BK, self.adj, i) * self.h)
        return self._theta[i]

    def trigger_error(self, e: np.ndarray) -> float:
        """What the trigger compares with the threshold: ``||e_i||``, or under a rule whose
        ``error`` is ``"input"`` ``||K e_i|| / ||K||`` (spectral norm)."""
        # sqrt of the dot product is what np.linalg.norm computes, without its overhead
        if self.error_map is not None:
            e = self.error_map @ e
        return math.sqrt(float(e.dot(e)))

    def threshold(self, step: int) -> float:
        """Trigger threshold ``c0 + c1 exp(-alpha t)`` at boundary ``step``."""
        if step not in self._threshold:
            tr = self.scenario.trigger
            self._threshold[step] = tr.c0 + tr.c1 * float(np.exp(-tr.alpha * step * self.h))
        return self._threshold[step]
