"""A relative threshold: the error measured against the disagreement i sees, plus a floor.

Agent i fires when

    ||e_i|| >= thr(t) + sigma ||z_i||,     z_i = sum_j a_ij (xhat_i - xhat_j),

with ``thr = c0 + c1 exp(-alpha t)`` the scenario's threshold (its ``c0`` the floor that
keeps events apart under noise) and ``z_i`` what i's control acts on, from i's own
prediction and its predictions of its in-neighbours (the state-dependent part of Seyboth,
Dimarogonas, Johansson, Automatica 49, 2013, and of Garcia et al.): far from consensus the
threshold widens, near it the floor rules. ``sigma = 0`` is the static rule.

Its prediction model is a parameter (default ``sampled``: the sampled-data predictor of
``predictor-zoh``); the rule keeps no memory.

    [trigger]
    rule = "examples.rules.relative:RelativeThreshold"
    [trigger.params]
    sigma = 0.05
"""

from __future__ import annotations

import numpy as np

from protocol.rules import Boundary, Param, Rule, prediction_param


class RelativeThreshold(Rule):
    """Static threshold widened by ``sigma ||z_i||``."""

    params = {
        "sigma": Param(float, 0.05, minimum=0.0, help="weight of the disagreement ||z_i||"),
        "prediction": prediction_param("sampled"),
    }

    def fires(self, b: Boundary, memory: None) -> tuple[bool, None]:
        neighbours = b.neighbours  # made at each reading: read it once
        z = b.xhat * sum(a for _, a, _ in neighbours)
        for _, a, xj in neighbours:
            z -= a * xj
        return b.error >= b.threshold + self.sigma * float(np.linalg.norm(z)), memory
