"""Pareto curves of a sweep: events against error per rule, matched-error table, figure.

Rows are the per-run dicts of :mod:`supervisor.analysis.sweeps` (or its CSV read back). A grid
point pools its seeds: mean events, and the error as the RMS over seeds of each run's
error (so ``rms_error`` stays the RMS of ``||delta(t)||`` over the window and the seeds).
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

FLOOR_RULE = "periodic"
METRICS = ("rms_error", "final_error")
METRIC_LABELS = {"rms_error": "RMS of $\\|\\delta(t)\\|$ over the window",
                 "final_error": "final $\\|\\delta(T)\\|$"}


@dataclass(frozen=True)
class Point:
    """One grid point of one rule, its seeds pooled."""

    rule: str
    c0: float
    c1: float
    alpha: float
    runs: int
    events: float
    rms_error: float
    final_error: float
    period: int | None = None  # the periodic family's grid (None: a threshold rule)


def _pool(errors: Sequence[float]) -> float:
    return float(np.sqrt(np.mean(np.square(errors))))


def _period(value) -> int | None:
    # a row's period: an int, or empty / None (a threshold rule, or a CSV of before periods)
    return int(value) if value not in (None, "") else None


def points(rows: Iterable[Mapping]) -> dict[str, list[Point]]:
    """Per rule, every grid point with its seeds pooled (the ``periodic`` floor included)."""
    groups: dict[tuple, list[Mapping]] = defaultdict(list)
    for r in rows:
        groups[(r["rule"], float(r["c0"]), float(r["c1"]), float(r["alpha"]),
                _period(r.get("period")))].append(r)
    out: dict[str, list[Point]] = defaultdict(list)
    for (rule, c0, c1, alpha, period), rs in groups.items():
        out[rule].append(Point(rule, c0, c1, alpha, len(rs),
                               float(np.mean([float(r["events"]) for r in rs])),
                               _pool([float(r["rms_error"]) for r in rs]),
                               _pool([float(r["final_error"]) for r in rs]), period))
    return {rule: sorted(ps, key=lambda p: (p.period or 1, p.c0, p.c1, p.alpha))
            for rule, ps in out.items()}


def noise_floor(pts: Mapping[str, list[Point]], metric: str = "rms_error") -> float:
    """The error of the ``periodic`` run every step (every agent publishes every step)."""
    if FLOOR_RULE not in pts:
        raise ValueError(f"rows: expected {FLOOR_RULE!r} runs for the noise floor, found none")
    return getattr(pts[FLOOR_RULE][0], metric)  # sorted by period: every step first


def families(pts: Mapping[str, list[Point]]) -> list[str]:
    """The rules compared in the table and figures: every rule but the floor alone (the
    ``periodic`` runs every step); ``periodic`` swept over periods is one of them."""
    return [rule for rule, ps in pts.items() if rule != FLOOR_RULE or len(ps) > 1]


def envelope(pts: Sequence[Point], metric: str = "rms_error") -> list[tuple[float, float]]:
    """The Pareto envelope ``(error, events)``: no other point has both fewer events and
    a lower error. Sorted by error ascending, so events strictly decrease."""
    best: list[tuple[float, float]] = []
    for err, ev in sorted((getattr(p, metric), p.events) for p in pts):
        if not best or ev < best[-1][1]:
            best.append((err, ev))
    return best


def events_at(env: Sequence[tuple[float, float]], level: float) -> float | None:
    """Events needed at error ``level``: ``log(events)`` linear in the error between the two
    envelope points around it; None where the envelope does not reach ``level``."""
    for (e0, n0), (e1, n1) in zip(env, env[1:]):
        if e0 <= level <= e1:
            w = (level - e0) / (e1 - e0) if e1 > e0 else 0.0
            return float(math.exp((1 - w) * math.log(max(n0, 1e-9)) + w * math.log(max(n1, 1e-9))))
    if env and env[-1][0] == level:
        return env[-1][1]
    return None


def matched(pts: Mapping[str, list[Point]], levels: Sequence[float], metric: str = "rms_error"
            ) -> dict[str, list[float | None]]:
    """Per rule (the floor excepted), events needed at each multiple of the noise floor."""
    floor = noise_floor(pts, metric)
    return {rule: [events_at(envelope(pts[rule], metric), m * floor) for m in levels]
            for rule in families(pts)}


def table(pts: Mapping[str, list[Point]], levels: Sequence[float], baseline: str,
          metric: str = "rms_error") -> str:
    """Markdown: events at each matched error level, with the ratio baseline / rule."""
    need = matched(pts, levels, metric)
    if baseline not in need:
        raise ValueError(f"--baseline: expected one of the swept rules {sorted(need)}, found {baseline!r}")
    floor = noise_floor(pts, metric)
    head = ["rule"] + [f"events at {m:g}x floor ({m * floor:.4g}) (ratio)" for m in levels]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for rule, ev in need.items():
        cells = [f"`{rule}`"]
        for k, n in enumerate(ev):
            base = need[baseline][k]
            if n is None:
                cells.append("not reached")
            elif base is None:
                cells.append(f"{n:.0f}")
            else:
                cells.append(f"{n:.0f} ({base / n:.2f}x)")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def figure(pts: Mapping[str, list[Point]], path: Path, title: str,
           levels: Sequence[float] = (), rules: Sequence[str] | None = None) -> Path:
    """Events against each error metric, every grid point and each rule's envelope; the
    noise floor and the matched levels (RMS panel) as vertical lines."""
    from supervisor.runfolder import figures

    shown = [r for r in (rules or pts) if r in families(pts)]
    panels = []
    for metric in METRICS:
        curves = {rule: ([(getattr(p, metric), p.events) for p in pts[rule]], envelope(pts[rule], metric))
                  for rule in shown}
        floor = noise_floor(pts, metric)
        marks = [m * floor for m in levels] if metric == "rms_error" else []
        panels.append(figures.ParetoPanel(METRIC_LABELS[metric], curves, floor, marks))
    return figures.pareto(panels, path, title)
