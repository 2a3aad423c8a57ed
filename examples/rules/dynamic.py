"""A dynamic trigger in the style of Girard (IEEE TAC 60(7), 2015): an internal variable eta.

The static rule fires when ``||e_i|| >= thr(t)`` (``thr = c0 + c1 exp(-alpha t)``, the
scenario's). Girard's dynamic rule lets agent i spend the margin it saved: with
``margin = thr^2 - ||e_i||^2`` (>= 0 while the static rule is quiet), eta follows

    eta' = -lam eta + margin,        eta(0) = eta0 >= 0,

and i fires when ``eta + theta margin <= 0``: later than the static rule (eta >= 0), and the
same rule when ``eta0 = 0`` and theta is large. Here eta is stepped at the boundaries (explicit
Euler, step h, held at 0 from below), and it is the rule's memory: each agent keeps its own,
it survives the agent's events, and it is checkpointed with the core.

Prediction: a parameter, by default zero-input (``xhat_j = expm(A (t - tau_j)) x_j``), the
classic event-triggered setting the dynamic trigger was proposed for.

    [trigger]
    rule = "examples.rules.dynamic:DynamicThreshold"   # or "dynamic:DynamicThreshold" beside it
    [trigger.params]
    lam = 1.0
    theta = 1.0
"""

from __future__ import annotations

from protocol.rules import Boundary, Param, Rule, prediction_param


class DynamicThreshold(Rule):
    """Girard-style dynamic trigger on the scenario's threshold."""

    params = {
        "eta0": Param(float, 0.0, minimum=0.0, help="eta at t = 0"),
        "lam": Param(float, 1.0, above=0.0, help="decay rate of eta, 1/s"),
        "theta": Param(float, 1.0, above=0.0, help="weight of the margin in the firing test"),
        "prediction": prediction_param("zero-input"),
    }

    def start(self, agent: int, N: int) -> float:
        return self.eta0

    def fires(self, b: Boundary, eta: float) -> tuple[bool, float]:
        margin = b.threshold * b.threshold - b.error * b.error
        fire = eta + self.theta * margin <= 0.0
        return fire, max(0.0, eta + b.h * (margin - self.lam * eta))
