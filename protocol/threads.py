"""BLAS threads: the protocol's matrices are computed on one thread in every process.

OpenBLAS gives different bits for the same product on one thread and on several
(measured here for 400 x 400 products), so the reference and every agent process build
their matrices under the same limit: one thread, which also suits products at most a
few thousand wide on a machine whose cores the agents share (4x faster than two threads
measured on two busy cores). Matrix-vector products, the per-step work, give the same
bits either way.
"""

from __future__ import annotations

from threadpoolctl import threadpool_limits


def one_blas_thread() -> threadpool_limits:
    """Context manager: BLAS on one thread inside it."""
    return threadpool_limits(limits=1, user_api="blas")
