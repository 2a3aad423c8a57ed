"""Trigger rules: the contract every rule meets, and the five built-in ones (docs/rules.md).

A rule says three things (docs/rules.md, "The contract"):

- its **prediction model** (``prediction``): what a record carries and how its receivers
  predict from it. ``"predictor"``: the paper's closed-form predictor, records
  ``[x_j; thetahat_j]`` advanced by ``expm``; ``"sampled"``: the same records advanced by
  the sampled-data loop the agents run (``Ad``, ``Bd K``); ``"zero-input"``: records ``x_j``
  alone, predicted as ``expm(A (t - tau_j)) x_j``; ``"none"``: ``x_j`` held as sent.
- **when agent i fires** at a boundary (:meth:`Rule.fires`), from what it knows there
  (a :class:`Boundary`: the time, its error, its state and predictions) and its own
  **memory** (a value the core keeps for it, such as a dynamic variable).
- **what it does at its own event**: re-base ``thetahat_i`` on its in-neighbours'
  predictions (``rebase``, as ``predictor-rebase`` does), and its memory (:meth:`Rule.event`).

What the trigger measures (``error``): ``"state"``, ``||e_i||`` with ``e_i = xhat_i - x_i``;
``"input"``, ``||K e_i|| / ||K||`` (the error as the loop feels it). A rule object is immutable
configuration, its parameters checked when the scenario loads (:meth:`Rule.bind`); the
reference and every agent process run the same rule object on the same core, so a network
run equals the reference bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Mapping

import numpy as np

from protocol.errors import ScenarioError

PREDICTIONS = ("predictor", "sampled", "zero-input", "none")
# the models whose records carry thetahat_j (and whose agents run the predictor (9))
THETA_PREDICTIONS = ("predictor", "sampled")
ERRORS = ("state", "input")
PARAM_KINDS = (int, float, bool, str)
_KIND_TEXT = {int: "an integer", float: "a number", bool: "true or false", str: "a string"}


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()


@dataclass(frozen=True)
class Param:
    """One parameter of a rule, as ``[trigger.params]`` gives it.

    Parameters
    ----------
    kind : type
        ``int``, ``float`` (an integer is taken too), ``bool`` or ``str``.
    default
        The value when the scenario gives none; :data:`REQUIRED` for none.
    minimum, above : float, optional
        Bounds of a number: ``>= minimum``, ``> above``.
    choices : tuple
        The values a string may take (empty: any).
    help : str
        One line for docs/rules.md and error messages.
    """

    kind: type
    default: Any = REQUIRED
    minimum: float | None = None
    above: float | None = None
    choices: tuple = ()
    help: str = ""

    def expected(self) -> str:
        """What a value must be, as an error line says it."""
        if self.choices:
            return f"one of {list(self.choices)}"
        text = _KIND_TEXT[self.kind]
        bounds = [f">= {self.minimum:g}"] if self.minimum is not None else []
        bounds += [f"> {self.above:g}"] if self.above is not None else []
        finite = "a finite number" if self.kind is float else text
        return " ".join([finite, *bounds])

    def check(self, value: Any, field: str) -> Any:
        """``value`` converted to ``kind``; a :class:`ScenarioError` naming ``field`` else."""
        kind = self.kind
        ok = (isinstance(value, bool) if kind is bool else isinstance(value, str) if kind is str
              else isinstance(value, (int, float) if kind is float else int)
              and not isinstance(value, bool))
        if ok and kind is float:
            value = float(value)
            ok = math.isfinite(value)
        if ok and kind in (int, float):
            ok = ((self.minimum is None or value >= self.minimum)
                  and (self.above is None or value > self.above))
        if ok and self.choices:
            ok = value in self.choices
        if not ok:
            raise ScenarioError(field, self.expected(), repr(value))
        return value


def prediction_param(default: str) -> Param:
    """A ``prediction`` parameter: the rule's model chosen in the scenario (a parameter named
    ``prediction`` sets the instance's model, as every parameter sets its attribute)."""
    return Param(str, default, choices=PREDICTIONS, help="the prediction model between events")


class Boundary:
    """What agent i knows at a boundary: handed to :meth:`Rule.fires` and :meth:`Rule.event`.

    Valid during the call only (the core may plan several boundaries ahead with one).

    Attributes
    ----------
    agent, N : int
        The agent's 1-based id and the number of agents.
    step : int
        The boundary ``s`` (``t = s h``).
    t, h : float
        Its time and the step, in sim seconds.
    error : float
        What the trigger measures: ``||e_i||``, or ``||K e_i|| / ||K||`` under ``error = "input"``.
    threshold : float
        The scenario's threshold ``c0 + c1 exp(-alpha t)`` at this boundary.
    """

    __slots__ = ("agent", "N", "step", "t", "h", "error", "threshold", "_x", "_xhat", "_nb")

    def __init__(self, agent: int, N: int, step: int, h: float, error: float, threshold: float,
                 x, xhat, neighbours: Callable[[], list]) -> None:
        self.agent, self.N, self.step, self.h, self.t = agent, N, step, h, step * h
        self.error, self.threshold = error, threshold
        self._x, self._xhat, self._nb = x, xhat, neighbours

    @property
    def x(self) -> np.ndarray:
        """The agent's plant state ``x_i`` now."""
        return np.array(self._x, dtype=float)

    @property
    def xhat(self) -> np.ndarray:
        """Its own prediction ``xhat_i`` now, from its last record."""
        return np.array(self._xhat, dtype=float)

    @property
    def e(self) -> np.ndarray:
        """The measurement error ``e_i = xhat_i - x_i`` (4)."""
        return self.xhat - self.x

    @property
    def neighbours(self) -> list[tuple[int, float, np.ndarray]]:
        """``(j, a_ij, xhat_j)`` for every in-neighbour j (1-based), ascending: what i
        predicts of each now, from its last record received."""
        return [(j + 1, a, np.array(v, dtype=float)) for j, a, v in self._nb()]


class Rule:
    """Base of every trigger rule; subclass it and override what differs.

    The defaults are the paper's rule: the closed-form predictor, the state error, fire when
    ``error >= threshold``, nothing kept, nothing done at an event beyond the new record.

    Class attributes
    ----------------
    prediction : str
        One of :data:`PREDICTIONS` (an instance may set its own in ``__init__``).
    error : str
        One of :data:`ERRORS`.
    rebase : bool
        Re-base ``thetahat_i`` at each own event (a model of :data:`THETA_PREDICTIONS` only).
    params : mapping of str to Param
        The parameters ``[trigger.params]`` may set; each becomes an attribute.
    """

    prediction: str = "predictor"
    error: str = "state"
    rebase: bool = False
    params: ClassVar[Mapping[str, Param]] = {}

    def __init__(self, **values: Any) -> None:
        """Called with every parameter checked and its default filled in (:meth:`bind`)."""
        for name, value in values.items():
            setattr(self, name, value)
        self.param_values = dict(values)

    @classmethod
    def bind(cls, given: Mapping[str, Any], field: str = "trigger.params") -> "Rule":
        """An instance for the parameters ``given``; one-line :class:`ScenarioError` else."""
        declared = cls.params if isinstance(cls.params, Mapping) else {"params": cls.params}
        for name, p in declared.items():
            if not isinstance(p, Param) or p.kind not in PARAM_KINDS:
                raise ScenarioError("trigger.rule", "params: a mapping of names to Param(int, "
                                    "float, bool or str)", f"{name} = {p!r}")
        for name in given:
            if name not in cls.params:
                expected = (f"one of the parameters {list(cls.params)}" if cls.params
                            else "no parameter (the rule takes none)")
                raise ScenarioError(f"{field}.{name}", expected, "an unknown parameter")
        values = {}
        for name, p in cls.params.items():
            if name in given:
                values[name] = p.check(given[name], f"{field}.{name}")
            elif p.default is REQUIRED:
                raise ScenarioError(f"{field}.{name}", f"{p.expected()} (the rule requires it)",
                                    "nothing (missing)")
            else:
                values[name] = p.default
        try:
            return cls(**values)
        except (ValueError, TypeError) as exc:
            raise ScenarioError(field, "parameters the rule accepts",
                                f"{type(exc).__name__}: {exc}") from None

    # ---- what the core calls --------------------------------------------------------
    def start(self, agent: int, N: int) -> Any:
        """Agent ``agent``'s memory at t = 0, after its event there (default None)."""
        return None

    def fires(self, b: Boundary, memory: Any) -> tuple[bool, Any]:
        """Whether agent ``b.agent`` fires at boundary ``b.step``, and its memory after it.

        Return a new memory rather than changing it in place: the core may plan quiet
        boundaries ahead and drop the plan when a record arrives. Default: the static
        threshold, ``b.error >= b.threshold``.
        """
        return b.error >= b.threshold, memory

    def event(self, b: Boundary, memory: Any) -> Any:
        """The memory after an own event at ``b`` (``b`` as :meth:`fires` saw it, before the
        new record sets ``e_i = 0``). Default: unchanged."""
        return memory

    # ---- derived ----------------------------------------------------------------------
    @property
    def carries_theta(self) -> bool:
        """Whether records carry ``thetahat_j`` and agents run the predictor (9)."""
        return self.prediction in THETA_PREDICTIONS

    def differing(self) -> dict[str, Any]:
        """The parameters that differ from their defaults (what a fingerprint must tell)."""
        return {k: v for k, v in self.param_values.items() if v != self.params[k].default}

    def check_contract(self) -> None:
        """Refuse a rule object that breaks the contract, in one line."""
        for attr, options in (("prediction", PREDICTIONS), ("error", ERRORS)):
            if getattr(self, attr) not in options:
                raise ScenarioError("trigger.rule", f"a rule whose {attr} is one of {list(options)}",
                                    repr(getattr(self, attr)))
        if not isinstance(self.rebase, bool) or (self.rebase and not self.carries_theta):
            raise ScenarioError("trigger.rule", f"rebase = False, or True with a prediction of "
                                f"{list(THETA_PREDICTIONS)}", f"rebase = {self.rebase!r} with "
                                f"prediction {self.prediction!r}")

    def probe(self, N: int, n: int) -> None:
        """Call the rule once as the core will (agent 1, boundary 1, zero error): a rule that
        raises or answers out of shape is refused at load, not in the middle of a run."""
        zero = [0.0] * n
        try:
            memory = self.start(1, N)
            b = Boundary(1, N, 1, 0.01, 0.0, 1.0, zero, zero, lambda: [])
            out = self.fires(b, memory)
            if not (isinstance(out, tuple) and len(out) == 2 and isinstance(out[0], (bool, np.bool_))):
                raise TypeError(f"fires() returned {out!r}, not (bool, memory)")
            self.event(b, out[1])
        except Exception as exc:  # noqa: BLE001  (any error of the user's code, named)
            raise ScenarioError("trigger.rule", "a rule whose start(), fires() -> (bool, memory) "
                                "and event() run", f"{type(exc).__name__}: {exc}") from None


# ---- the built-in rules (docs/design.md section 5) ---------------------------------------
class Predictor(Rule):
    """``predictor``: the paper's rule, the closed-form predictor (9)-(11) and trigger (5)."""


class ZeroInput(Rule):
    """``zero-input``: Yang, Ren, Liu, Chen (2016), the paper's ref21."""

    prediction = "zero-input"


class PredictorZoh(Rule):
    """``predictor-zoh``: the predictor on the sampled-data loop the agents run."""

    prediction = "sampled"


class PredictorRebase(Rule):
    """``predictor-rebase``: ``predictor-zoh``'s model, the input's error, records re-based."""

    prediction = "sampled"
    error = "input"
    rebase = True


class Periodic(Rule):
    """``periodic``: every agent fires every ``period`` steps, each at its own phase.

    Agent i (1-based) fires at the steps ``s`` with ``s mod period = (i - 1) period // N``:
    the phases spread evenly over the period. ``period = 1`` is every step (the ceiling).
    """

    prediction = "zero-input"
    params = {"period": Param(int, 1, minimum=1, help="steps between two events of one agent"),
              "prediction": prediction_param("zero-input")}

    def start(self, agent: int, N: int) -> int:
        return (agent - 1) * self.period // N  # the memory is the agent's phase

    def fires(self, b: Boundary, phase: int) -> tuple[bool, int]:
        return b.step % self.period == phase, phase


BUILTIN: dict[str, type[Rule]] = {
    "predictor": Predictor, "zero-input": ZeroInput, "periodic": Periodic,
    "predictor-zoh": PredictorZoh, "predictor-rebase": PredictorRebase,
}
RULES = tuple(BUILTIN)


# ---- a rule named on the command line: NAME or NAME(key=value,...) ------------------------
def split_spec(text: str, field: str = "--rule") -> tuple[str, dict[str, Any]]:
    """``"periodic(period=12,prediction=sampled)"`` -> ``("periodic", {"period": 12, ...})``.

    A value is read as TOML reads a bare value (an integer, a float, true/false), else as a
    string (quotes optional).
    """
    text = text.strip()
    name, paren, rest = text.partition("(")
    name = name.strip()
    if not name or (paren and not rest.endswith(")")):
        raise ScenarioError(field, "a rule NAME, module:Name, or either with (key=value,...)",
                            repr(text))
    params: dict[str, Any] = {}
    for item in filter(str.strip, rest[:-1].split(",")) if paren else ():
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise ScenarioError(field, "parameters as key=value", repr(item.strip()))
        params[key.strip()] = _bare(value.strip())
    return name, params


def _bare(value: str) -> Any:
    if value in ("true", "false"):
        return value == "true"
    for kind in (int, float):
        try:
            return kind(value)
        except ValueError:
            pass
    return value.strip("\"'")


def join_spec(name: str, params: Mapping[str, Any]) -> str:
    """The text :func:`split_spec` reads back as ``(name, params)``."""
    if not params:
        return name
    body = ",".join(f"{k}={str(v).lower() if isinstance(v, bool) else v}" for k, v in params.items())
    return f"{name}({body})"
