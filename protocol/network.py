"""Records and predictors as network vectors: one map for every agent, looked up ahead.

The record of agent j, ``zeta_j = [x_j; theta_j]`` with ``theta_jp = x_j - x_p``, is
the same information as a *network vector* ``X`` (N n entries, a predicted state for
every agent): ``X_j = x_j``, ``X_p = x_j - theta_jp``. The predicted differences are
closed under the protocol, so every record and every ``thetahat_i`` evolves by ONE map
of the whole network: ``F = expm((I_N kron A + L kron BK) h)`` for ``predictor`` and
``F = I_N kron Ad + L kron Bd K`` for the sampled-data rules, whereas ``expm(M_j h)``
and ``expm(Omega_j h)`` are that map seen in agent j's coordinates
(tests/test_maths.py checks the residual). Under the zero-input rules a record is
``x_j`` alone and ``F = expm(A h)``.

A receiver needs only ``xhat_j``: the next ``K`` steps of it are one product of a
block of the precomputed rows ``[E_j F; ...; E_j F^R]`` (``R``, the reach, a multiple of
``K``) with the record's ``X`` (:class:`Track`), so a track is moved to its next block by a
small product and not by ``F^K`` (docs/design.md section 2); a state-only record is simply
iterated. For a small n the looked-up ``xhat_j`` of a predictor rule are
lists of floats (protocol/stepmaths.py says why).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm

from protocol.stepmaths import uses_floats
from protocol.threads import one_blas_thread

# bytes of look-ahead rows for all N agents together (the reference holds all of them,
# an agent only its own and its in-neighbours')
AHEAD_BUDGET = 160 * 2**20
AHEAD_MAX = 64
# bytes of the map's powers made ahead of a run (NetworkMap.warm)
POWERS_BUDGET = 64 * 2**20
# bytes of the rows of all N agents beyond the first block (the reach, NetworkMap.R), and the
# reach at most, in blocks of K: a move costs a K n x N n product instead of F^K X (an N n x N n
# one, 320 KB of matrix at N = 100), and F^R X is made once every R steps of a record's life
REACH_BUDGET = 96 * 2**20
REACH_BLOCKS = 16


def ahead_steps(N: int, size: int, n: int, steps: int, readers: float,
                budget: int = AHEAD_BUDGET) -> int:
    """Look-ahead ``K``, a power of two: near ``sqrt(readers steps / n)``, within
    ``AHEAD_MAX`` and within ``budget`` bytes for the rows of N agents (``N K n size`` floats).

    Agent j's rows cost ``K n size^2`` once (in the reference, once for all ``readers`` of
    its records: j itself and its out-neighbours); each reader advances the record by
    ``size^2`` every K steps: over ``steps`` steps the sum is least at
    ``K = sqrt(readers steps / n)``.
    """
    target = max(1.0, np.sqrt(readers * steps / n))
    k = 1
    while (2 * k <= AHEAD_MAX and 2 * k <= target * np.sqrt(2)
           and N * 2 * k * n * size * 8 <= budget):
        k *= 2
    return k


def reach_steps(N: int, size: int, n: int, K: int, steps: int,
                budget: int = REACH_BUDGET) -> int:
    """Reach ``R``: ``K`` times a power of two, up to :data:`REACH_BLOCKS` blocks, no more than
    the run needs (``steps``), within ``budget`` bytes for the rows of N agents (``N R n size``
    floats; K itself is always allowed)."""
    r = K
    while (2 * r <= K * REACH_BLOCKS and r < steps
           and N * 2 * r * n * size * 8 <= budget):
        r *= 2
    return r


class NetworkMap:
    """The one-step map ``F`` of network vectors, its powers and look-ahead rows.

    Parameters
    ----------
    A, BK : ndarray
        The loop's pair: ``(A, BK)`` (continuous) or ``(Ad, Bd K)`` (``discrete``).
    lap : ndarray or None
        Laplacian ``L``; None for records without ``thetahat`` (state only).
    h : float
        Step.
    discrete : bool
        Whether ``(A, BK)`` is already the one-step pair.
    steps : int
        Steps of the run (chooses the look-ahead).
    """

    def __init__(self, A: np.ndarray, BK: np.ndarray, lap: np.ndarray | None, h: float,
                 discrete: bool, steps: int) -> None:
        self.n = A.shape[0]
        self.N = 1 if lap is None else lap.shape[0]
        self.with_theta = lap is not None
        if lap is None:
            self.F = A if discrete else expm(A * h)
        elif discrete:
            self.F = np.kron(np.eye(self.N), A) + np.kron(lap, BK)
        else:
            self.F = expm((np.kron(np.eye(self.N), A) + np.kron(lap, BK)) * h)
        self.size = self.F.shape[0]
        # xhat_j as Python floats (the quiet step's vectors, protocol/stepmaths.py)
        self.floats = uses_floats(self.n, self.with_theta)
        readers = 1.0 if lap is None else 1.0 + np.count_nonzero(lap - np.diag(np.diag(lap))) / self.N
        self.K = ahead_steps(self.N, self.size, self.n, steps, readers)
        self.R = reach_steps(self.N, self.size, self.n, self.K, steps)
        self.steps = steps
        self._powers = [self.F]
        self._rows: dict[int, np.ndarray] = {}

    # ---- powers -----------------------------------------------------------------
    def power(self, m: int) -> np.ndarray:
        """``F^(2^m)``, by repeated squaring (the same products in every process)."""
        if len(self._powers) <= m:
            with one_blas_thread():
                while len(self._powers) <= m:
                    last = self._powers[-1]
                    self._powers.append(last @ last)
        return self._powers[m]

    def advance(self, X: np.ndarray, steps: int) -> np.ndarray:
        """``F^steps X`` with one product per set bit of ``steps``."""
        m = 0
        while steps:
            if steps & 1:
                X = self.power(m) @ X
            steps >>= 1
            m += 1
        return X

    def warm(self, js, every_power: bool = False) -> None:
        """Compute now what the steps will read: ``F^K`` (a block's advance) and the
        look-ahead rows of agents ``js``; otherwise the first block boundary of a run pays a
        squaring of the network map, in every agent at nearly the same step.

        ``every_power``: also every ``F^(2^m)`` up to the run's length, within
        :data:`POWERS_BUDGET` (the fork server, once for all its agents): ``thetahat_i`` is
        advanced over the steps since its last touch, which can be hundreds, and a squaring
        made during the run (an (N n)^3 product, milliseconds at N = 100) is a missed step."""
        if self.with_theta:
            self.power(self.K.bit_length() - 1)
            for j in js:
                self.rows(j)
            if every_power:
                top = max(1, self.steps).bit_length() - 1
                while len(self._powers) <= top and \
                        (len(self._powers) + 1) * self.F.nbytes <= POWERS_BUDGET:
                    self.power(len(self._powers))

    # ---- look-ahead ---------------------------------------------------------------
    def slot(self, j: int) -> slice:
        """Rows of agent j's predicted state inside a network vector."""
        b = j * self.n if self.with_theta else 0
        return slice(b, b + self.n)

    def rows(self, j: int) -> np.ndarray:
        """``[E_j F; E_j F^2; ...; E_j F^R]`` (R n x size), by doubling, cached; its first K
        blocks are the look-ahead of a record's first block."""
        if j not in self._rows:
            r = self.F[self.slot(j)]
            with one_blas_thread():
                for m in range(self.R.bit_length() - 1):
                    r = np.vstack([r, r @ self.power(m)])
            self._rows[j] = r
        return self._rows[j]

    # ---- coordinates ----------------------------------------------------------------
    def from_record(self, j: int, x: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """The network vector of agent j's record ``[x; theta]``."""
        if not self.with_theta:
            return np.array(x, dtype=float)
        X = np.empty((self.N, self.n))
        X[j] = x
        # the blocks p != j in order: those before j, then those after (slices, not an index)
        diff = np.subtract(x, np.reshape(theta, (self.N - 1, self.n)))
        X[:j], X[j + 1:] = diff[:j], diff[j:]
        return X.ravel()

    def ahead(self, j: int, X: np.ndarray, d: int = 0) -> "np.ndarray | list":
        """``xhat_j`` at steps ``d + 1 .. d + K`` after the network vector ``X``, row by row
        (``d + K <= R``)."""
        n = self.n
        a = (self.rows(j)[d * n:(d + self.K) * n] @ X).reshape(self.K, n)
        return a.tolist() if self.floats else a

    def theta_of(self, j: int, X: np.ndarray) -> np.ndarray:
        """Agent j's ``theta`` from a network vector: ``X_j - X_p`` over p != j."""
        Xm = X.reshape(self.N, self.n)
        theta = np.empty((self.N - 1, self.n))
        np.subtract(Xm[j], Xm[:j], out=theta[:j])
        np.subtract(Xm[j], Xm[j + 1:], out=theta[j:])
        return theta.ravel()


@dataclass
class Track:
    """The prediction of one record: ``xhat_j`` at any step from its stamp on.

    ``X`` is the network vector at step ``origin``: the stamp, or a step the track was moved
    to once it outgrew the reach (``R`` steps of rows). ``ahead`` holds ``xhat_j`` at
    ``base + 1 .. end``, a block up to the next boundary (a step ``t`` with
    ``t = phase mod K``), one block of the rows times ``X``. Boundaries depend only on the stamp
    and the phase, and where ``X`` is moved only on the reach, so a record gives the same
    predictions whenever it arrives; a phase per (receiver, sender) spreads the moves of an
    agent's records over the K steps (all records of t = 0 would otherwise move at the same
    steps).
    """

    j: int
    base: int
    end: int
    X: np.ndarray | list
    ahead: np.ndarray | list | None
    origin: int
    # (end, the track of the next block): a plan dropped by a record is planned again over
    # the same block boundaries, and the move (the look-ahead product) need not be made
    # twice; not part of the state (nor of a checkpoint)
    _next: tuple[int, Track] | None = field(default=None, compare=False, repr=False)

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "_next"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.__dict__.setdefault("origin", self.base)  # a track pickled with X at its base
        self._next = None

    @classmethod
    def start(cls, net: NetworkMap, j: int, step: int, X: np.ndarray, phase: int = 0) -> "Track":
        if not net.with_theta:
            return cls(j, step, step, X, None, step)
        end = step + (phase - step - 1) % net.K + 1
        return cls(j, step, end, X, net.ahead(j, X), step)

    def following(self, net: NetworkMap) -> "Track":
        """The track :meth:`at` moves this one to at step ``end + 1`` (the next block), as a
        new track: this one is left as it is (a plan that may be dropped reads ahead)."""
        cached = self._next
        if cached is not None and cached[0] == self.end:
            return cached[1]
        # the constructor, not dataclasses.replace (which reads the fields each call): a plan
        # moves a track this way every K steps
        nxt = Track(self.j, self.base, self.end, self.X, self.ahead, self.origin)
        nxt.at(net, self.end + 1)
        self._next = (self.end, nxt)
        return nxt

    def at(self, net: NetworkMap, s: int) -> "np.ndarray | list":
        """``xhat_j`` at step ``s >= base`` (a list of floats for a small n)."""
        d = s - self.base
        if self.ahead is None:
            # a state-only record costs an n x n product a step: iterate it, as a step would
            if d:
                X, F = self.X, net.F
                for _ in range(d):
                    X = F @ X
                self.X, self.base = X, s
            return self.X
        if 0 < d and s <= self.end:
            return self.ahead[d - 1]
        if d == 0:  # X's own step, or a boundary read again (the last row of the block before)
            n, r = net.n, s - self.origin
            own = self.X[net.slot(self.j)] if r == 0 else net.rows(self.j)[(r - 1) * n:r * n] @ self.X
            return own.tolist() if net.floats else own
        # past the block: to the last boundary before s
        K, R = net.K, net.R
        base = self.end + (s - self.end - 1) // K * K
        while base + K - self.origin > R:
            # X moved to the first boundary whose block leaves the reach: the same steps
            # whether the track is read every step or jumps (the same products, the same bits)
            first = self.origin + R - K + 1
            to = first + (self.end - first) % K
            self.X, self.origin = net.advance(self.X, to - self.origin), to
        self.base, self.end = base, base + K
        self.ahead = net.ahead(self.j, self.X, base - self.origin)
        return self.ahead[s - base - 1]
