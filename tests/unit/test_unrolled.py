"""The unrolled quiet step (protocol/unrolled.py) is bit for bit the loops of FloatStep."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from protocol.stepmaths import FloatStep
from protocol.unrolled import unrolled


def bits(values) -> list[bytes]:
    return [struct.pack("<d", v) for v in values]


@pytest.mark.parametrize("n,m", [(1, 1), (2, 1), (2, 2), (3, 1), (4, 3), (2, 0)])
def test_same_bits_as_the_loops(n: int, m: int) -> None:
    rng = np.random.default_rng(n * 10 + m)
    Ad, Bd, K = rng.normal(size=(n, n)), rng.normal(size=(n, m)), rng.normal(size=(m, n))
    Ad[0, 0] = -0.0  # a signed zero must stay one
    loops, fast = FloatStep(Ad, Bd, K, None), unrolled(Ad.tolist(), Bd.tolist(), K.tolist(), True)
    assert fast is not None
    for _ in range(200):
        x, u, z = (rng.normal(size=k).tolist() for k in (n, m, n))
        xhat = rng.normal(size=n).tolist()
        others = [(float(a), rng.normal(size=n).tolist()) for a in rng.uniform(0, 2, size=3)]
        for noise in (None, z):
            assert bits(fast["plant"](x, u, noise, 0.3)) == bits(FloatStep.plant(loops, x, u, noise, 0.3))
        assert bits([fast["error"](xhat, x)]) == bits([FloatStep.error(loops, xhat, x)])
        assert bits(fast["control"](1.7, xhat, others)) == bits(FloatStep.control(loops, 1.7, xhat, others))


def test_the_step_uses_it_and_keeps_the_mapped_error() -> None:
    Ad, Bd, K = np.eye(2), np.ones((2, 1)), np.ones((1, 2))
    plain, mapped = FloatStep(Ad, Bd, K, None), FloatStep(Ad, Bd, K, np.eye(2) * 2)
    assert plain.plant.__code__.co_filename == "<protocol.unrolled>"
    assert plain.error.__code__.co_filename == "<protocol.unrolled>"
    # an error through E keeps the loops (the predictor-rebase rule)
    assert mapped.error.__func__ is FloatStep.error
    assert mapped.error([1.0, 0.0], [0.0, 0.0]) == 2.0
