"""BLAS threads: the protocol's matrices are computed on one thread in every process.

OpenBLAS gives different bits for the same product on one thread and on several
(measured here for 400 x 400 products), so the reference and every agent process build
their matrices under the same limit: one thread, which also suits products at most a
few thousand wide on a machine whose cores the agents share (4x faster than two threads
measured on two busy cores). Matrix-vector products, the per-step work, gave the same
bits either way.
"""

from __future__ import annotations

from functools import cache

import numpy  # noqa: F401  (loads numpy's BLAS before the controller looks for it)
import scipy.linalg  # noqa: F401  (and scipy's)
from threadpoolctl import ThreadpoolController


@cache
def _controller() -> ThreadpoolController:
    # finding the loaded libraries takes 0.3 ms; a limit on a known controller 14 us
    return ThreadpoolController()


def one_blas_thread():
    """Context manager: BLAS on one thread inside it."""
    return _controller().limit(limits=1, user_api="blas")
