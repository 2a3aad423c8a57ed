"""``etcnet sweep SCENARIO``: reference runs over rules x threshold grid x seeds on every core."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from supervisor.analysis.sweeps import (DEFAULT_C0, DEFAULT_LEVELS, DEFAULT_PERIODS, DEFAULT_RULES,
                                        Sweep, SweepError, execute, write_outputs)
from supervisor.analysis import sweeps

DESCRIPTION = sweeps.__doc__


def parse_floats(text: str, flag: str, positive: bool = False) -> tuple[float, ...]:
    """``"0.0025,0.005"`` as floats; each finite and >= 0 (> 0 when ``positive``)."""
    try:
        vals = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise SweepError(f"{flag}: expected comma-separated numbers, found {text!r}") from None
    if not vals or any(not np.isfinite(v) or v < 0 or (positive and v == 0) for v in vals):
        raise SweepError(f"{flag}: expected comma-separated numbers {'> 0' if positive else '>= 0'}, "
                         f"found {text!r}")
    return vals


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"0-19"``, ``"0,3,7"`` or a mix of both."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            a, _, b = part.strip().partition("-")
            seeds += range(int(a), int(b) + 1) if b else [int(a)]
    except ValueError:
        raise SweepError(f"--seeds: expected a range like 0-19 or a list like 0,3,7, found {text!r}") from None
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise SweepError(f"--seeds: expected distinct seeds >= 0, found {text!r}")
    return tuple(seeds)


def parse_rules(text: str, scenario) -> tuple[str, ...]:
    """Comma-separated rules as ``--rule`` takes them (a comma inside ``(...)`` is a rule's),
    each found and its parameters checked on ``scenario``."""
    from protocol.errors import ScenarioError

    rules, depth, item = [], 0, ""
    for ch in text + ",":
        depth += (ch == "(") - (ch == ")")
        if ch == "," and depth == 0:
            rules += [item.strip()] if item.strip() else []
            item = ""
        else:
            item += ch
    if not rules:
        raise SweepError(f"--rules: expected comma-separated rules, found {text!r}")
    for rule in rules:
        try:
            scenario.with_rule(rule)
        except ScenarioError as exc:
            raise SweepError(f"--rules: {rule}: {exc}") from None
    return tuple(rules)


def parse_periods(text: str) -> tuple[int, ...]:
    """``"1,2,4,8"``: the periodic family's periods, distinct integers >= 1."""
    try:
        periods = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        periods = ()
    if not periods or min(periods) < 1 or len(set(periods)) != len(periods):
        raise SweepError(f"--periods: expected distinct comma-separated steps >= 1, found {text!r}")
    return periods


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The flags of ``etcnet sweep``."""
    p.add_argument("scenario")
    p.add_argument("--rules", default=",".join(DEFAULT_RULES),
                   help="comma-separated rules as --rule takes them, a user's own included "
                   "(periodic every step is always run, for the noise floor; a periodic rule "
                   "listed is swept over --periods)")
    p.add_argument("--periods", default=",".join(map(str, DEFAULT_PERIODS)), metavar="P,P,...",
                   help="steps between two events of one agent, for the periodic rules of --rules "
                   "(the tuned time-triggered baseline; default %(default)s)")
    p.add_argument("--c0", default=",".join(map(str, DEFAULT_C0)), metavar="C0,C0,...",
                   help="threshold floors to sweep, comma-separated (default %(default)s)")
    p.add_argument("--c1", metavar="C1,C1,...",
                   help="threshold amplitudes, comma-separated (default: the scenario's)")
    p.add_argument("--alpha", metavar="A,A,...",
                   help="threshold decay rates, comma-separated (default: the scenario's)")
    p.add_argument("--seeds", default="0-19", help="disturbance seeds, e.g. 0-19 or 0,3,7")
    p.add_argument("--sigma", type=float, help="disturbance intensity (default: the scenario's)")
    p.add_argument("--T", type=float, help="horizon in s (default: the scenario's)")
    p.add_argument("--window", metavar="A,B", help="error window 'a,b' in s, comma-separated "
                   "(default: the second half, T/2,T)")
    p.add_argument("--levels", default=",".join(map(str, DEFAULT_LEVELS)), metavar="L,L,...",
                   help="matched error levels, multiples of the noise floor, comma-separated "
                        "(default %(default)s)")
    p.add_argument("--baseline", default="zero-input", help="rule the ratios are taken against")
    p.add_argument("--jobs", type=int, help="worker processes (default: every core)")
    p.add_argument("--out", help="output folder (default runs/<time>-sweep-<scenario>)")


def sweep_from_args(args: argparse.Namespace) -> Sweep:
    """The :class:`Sweep` the flags describe, each checked and named when wrong."""
    if args.sigma is not None and not (np.isfinite(args.sigma) and args.sigma >= 0):
        raise SweepError(f"--sigma: expected a disturbance intensity >= 0, found {args.sigma:g}")
    if args.T is not None and not (np.isfinite(args.T) and args.T > 0):
        raise SweepError(f"--T: expected a horizon > 0 s, found {args.T:g}")
    over = {k: v for k, v in (("sigma", args.sigma), ("T", args.T)) if v is not None}
    from protocol.design import resolve_gain
    from supervisor.scenarios import scenario_from_args

    sc = resolve_gain(scenario_from_args(args.scenario, overrides={"run": over} if over else None))
    if over and abs(sc.run.steps * sc.run.h - sc.run.T) > 1e-9 * sc.run.T:
        raise SweepError(f"--T: expected a whole number of steps h = {sc.run.h:g}, found {sc.run.T:g}")
    T = sc.run.T
    window = parse_floats(args.window, "--window") if args.window else (T / 2, T)
    if len(window) != 2 or not 0 <= window[0] < window[1] <= T + 1e-9:
        raise SweepError(f"--window: expected 'a,b' with 0 <= a < b <= T = {T:g}, found {args.window!r}")
    tr = sc.trigger
    return Sweep(sc, parse_rules(args.rules, sc), parse_floats(args.c0, "--c0"),
                 parse_floats(args.c1, "--c1", True) if args.c1 else (tr.c1,),
                 parse_floats(args.alpha, "--alpha", True) if args.alpha else (tr.alpha,),
                 parse_seeds(args.seeds), (float(window[0]), float(window[1])),
                 parse_periods(args.periods))


def run(args: argparse.Namespace) -> int:
    sweep = sweep_from_args(args)
    levels = parse_floats(args.levels, "--levels", True)
    if args.baseline not in sweep.rules:
        raise SweepError(f"--baseline: expected one of --rules {list(sweep.rules)}, found "
                         f"{args.baseline!r}")
    if args.jobs is not None and args.jobs < 1:
        raise SweepError(f"--jobs: expected a number of processes >= 1, found {args.jobs}")
    out = Path(args.out) if args.out else Path("runs") / (
        time.strftime("%Y%m%d-%H%M%S") + f"-sweep-{sweep.scenario.name}")
    start = time.perf_counter()
    rows = execute(sweep, args.jobs)
    text = write_outputs(sweep, rows, out, levels, args.baseline, time.perf_counter() - start)
    print(text)
    print(f"wrote {out / 'runs.csv'}, {out / 'table.md'}, {out / 'pareto.png'}")
    return 0
