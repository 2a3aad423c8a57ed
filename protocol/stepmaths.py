"""The arithmetic of a quiet step (plant, trigger error, control), in Python floats for small n.

Why floats: an agent sleeps between steps, and on wake-up every numpy call finds caches cold
and costs several microseconds of overhead whatever its size (bench/agent_step.py --cold); a
2-state agent's step was a dozen such calls for a few dozen flops. For ``n <= SMALL_N`` the
step's vectors are lists of floats and its products plain loops; above it numpy wins and the
vectors are arrays. Both the reference and the agents run the same core, hence the same
arithmetic: the network stays bit-identical to the reference. Events, arrivals, replays and
``thetahat_i`` stay in numpy (rare, and where the sizes are). Against numpy (BLAS sums with
fused multiply-adds) the states differ in the last bits; every scenario file under every rule
keeps its event counts (docs/choices.md).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from protocol.unrolled import unrolled

# largest state dimension stepped in Python floats (n (n + m) multiply-adds a step: beyond a
# few states numpy's per-call overhead is the smaller cost)
SMALL_N = 4


def uses_floats(n: int, with_theta: bool) -> bool:
    """Whether the quiet step of an n-state model is done in Python floats.

    Only under the predictor rules (records with ``theta``): the state-only rules
    (``zero-input``, ``periodic``) are the paper's baselines, and ``zero-input``'s events
    (an open-loop ``xhat`` crossing its threshold) move with the last bits of the arithmetic
    (scenarios/ring10.toml in floats: +-1 event for 7 of its 10 agents), so they keep numpy's
    arithmetic and the figures they were compared by, bit for bit.
    """
    return with_theta and n <= SMALL_N


def norm(v: Sequence[float]) -> float:
    """Euclidean norm, the squares summed left to right."""
    acc = 0.0
    for c in v:
        acc += c * c
    return math.sqrt(acc)


def matvec(M: Sequence[Sequence[float]], v: Sequence[float]) -> list[float]:
    """``M v`` for a matrix as rows of floats, summed left to right (deterministic)."""
    out = []
    for row in M:
        acc = 0.0
        for a, b in zip(row, v):
            acc += a * b
        out.append(acc)
    return out


class FloatStep:
    """The quiet step on lists of floats (``n <= SMALL_N``).

    Parameters
    ----------
    Ad, Bd, K : ndarray
        Sampled plant and gain.
    error_map : ndarray or None
        What the trigger measures ``e`` through (``predictor-rebase``), else the identity.
    """

    floats = True

    def __init__(self, Ad: np.ndarray, Bd: np.ndarray, K: np.ndarray,
                 error_map: np.ndarray | None) -> None:
        self.Ad, self.Bd, self.K = Ad.tolist(), Bd.tolist(), K.tolist()
        self.AB = list(zip(self.Ad, self.Bd))
        self.E = None if error_map is None else error_map.tolist()
        # the same three operations as straight-line code with the matrices inlined
        # (unrolled.py): the very same products and sums in the same order, a third of the
        # time of the loops below; these methods stay as their definition
        fast = unrolled(self.Ad, self.Bd, self.K, self.E is None)
        if fast is not None:
            self.plant, self.control = fast["plant"], fast["control"]
            if "error" in fast:
                self.error = fast["error"]

    @staticmethod
    def vector(v) -> list[float]:
        """A vector of the step (``x_i``, ``u_i``) from any array-like."""
        return [float(c) for c in np.ravel(v)]

    @staticmethod
    def rows(M: np.ndarray) -> list:
        """The rows of ``M`` as vectors of the step (drawn noise)."""
        return M.tolist()

    def plant(self, x: list[float], u: list[float], z: list[float] | None, scale: float) -> list[float]:
        """``Ad x + Bd u`` (+ ``scale z``): ``(Ad x)_r + (Bd u)_r``, each summed left to right."""
        # one loop, no helper calls: each distinct piece of code costs microseconds cold
        out = []
        for r, (ra, rb) in enumerate(self.AB):
            ax = 0.0
            for a, v in zip(ra, x):
                ax += a * v
            bu = 0.0
            for b, w in zip(rb, u):
                bu += b * w
            xr = ax + bu
            if z is not None:
                xr += scale * z[r]
            out.append(xr)
        return out

    def error(self, xhat: list[float], x: list[float]) -> float:
        """``||e||`` (or ``||E e||``) of ``e = xhat - x``, as Model.trigger_error defines it."""
        if self.E is not None:
            return norm(matvec(self.E, [a - b for a, b in zip(xhat, x)]))
        acc = 0.0
        for a, b in zip(xhat, x):
            acc += (a - b) * (a - b)
        return math.sqrt(acc)

    def control(self, degree: float, own: list[float], others) -> list[float]:
        """``K (degree xhat_i - sum_j a_ij xhat_j)``; ``others``: pairs ``(a_ij, xhat_j)``."""
        acc = [degree * c for c in own]
        for a, xj in others:
            for c, d in enumerate(xj):
                acc[c] -= a * d
        return matvec(self.K, acc)


class ArrayStep:
    """The same step on numpy arrays (``n > SMALL_N``)."""

    floats = False

    def __init__(self, Ad: np.ndarray, Bd: np.ndarray, K: np.ndarray,
                 error_map: np.ndarray | None) -> None:
        self.Ad, self.Bd, self.K, self.E = Ad, Bd, K, error_map

    @staticmethod
    def vector(v) -> np.ndarray:
        return np.array(v, dtype=float).ravel()

    @staticmethod
    def rows(M: np.ndarray) -> list:
        return list(M)

    def plant(self, x: np.ndarray, u: np.ndarray, z: np.ndarray | None, scale: float) -> np.ndarray:
        # ndarray.dot: the same BLAS product as @ with a third of its call overhead
        x = self.Ad.dot(x) + self.Bd.dot(u)
        return x if z is None else x + scale * z

    def error(self, xhat: np.ndarray, x: np.ndarray) -> float:
        e = xhat - x
        if self.E is not None:
            e = self.E @ e
        return math.sqrt(float(e.dot(e)))

    def control(self, degree: float, own: np.ndarray, others) -> np.ndarray:
        acc = degree * own
        for a, xj in others:
            acc = acc - a * xj
        return self.K.dot(acc)


def step_maths(Ad: np.ndarray, Bd: np.ndarray, K: np.ndarray, error_map: np.ndarray | None,
               floats: bool) -> FloatStep | ArrayStep:
    """The step's arithmetic; ``floats``: :func:`uses_floats`, as the network map decided."""
    return (FloatStep if floats else ArrayStep)(Ad, Bd, K, error_map)
