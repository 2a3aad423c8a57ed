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


def random_scenario_text(N: int, T: float, seed: int = 1, c1: float = 0.6,
                         alpha: float = 0.05) -> str:
    """A scenario file: the paper's oscillator on a random digraph of ``N`` agents, K designed,
    the threshold ``c1 exp(-alpha t)`` (the default 0.6 has no event in the first seconds)."""
    rng = np.random.default_rng(seed)
    adj = random_digraph(N, rng)
    lap = np.diag(adj.sum(1)) - adj
    rows = ",\n  ".join("[" + ", ".join(f"{v:g}" for v in r) + "]" for r in lap)
    x0 = ", ".join(f"[{a:.3f}, {b:.3f}]" for a, b in rng.uniform(-1, 1, (N, 2)))
    return (f'name = "random{N}"\n[system]\nA = [[0.0, 1.0], [-1.0, 0.0]]\nB = [[1.0], [1.0]]\n'
            f"[graph]\nlaplacian = [\n  {rows}\n]\n[agents]\nx0 = [{x0}]\n"
            f"[trigger]\nc1 = {c1}\nalpha = {alpha}\n[run]\nh = 0.01\nT = {T}\n")
