import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "scenarios"


@pytest.fixture
def paper():
    from protocol.scenario import load

    return load(SCENARIOS / "paper.toml")


def random_graph(N: int, rng: np.random.Generator, p: float = 0.3) -> np.ndarray:
    """A weighted digraph with a directed spanning tree rooted at 0."""
    adj = (rng.random((N, N)) < p) * rng.uniform(0.5, 2.0, (N, N))
    np.fill_diagonal(adj, 0.0)
    for i in range(1, N):  # a random tree: i receives from an earlier node
        adj[i, rng.integers(0, i)] = rng.uniform(0.5, 2.0)
    return adj


def etcnet(*args: str, timeout: float = 120, **kw) -> subprocess.CompletedProcess:
    """Run the CLI as a user would, in a subprocess."""
    return subprocess.run([sys.executable, "-m", "supervisor", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=REPO, env={**os.environ, "PYTHONUNBUFFERED": "1"}, **kw)
