"""Random directed graphs with a directed spanning tree, for benches and tests."""

from __future__ import annotations

import numpy as np


def random_digraph(N: int, rng: np.random.Generator, p: float | None = None,
                   weights: tuple[float, float] = (1.0, 1.0)) -> np.ndarray:
    """Adjacency (``a_ij > 0``: i receives from j) with a spanning tree rooted at agent 1.

    Parameters
    ----------
    N : int
        Number of agents.
    rng : numpy.random.Generator
        Source of randomness.
    p : float, optional
        Probability of each extra edge; default ``2 / N`` (about 3 in-neighbours each).
    weights : (low, high)
        Edge weights are uniform in this range.
    """
    p = 2.0 / N if p is None else p
    adj = (rng.random((N, N)) < p) * rng.uniform(*weights, (N, N))
    np.fill_diagonal(adj, 0.0)
    for i in range(1, N):  # a random tree: i receives from an earlier agent
        adj[i, rng.integers(0, i)] = rng.uniform(*weights)
    return adj
