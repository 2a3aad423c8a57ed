"""Errors raised where input enters the protocol layer."""

from __future__ import annotations


class EtcnetError(Exception):
    """Base of every error etcnet raises on purpose."""


class ScenarioError(EtcnetError):
    """A scenario that cannot be run: names the field and what was expected.

    Parameters
    ----------
    field : str
        Dotted path of the offending field, e.g. ``system.A``.
    expected : str
        What the field must be.
    found : str
        What was given instead.
    """

    def __init__(self, field: str, expected: str, found: str) -> None:
        self.field = field
        self.expected = expected
        self.found = found
        super().__init__(f"{field}: expected {expected}, found {found}")


class TheoryError(EtcnetError):
    """A scenario that is well formed but violates an assumption of the paper."""

    def __init__(self, check: str, reason: str) -> None:
        self.check = check
        self.reason = reason
        super().__init__(f"{check}: {reason}")


class RejectError(EtcnetError):
    """A wire message that decode refuses; ``reason`` is a short counter key."""

    def __init__(self, reason: str, detail: str = "") -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(f"{reason}: {detail}" if detail else reason)


# every reason a RejectError carries, the counter keys of every receiver
REASONS = ("undecodable", "trailing", "version", "type", "fields", "run", "agent_mismatch",
           "shape", "non_finite", "seq_old", "query", "kind", "field_type", "range")
