"""The scenario file: one TOML format for the reference and the network.

Every value is converted and checked here, where it enters; everything past
this module may assume shapes are right and numbers are finite.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from protocol import ruleload
from protocol.errors import ScenarioError
from protocol.rules import RULES, Rule, join_spec, split_spec  # noqa: F401  (RULES: re-exported)

INITS = ("relay", "neighbors")

# section -> allowed keys; anything else in a file is an error
SCHEMA: dict[str, tuple[str, ...]] = {
    "system": ("A", "B", "K", "c"),
    "graph": ("laplacian", "adjacency"),
    "agents": ("x0",),
    "trigger": ("rule", "c0", "c1", "alpha", "params"),
    "predictor": ("init",),
    "run": ("h", "T", "delay", "seed", "sigma", "scale"),
}
TOP_LEVEL = ("name", "description")
REQUIRED = {"system": ("A", "B"), "agents": ("x0",)}
# the largest magnitude of any number of a scenario: every norm squares its entries, and a
# square beyond 1.8e308 is inf (a state of 1e300 ran as events at every step, each nan)
MAX_MAGNITUDE = 1e150
# the most agent-steps N T / h of a run: the reference takes 30-350 us of CPU per agent-step
# (quiet or an event at every step), about 1-10 hours at this bound, and keeps every step's
# N states in memory (docs/cli.md "Scenarios")
MAX_AGENT_STEPS = 10**8


@dataclass(frozen=True, eq=False)
class SystemSpec:
    """Agent dynamics ``x' = A x + B u`` and the gain ``K``."""

    A: np.ndarray
    B: np.ndarray
    K: np.ndarray | None
    c: float | None = None

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def m(self) -> int:
        return self.B.shape[1]


@dataclass(frozen=True, eq=False)
class GraphSpec:
    """Directed graph: ``adjacency[i, j] > 0`` means i receives from j."""

    adjacency: np.ndarray

    @property
    def N(self) -> int:
        return self.adjacency.shape[0]

    @property
    def laplacian(self) -> np.ndarray:
        adj = self.adjacency
        return np.diag(adj.sum(axis=1)) - adj

    def in_neighbours(self, i: int) -> tuple[int, ...]:
        """0-based indices j with ``a_ij > 0``, ascending."""
        return tuple(int(j) for j in np.flatnonzero(self.adjacency[i] > 0))

    def out_neighbours(self, j: int) -> tuple[int, ...]:
        """0-based indices i that receive from j, ascending."""
        return tuple(int(i) for i in np.flatnonzero(self.adjacency[:, j] > 0))


@dataclass(frozen=True)
class TriggerSpec:
    """Trigger rule, its parameters and the threshold ``c0 + c1 exp(-alpha t)``.

    ``rule`` names the rule (protocol/ruleload.py), ``params`` are ``[trigger.params]`` as
    sorted pairs, ``folder`` is where the scenario file lies (a user module is looked for
    there first); ``instance`` is the rule object, bound and checked at construction.
    """

    rule: str = "predictor"
    c0: float = 0.0
    c1: float = 0.6
    alpha: float = 0.4
    params: tuple[tuple[str, Any], ...] = ()
    folder: str | None = dataclasses.field(default=None, compare=False, repr=False)
    instance: Rule = dataclasses.field(init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        params = self.params.items() if isinstance(self.params, Mapping) else self.params
        object.__setattr__(self, "params", tuple(sorted(params)))
        object.__setattr__(self, "instance", ruleload.bind(self.rule, dict(self.params), self.folder))

    def __reduce__(self):
        # the rule object is rebuilt where the copy lands (a sweep's worker process): a user
        # module is found there by name and folder, not by pickle
        return TriggerSpec, (self.rule, self.c0, self.c1, self.alpha, self.params, self.folder)

    @property
    def spec(self) -> str:
        """The rule with its parameters, as ``--rule`` takes it: ``periodic(period=12)``."""
        return join_spec(self.rule, dict(self.params))


@dataclass(frozen=True)
class RunSpec:
    """Sampled-data settings of a run."""

    h: float = 0.01
    T: float = 20.0
    delay: int = 1
    seed: int = 0
    sigma: float = 0.0
    scale: float = 1.0

    @property
    def steps(self) -> int:
        return int(round(self.T / self.h))


@dataclass(frozen=True, eq=False)
class Scenario:
    """A whole scenario; build with :func:`load` or :func:`from_mapping`."""

    system: SystemSpec
    graph: GraphSpec
    x0: np.ndarray
    trigger: TriggerSpec
    init: str
    run: RunSpec
    name: str = "scenario"
    description: str = ""

    def __post_init__(self) -> None:
        # the rule runs once here as the core will run it: a broken one is refused at load
        self.trigger.instance.probe(self.N, self.n)

    @property
    def N(self) -> int:
        return self.graph.N

    @property
    def n(self) -> int:
        return self.system.n

    def with_rule(self, rule: "str | type[Rule]") -> "Scenario":
        """The same scenario under another trigger rule: a name, ``module:Name`` or either with
        ``(key=value,...)``, or a :class:`~protocol.rules.Rule` subclass of this process.

        Without parameters the scenario's ``[trigger.params]`` are kept for the same rule, and
        the rule's defaults are taken for another.
        """
        if isinstance(rule, str):
            name, params = split_spec(rule, "trigger.rule")
        else:
            name, params = ruleload.register(rule), {}
        if not params and name == self.trigger.rule:
            params = dict(self.trigger.params)
        return dataclasses.replace(self, trigger=dataclasses.replace(self.trigger, rule=name,
                                                                     params=params))

    def replace(self, *, trigger: Mapping[str, Any] | None = None,
                run: Mapping[str, Any] | None = None, init: str | None = None) -> "Scenario":
        """A copy with some trigger/run fields or the init mode changed, checked as a file's."""
        out = self
        if trigger:
            tr = out.trigger  # its fields as a file gives them (not the bound rule object)
            given = {"rule": tr.rule, "c0": tr.c0, "c1": tr.c1, "alpha": tr.alpha,
                     "params": dict(tr.params), **trigger}
            out = dataclasses.replace(out, trigger=_trigger(given, tr.folder))
        if run:
            out = dataclasses.replace(out, run=_run({**dataclasses.asdict(out.run), **run}))
            _check_work(out.run, out.N)
        if init is not None:
            out = dataclasses.replace(out, init=_choice(init, INITS, "predictor.init"))
        return out


def load(path: str | Path) -> Scenario:
    """Read and check a scenario TOML file.

    Raises
    ------
    ScenarioError
        Naming the field, the expected and the found value or shape.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ScenarioError("file", "an existing scenario file", f"no file {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        why = exc.strerror if isinstance(exc, OSError) else "not UTF-8 text"
        raise ScenarioError("file", "a readable scenario file", f"{path}: {why}") from None
    return from_text(text, path.stem, str(path), str(path.resolve().parent))


def from_text(text: str, name: str, source: str | None = None,
              folder: str | None = None) -> Scenario:
    """A scenario from a file's text: the file ``source``'s, or what a run's supervisor serves
    (protocol/wire/messages.py); ``name`` unless the text has one; a user rule's module is
    looked for in ``folder`` first (the file's)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        # the message ends with "(at line L, column C)": the file and the line, as an editor wants
        raise ScenarioError(source or f"scenario {name}", "valid TOML", str(exc)) from None
    data.setdefault("name", name)
    return from_mapping(data, folder)


def from_mapping(data: Mapping[str, Any], folder: str | None = None) -> Scenario:
    """Build a :class:`Scenario` from an already parsed TOML mapping; a user rule's module is
    looked for in ``folder`` first (the scenario file's)."""
    _check_keys(data)
    sys_d, graph_d = data["system"], data.get("graph", {})
    A = _matrix(sys_d["A"], "system.A")
    n = A.shape[0]
    if A.shape != (n, n):
        raise ScenarioError("system.A", "a square n x n matrix", f"shape {A.shape}")
    B = _matrix(sys_d["B"], "system.B", rows=n)
    K = _matrix(sys_d["K"], "system.K", rows=B.shape[1], cols=n) if "K" in sys_d else None
    c = _number(sys_d["c"], "system.c", positive=True) if "c" in sys_d else None
    graph = GraphSpec(_adjacency(graph_d))
    x0 = _matrix(data["agents"]["x0"], "agents.x0", rows=graph.N, cols=n)
    run = _run(data.get("run", {}))
    _check_work(run, graph.N)
    return Scenario(
        system=SystemSpec(A, B, K, c), graph=graph, x0=x0,
        trigger=_trigger(data.get("trigger", {}), folder),
        init=_choice(data.get("predictor", {}).get("init", "relay"), INITS, "predictor.init"),
        run=run,
        name=_string(data.get("name", "scenario"), "name"),
        description=_string(data.get("description", ""), "description"),
    )


def _check_keys(data: Mapping[str, Any]) -> None:
    for key, value in data.items():
        if key in TOP_LEVEL:
            continue
        if key not in SCHEMA:
            raise ScenarioError(key, f"one of the sections {sorted(SCHEMA)} or {list(TOP_LEVEL)}",
                                "an unknown key")
        if not isinstance(value, dict):
            raise ScenarioError(key, "a [table]", type(value).__name__)
        for sub in value:
            if (key, sub) == ("trigger", "params"):
                if not isinstance(value[sub], dict):
                    raise ScenarioError("trigger.params", "a [trigger.params] table", type(value[sub]).__name__)
                continue  # checked by the rule itself, whose parameters they are
            if sub not in SCHEMA[key]:
                raise ScenarioError(f"{key}.{sub}", f"one of {list(SCHEMA[key])}", "an unknown key")
    for section, keys in REQUIRED.items():
        for key in keys:
            if key not in data.get(section, {}):
                raise ScenarioError(f"{section}.{key}", "a value", "nothing (missing)")
    graph = data.get("graph", {})
    if ("laplacian" in graph) == ("adjacency" in graph):
        raise ScenarioError("graph", "exactly one of graph.laplacian or graph.adjacency",
                            f"{sorted(graph) or 'neither'}")


def _shape_text(rows: int | None, cols: int | None) -> str:
    return f"a {rows if rows is not None else 'r'} x {cols if cols is not None else 'c'} matrix"


def _matrix(value: Any, field: str, rows: int | None = None, cols: int | None = None) -> np.ndarray:
    expected = _shape_text(rows, cols) + " of finite numbers"
    if not isinstance(value, list) or not value or not all(isinstance(r, list) for r in value):
        raise ScenarioError(field, expected + " (a list of rows)", repr(value)[:60])
    widths = {len(r) for r in value}
    if len(widths) != 1 or 0 in widths:
        raise ScenarioError(field, expected, f"ragged rows of lengths {[len(r) for r in value]}")
    for r in value:
        for v in r:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ScenarioError(field, expected, f"the entry {v!r}")
    arr = np.array(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ScenarioError(field, expected, "a non-finite entry (nan or inf)")
    if np.abs(arr).max() > MAX_MAGNITUDE:
        raise ScenarioError(field, f"{expected} of magnitude <= {MAX_MAGNITUDE:g}",
                            f"the entry {arr.flat[np.abs(arr).argmax()]:g}")
    if (rows is not None and arr.shape[0] != rows) or (cols is not None and arr.shape[1] != cols):
        raise ScenarioError(field, _shape_text(rows, cols), f"shape {arr.shape}")
    arr.setflags(write=False)
    return arr


def _adjacency(graph_d: Mapping[str, Any]) -> np.ndarray:
    kind = "adjacency" if "adjacency" in graph_d else "laplacian"
    field = f"graph.{kind}"
    mat = _matrix(graph_d[kind], field)
    adj = lap = mat
    N = mat.shape[0]
    if mat.shape != (N, N) or N < 2:
        raise ScenarioError(field, "a square N x N matrix with N >= 2", f"shape {mat.shape}")
    if field == "graph.adjacency":
        if np.any(adj < 0) or np.any(np.diag(adj) != 0):
            raise ScenarioError(field, "entries >= 0 with a zero diagonal", "a negative or diagonal entry")
        return adj
    off = lap - np.diag(np.diag(lap))
    if np.any(off > 0):
        i, j = map(int, np.argwhere(off > 0)[0])
        raise ScenarioError(field, "a Laplacian (off-diagonal entries <= 0)",
                            f"l[{i + 1},{j + 1}] = {lap[i, j]:g}")
    sums = lap.sum(axis=1)
    if np.any(np.abs(sums) > 1e-9 * max(1.0, float(np.abs(lap).max()))):
        i = int(np.argmax(np.abs(sums)))
        raise ScenarioError(field, "a Laplacian (every row sums to 0)", f"row {i + 1} sums to {sums[i]:g}")
    adj = -off
    adj.setflags(write=False)
    return adj


def _number(value: Any, field: str, positive: bool = False, nonneg: bool = False) -> float:
    kind = "a number > 0" if positive else "a number >= 0" if nonneg else "a number"
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(field, "a finite " + kind.removeprefix("a "), repr(value))
    if (positive and value <= 0) or (nonneg and value < 0):
        raise ScenarioError(field, kind, repr(value))
    if abs(value) > MAX_MAGNITUDE:
        raise ScenarioError(field, f"{kind} of magnitude <= {MAX_MAGNITUDE:g}", repr(value))
    return float(value)


def _integer(value: Any, field: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ScenarioError(field, f"an integer >= {minimum}", repr(value))
    return int(value)


def _string(value: Any, field: str) -> str:
    if not isinstance(value, str):
        raise ScenarioError(field, "a string", repr(value))
    return value


def _choice(value: Any, options: tuple[str, ...], field: str) -> str:
    if value not in options:
        raise ScenarioError(field, f"one of {list(options)}", repr(value))
    return value


def _trigger(d: Mapping[str, Any], folder: str | None) -> TriggerSpec:
    base = TriggerSpec()
    return TriggerSpec(
        rule=_string(d.get("rule", base.rule), "trigger.rule"),
        c0=_number(d.get("c0", base.c0), "trigger.c0", nonneg=True),
        c1=_number(d.get("c1", base.c1), "trigger.c1", positive=True),
        alpha=_number(d.get("alpha", base.alpha), "trigger.alpha", positive=True),
        params=d.get("params", {}), folder=folder,
    )


def _run(d: Mapping[str, Any]) -> RunSpec:
    base = RunSpec()
    spec = RunSpec(
        h=_number(d.get("h", base.h), "run.h", positive=True),
        T=_number(d.get("T", base.T), "run.T", positive=True),
        delay=_integer(d.get("delay", base.delay), "run.delay", 0),
        seed=_integer(d.get("seed", base.seed), "run.seed", 0),
        sigma=_number(d.get("sigma", base.sigma), "run.sigma", nonneg=True),
        scale=_number(d.get("scale", base.scale), "run.scale", positive=True),
    )
    if abs(spec.steps * spec.h - spec.T) > 1e-9 * spec.T:
        raise ScenarioError("run.T", "a whole number of steps run.h", f"T/h = {spec.T / spec.h:g}")
    return spec


def _check_work(run: RunSpec, N: int) -> None:
    """Refuse a step so small (or T so long) that the reference would run for days."""
    work = N * run.T / run.h
    if work > MAX_AGENT_STEPS:
        raise ScenarioError("run.h", f"a step giving at most {MAX_AGENT_STEPS:.0e} agent-steps "
                            f"N T / h (h >= {N * run.T / MAX_AGENT_STEPS:.3g} for N = {N}, T = "
                            f"{run.T:g} s)", f"h = {run.h:g}: {work:.3g} agent-steps")
