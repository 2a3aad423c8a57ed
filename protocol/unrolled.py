"""The quiet step's float arithmetic (protocol/stepmaths.py ``FloatStep``) as straight-line code.

For a small n, each of ``plant``, ``error`` and ``control`` is a few dozen multiply-adds that the
loops of ``FloatStep`` spend most of their time iterating over; an agent plans up to 32 steps at
a time (protocol/core.py ``_plan``) and on this 2-core machine a 2-state ``plant`` took 5 us as a
loop. Here each is generated once per model as one function with the matrix entries inlined as
literals and every index unrolled, doing the *same* products and sums in the *same* order as the
loops (a sum starts at ``0.0`` as they do), so every result is bit for bit the loops' (the
reference and the network both run it; tests/unit/test_unrolled.py compares them).
"""

from __future__ import annotations

import math
import struct
from functools import lru_cache
from typing import Callable, Sequence

# entries of the matrices, inlined: a repr that does not read back to the very same double
# (never seen, but then the loops are kept)
_EXACT = struct.Struct("<d")


def _literal(v: float) -> str | None:
    text = repr(float(v))
    return text if _EXACT.pack(float(text)) == _EXACT.pack(float(v)) and math.isfinite(v) else None


def _row_sum(coeffs: Sequence[str], names: Sequence[str]) -> str:
    """``0.0 + c0*v0 + c1*v1 ...`` summed left to right, as ``acc = 0.0; acc += c*v``."""
    expr = "0.0"
    for c, v in zip(coeffs, names):
        expr = f"({expr} + {c} * {v})"
    return expr


def unrolled(Ad: list, Bd: list, K: list, plain_error: bool) -> dict[str, Callable] | None:
    """``plant``, ``control`` and (when the trigger error is plain) ``error`` for these matrices
    (rows of floats), or None if an entry cannot be inlined exactly. Compiled once per set of
    matrices (the reference makes one step per agent, all of the same model)."""
    return _compiled(*(tuple(map(tuple, M)) for M in (Ad, Bd, K)), plain_error)


@lru_cache(maxsize=64)
def _compiled(Ad: tuple, Bd: tuple, K: tuple, plain_error: bool) -> dict[str, Callable] | None:
    lit = [[_literal(v) for v in row] for M in (Ad, Bd, K) for row in M]
    if any(v is None for row in lit for v in row):
        return None
    n, m = len(Ad), len(Bd[0]) if Bd else 0
    A, B, G = lit[:n], lit[n:2 * n], lit[2 * n:]
    xs, us, cs = ([f"{p}{k}" for k in range(size)] for p, size in (("x", n), ("u", m), ("c", n)))
    lines = ["def plant(x, u, z, scale):",
             f"    {', '.join(xs)}, = x", *([f"    {', '.join(us)}, = u"] if m else [])]
    for r in range(n):
        # (Ad x)_r + (Bd u)_r, each from 0.0, as FloatStep.plant
        lines.append(f"    r{r} = {_row_sum(A[r], xs)} + {_row_sum(B[r], us)}")
    lines += ["    if z is not None:", *(f"        r{r} += scale * z[{r}]" for r in range(n)),
              f"    return [{', '.join(f'r{r}' for r in range(n))}]",
              "def control(degree, own, others):",
              f"    {', '.join(f'o{k}' for k in range(n))}, = own",
              *(f"    c{k} = degree * o{k}" for k in range(n)),
              "    for a, xj in others:",
              f"        {', '.join(f'd{k}' for k in range(n))}, = xj",
              *(f"        c{k} -= a * d{k}" for k in range(n)),
              f"    return [{', '.join(_row_sum(G[r], cs) for r in range(len(K)))}]"]
    if plain_error:
        # sum of (a - b) * (a - b) from 0.0, then the square root, as FloatStep.error
        lines += ["def error(xhat, x):",
                  f"    {', '.join(f'h{k}' for k in range(n))}, = xhat",
                  f"    {', '.join(xs)}, = x",
                  "    acc = 0.0",
                  *(f"    acc += (h{k} - x{k}) * (h{k} - x{k})" for k in range(n)),
                  "    return sqrt(acc)"]
    space: dict = {"sqrt": math.sqrt}
    exec(compile("\n".join(lines), "<protocol.unrolled>", "exec"), space)  # noqa: S102
    return {name: space[name] for name in ("plant", "control", "error") if name in space}
