"""Field checks for wire data: exact types, lengths and ranges, each failure a reason.

A check is a function ``(value, limits, name) -> value`` that returns the value as the
typed message holds it (reals as ``float``) or raises :class:`RejectError`. Limits that
depend on the receiver's run (``n``, ``N``, the step count, the clock) come from
:class:`Limits`; a check whose limit is unknown (None) skips that bound only.
"""

from __future__ import annotations

import math
import re
from typing import Any, Callable, Protocol

from protocol.errors import RejectError

# counters and sequence numbers: what msgpack carries as a signed 64-bit integer
COUNT_MAX = 2**63 - 1
# a wall-clock instant further than this from the receiver's clock is nobody's clock
CLOCK_SPAN_S = 86400.0
TEXT_MAX = 255

Check = Callable[[Any, "Limits", str], Any]
Bound = Callable[["Limits"], "int | None"]


class Limits(Protocol):
    """What the receiver knows of its run (``messages.Expect`` holds it): None is unknown."""

    n: int | None
    theta_size: int | None
    N: int | None
    steps: int | None
    now: Callable[[], float] | None


# msgpack decodes to exactly these types: ``type(v) is int`` also keeps booleans out, in one
# test instead of two isinstance calls (every field of every message passes here)
_REALS = (float, int)
_REAL_SET, _FLOAT_SET = frozenset(_REALS), frozenset((float,))


def integer(lo: int = 0, hi: int | Bound | None = COUNT_MAX) -> Check:
    """An integer in ``lo..hi`` (``hi`` may depend on the limits, e.g. the step count)."""
    def check(value: Any, lim: Limits, name: str) -> int:
        if type(value) is not int:
            raise RejectError("field_type", f"{name}: expected an integer, found {type(value).__name__}")
        top = hi(lim) if callable(hi) else hi
        if value < lo or (top is not None and value > top):
            raise RejectError("range", f"{name}: expected {lo}..{top}, found {value}")
        return value
    return check


def real(lo: float | None = None, positive: bool = False) -> Check:
    """A finite number (int or float on the wire, float in the message)."""
    def check(value: Any, lim: Limits, name: str) -> float:
        if type(value) not in _REALS:
            raise RejectError("field_type", f"{name}: expected a number, found {type(value).__name__}")
        value = float(value)
        if not math.isfinite(value):
            raise RejectError("non_finite", f"{name} is {value}")
        if (positive and value <= 0) or (lo is not None and value < lo):
            raise RejectError("range", f"{name}: expected {'> 0' if positive else f'>= {lo}'}, "
                              f"found {value}")
        return value
    return check


def instant() -> Check:
    """A wall-clock time, finite and within a day of the receiver's clock."""
    finite = real()

    def check(value: Any, lim: Limits, name: str) -> float:
        value = finite(value, lim, name)
        if lim.now is not None and abs(value - lim.now()) > CLOCK_SPAN_S:
            raise RejectError("range", f"{name}: {value} is more than a day from this clock")
        return value
    return check


def boolean() -> Check:
    def check(value: Any, lim: Limits, name: str) -> bool:
        if not isinstance(value, bool):
            raise RejectError("field_type", f"{name}: expected a boolean, found {type(value).__name__}")
        return value
    return check


def text(pattern: str | None = None, choices: tuple[str, ...] | None = None,
         max_len: int = TEXT_MAX) -> Check:
    """A string of at most ``max_len`` characters (255), matching ``pattern`` or one of ``choices``."""
    regex = re.compile(pattern) if pattern else None

    def check(value: Any, lim: Limits, name: str) -> str:
        if not isinstance(value, str):
            raise RejectError("field_type", f"{name}: expected a string, found {type(value).__name__}")
        if len(value) > max_len or (regex and not regex.fullmatch(value)) or (
                choices and value not in choices):
            raise RejectError("range", f"{name}: {value[:40]!r} is not an accepted value")
        return value
    return check


def optional(inner: Check) -> Check:
    def check(value: Any, lim: Limits, name: str) -> Any:
        return None if value is None else inner(value, lim, name)
    return check


def sequence(item: Check, size: Bound | None = None, max_size: Bound | None = None) -> Check:
    """A list whose every item passes ``item``: exactly ``size`` long, or at most ``max_size``."""
    shaped = _shape(size, max_size)

    def check(value: Any, lim: Limits, name: str) -> list:
        shaped(value, lim, name)
        return [item(v, lim, f"{name}[{k}]") for k, v in enumerate(value)]
    return check


def _shape(size: Bound | None, max_size: Bound | None) -> Callable[[Any, Limits, str], None]:
    """A list exactly ``size`` long, or at most ``max_size``."""
    def check(value: Any, lim: Limits, name: str) -> None:
        if not isinstance(value, list):
            raise RejectError("field_type", f"{name}: expected a list, found {type(value).__name__}")
        want = size(lim) if size else None
        top = max_size(lim) if max_size else None
        if (want is not None and len(value) != want) or (top is not None and len(value) > top):
            expected = f"length {want}" if want is not None else f"at most {top} items"
            raise RejectError("shape", f"{name}: expected {expected}, found {len(value)}")
    return check


def vector(size: Bound | None = None, max_size: Bound | None = None, lo: float | None = None) -> Check:
    """Finite numbers; a wrong length is ``shape``, a wrong item type ``field_type``.

    The whole list is tested at once (a record's theta is N n numbers, a summary's x (S + 1) n)
    and item by item only to name the first bad one, with :func:`sequence`'s very message.
    """
    shaped, one_by_one = _shape(size, max_size), sequence(real(lo), size, max_size)

    def check(value: Any, lim: Limits, name: str) -> list:
        shaped(value, lim, name)
        # the item types as one set, in C (a generator over 200 items was most of a record's
        # decode at 100 agents); all floats, as the senders' tolist() gives, are kept as they are
        kinds = set(map(type, value))
        if kinds <= _REAL_SET:
            out = list(value) if kinds <= _FLOAT_SET else [float(v) for v in value]
            if all(map(math.isfinite, out)) and (lo is None or not out or min(out) >= lo):
                return out
        return one_by_one(value, lim, name)  # raises, naming the item
    return check


def row(*items: Check) -> Check:
    """A list of fixed length whose k-th item passes ``items[k]`` (a tuple on the wire)."""
    def check(value: Any, lim: Limits, name: str) -> list:
        if not isinstance(value, list):
            raise RejectError("field_type", f"{name}: expected a list, found {type(value).__name__}")
        if len(value) != len(items):
            raise RejectError("shape", f"{name}: expected length {len(items)}, found {len(value)}")
        return [c(v, lim, f"{name}[{k}]") for k, (c, v) in enumerate(zip(items, value))]
    return check


def record(spec: dict[str, Check]) -> Check:
    """A map with exactly the keys of ``spec``, each checked."""
    def check(value: Any, lim: Limits, name: str) -> dict:
        return exact(value, spec, lim, name)
    return check


def tally(keys: tuple[str, ...]) -> Check:
    """A map from some of ``keys`` to counters (rejections by reason)."""
    count = integer()

    def check(value: Any, lim: Limits, name: str) -> dict:
        if not isinstance(value, dict):
            raise RejectError("field_type", f"{name}: expected a map, found {type(value).__name__}")
        unknown = [k for k in value if k not in keys]
        if unknown:
            raise RejectError("fields", f"{name}: unknown keys {unknown[:3]!r}")
        return {k: count(v, lim, f"{name}.{k}") for k, v in value.items()}
    return check


def exact(value: Any, spec: dict[str, Check], lim: Limits, name: str) -> dict:
    """Check a map against ``spec``: exactly its keys, every value passing its check."""
    if not isinstance(value, dict):
        raise RejectError("field_type", f"{name}: expected a map, found {type(value).__name__}")
    if value.keys() != spec.keys():
        raise RejectError("fields", f"{name}: expected keys {sorted(spec)}, found "
                          f"{sorted(map(str, value))[:12]}")
    return {k: check(value[k], lim, f"{name}.{k}") for k, check in spec.items()}


def steps(lim: Limits) -> int | None:
    """Upper bound of a step: the run's step count S."""
    return lim.steps


def per_step(factor: int = 1, extra: int = 0) -> Bound:
    """At most ``factor (S + 1) + extra`` items (unbounded while S is unknown)."""
    return lambda lim: None if lim.steps is None else factor * (lim.steps + 1) + extra
