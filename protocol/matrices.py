"""The paper's matrices: ``Omega_i`` (8), ``Pi`` (20), ``M_i`` and discretisations.

Indices are 0-based here; the paper's agent ``i`` is index ``i - 1``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.linalg import expm

from protocol.threads import one_blas_thread


@lru_cache(maxsize=4096)
def _others(N: int, i: int) -> np.ndarray:
    out = np.delete(np.arange(N), i)
    out.flags.writeable = False  # shared by every caller
    return out


def others(N: int, i: int) -> np.ndarray:
    """Indices ``p != i`` in ascending order: the block order of ``theta_i`` (read-only, made
    once per ``(N, i)``: every record received and sent indexes with it)."""
    return _others(int(N), int(i))


def hops(adj: np.ndarray, i: int | None = None) -> np.ndarray:
    """Path lengths along ``q -> j`` when ``a_qj > 0`` (to the agents upstream of q), from
    agent i (a vector) or, i None, from every agent (row q for agent q); ``inf`` where there
    is no path. Breadth first, one frontier product per level."""
    step = (adj > 0).astype(float)
    frontier = np.eye(adj.shape[0]) if i is None else np.eye(adj.shape[0])[i]
    dist = np.where(frontier > 0, 0.0, np.inf)
    level = 0
    with one_blas_thread():
        while frontier.any():
            level += 1
            reached = (frontier @ step > 0) & np.isinf(dist)
            dist[reached] = level
            frontier = reached.astype(float)
    return dist


def block_of(i: int, p: int) -> int:
    """Position of agent p's block inside ``theta_i`` (p != i)."""
    if p == i:
        raise ValueError("theta_i has no block for agent i itself")
    return p if p < i else p - 1


def coupling(adj: np.ndarray, i: int) -> np.ndarray:
    """``d_i + 1_{N-1} a_i* - A_i*``, the graph part of ``Omega_i``."""
    N = adj.shape[0]
    keep = others(N, i)
    lap_diag = adj.sum(axis=1)
    a_star = adj[i, keep]
    return np.diag(lap_diag[keep]) + np.outer(np.ones(N - 1), a_star) - adj[np.ix_(keep, keep)]


def omega(A: np.ndarray, BK: np.ndarray, adj: np.ndarray, i: int) -> np.ndarray:
    """``Omega_i = I_{N-1} kron A + (d_i + 1 a_i* - A_i*) kron BK`` (after (8)).

    With ``A, BK`` replaced by ``Ad, Bd K`` this is the one-step map of the
    sampled-data loop (the ``predictor-zoh`` rule).
    """
    N = adj.shape[0]
    return np.kron(np.eye(N - 1), A) + np.kron(coupling(adj, i), BK)


def pi_matrix(A: np.ndarray, BK: np.ndarray, adj: np.ndarray) -> np.ndarray:
    """``Pi = I_{N-1} kron A + (L_22 + 1 a_1*) kron BK`` (after (20))."""
    N = adj.shape[0]
    lap = np.diag(adj.sum(axis=1)) - adj
    graph = lap[1:, 1:] + np.outer(np.ones(N - 1), adj[0, 1:])
    return np.kron(np.eye(N - 1), A) + np.kron(graph, BK)


def selector(adj: np.ndarray, i: int, n: int) -> np.ndarray:
    """``a_i* kron I_n``: maps ``theta_i`` to ``sum_j a_ij (x_i - x_j)``."""
    return np.kron(adj[i, others(adj.shape[0], i)][None, :], np.eye(n))


def m_matrix(A: np.ndarray, BK: np.ndarray, adj: np.ndarray, i: int,
             omega_i: np.ndarray | None = None) -> np.ndarray:
    """``M_i = [[A, BK (a_i* kron I_n)], [0, Omega_i]]``: the record's generator."""
    n = A.shape[0]
    om = omega(A, BK, adj, i) if omega_i is None else omega_i
    size = om.shape[0]
    top = np.hstack([A, BK @ selector(adj, i, n)])
    bottom = np.hstack([np.zeros((size, n)), om])
    return np.vstack([top, bottom])


def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold pair ``(Ad, Bd)`` from one expm of the block matrix."""
    n, m = B.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = A
    big[:n, n:] = B
    phi = expm(big * h)
    return phi[:n, :n], phi[:n, n:]


def closed_loop_eigs(A: np.ndarray, BK: np.ndarray, lambdas: np.ndarray) -> list[np.ndarray]:
    """Eigenvalues of every ``A + lambda_k BK``."""
    return [np.linalg.eigvals(A + lam * BK) for lam in lambdas]


def nonzero_laplacian_eigs(adj: np.ndarray) -> np.ndarray:
    """The N-1 eigenvalues of L other than (the one closest to) zero."""
    lap = np.diag(adj.sum(axis=1)) - adj
    eigs = np.linalg.eigvals(lap)
    drop = int(np.argmin(np.abs(eigs)))
    return np.delete(eigs, drop)
