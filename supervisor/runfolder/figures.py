"""The figures of a run, docs/observing.md (matplotlib, Agg backend, PNG files)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

MAX_PANELS = 6     # errors: one panel per agent up to this many, else the busiest and an envelope
MAX_LINES = 10     # states: one line per agent up to this many, else a percentile band
HIGHLIGHT = 3      # agents drawn over the band


def busiest(event_steps: Sequence[Sequence[int]], k: int) -> list[int]:
    """0-based indices of the ``k`` agents with the most events, most first (ties: lower id)."""
    return sorted(range(len(event_steps)), key=lambda i: (-len(event_steps[i]), i))[:k]


def states(t: np.ndarray, x: np.ndarray, path: Path, title: str = "State trajectories",
           event_steps: Sequence[Sequence[int]] | None = None) -> Path:
    """Paper Fig. 2: every component of every agent's state against time.

    Beyond ``MAX_LINES`` agents each component is a band (5-95 and 25-75 percentiles over the
    agents, and the median) with the ``HIGHLIGHT`` busiest agents drawn over it.
    """
    n, N = x.shape[2], x.shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(7, 2.4 * n), sharex=True, squeeze=False)
    few = N <= MAX_LINES
    shown = range(N) if few else busiest(event_steps or [[]] * N, HIGHLIGHT)
    for k in range(n):
        ax = axes[k, 0]
        if not few:
            _band(ax, t, x[:, :, k])
        for i in shown:
            ax.plot(t, x[:, i, k], lw=1, label=f"agent {i + 1}")
        ax.set_ylabel(f"$x_{{i{k + 1}}}$")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(ncol=min(6, len(shown) + (0 if few else 3)), fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("t (s)")
    fig.suptitle(title if few else f"{title}:\n{N} agents as percentiles, the "
                 f"{len(shown)} with most events drawn")
    return _save(fig, path)


def _band(ax: plt.Axes, t: np.ndarray, y: np.ndarray) -> None:
    """Percentile bands of ``y`` (steps, agents) over the agents."""
    p = np.percentile(y, [5, 25, 50, 75, 95], axis=1)
    ax.fill_between(t, p[0], p[4], color="0.85", label="5-95 %")
    ax.fill_between(t, p[1], p[3], color="0.65", label="25-75 %")
    ax.plot(t, p[2], color="k", lw=0.8, label="median")


def errors(t: np.ndarray, enorm: np.ndarray, threshold: np.ndarray,
           event_steps: Sequence[Sequence[int]], path: Path,
           title: str = "Measurement error and threshold") -> Path:
    """Paper Fig. 3: ``||e_i||`` against the threshold, events marked.

    Beyond ``MAX_PANELS`` agents: the ``MAX_PANELS - 1`` agents with the most events, then one
    panel of every agent (min-max band and median of ``||e_i||`` over the agents).
    """
    N = enorm.shape[1]
    shown = list(range(N)) if N <= MAX_PANELS else busiest(event_steps, MAX_PANELS - 1)
    rows = len(shown) + (N > MAX_PANELS)
    fig, axes = plt.subplots(rows, 1, figsize=(7, 1.6 * rows), sharex=True, squeeze=False)
    ylim = (max(1e-8, float(threshold.min()) / 100), float(threshold.max()) * 2)
    for ax, i in zip(axes[:, 0], shown):
        # log scale: the threshold decays by orders of magnitude and e resets to 0 at events
        ax.semilogy(t, np.maximum(enorm[:, i], 1e-16), lw=0.8, label=r"$\|e_i\|$")
        ax.semilogy(t, threshold, "k--", lw=0.8, label="threshold")
        steps = np.asarray(event_steps[i], dtype=int)
        if steps.size:
            ax.semilogy(t[steps], enorm[steps, i], "r.", ms=3, label="event")
        ax.set_ylabel(f"agent {i + 1}" + ("" if N <= MAX_PANELS else f"\n{steps.size} ev"))
    if N > MAX_PANELS:
        ax = axes[-1, 0]
        # e_i resets to 0 at every event, so the minimum is always near 0: show the upper part
        p = np.percentile(np.maximum(enorm, 1e-16), [25, 50, 75], axis=1)
        ax.fill_between(t, p[0], p[2], color="0.75", label="25-75 %")
        ax.semilogy(t, p[1], "b", lw=0.8, label="median")
        ax.semilogy(t, enorm.max(axis=1), "r", lw=0.5, label="max")
        ax.semilogy(t, threshold, "k--", lw=0.8, label="threshold")
        ax.set_ylabel(f"all {N}")
        ax.legend(fontsize=7, loc="lower left", ncol=4)
        title = f"{title}:\nthe {len(shown)} agents with most events, then all {N}"
    for ax in axes[:, 0]:
        ax.set_ylim(*ylim)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="upper right", ncol=3)
    axes[-1, 0].set_xlabel("t (s)")
    fig.suptitle(title)
    return _save(fig, path)


def raster(event_times: Sequence[Sequence[float]], T: float, path: Path,
           title: str = "Events (t = 0 omitted)") -> Path:
    """One row per agent, one tick per event."""
    N = len(event_times)
    fig, ax = plt.subplots(figsize=(7, 0.35 * N + 1.2))
    ax.eventplot([list(e) for e in event_times], lineoffsets=np.arange(1, N + 1), linelengths=0.7)
    ax.set_yticks(np.arange(1, N + 1))
    ax.set_ylabel("agent")
    ax.set_xlim(0, T)
    ax.set_xlabel("t (s)")
    ax.set_title(title)
    return _save(fig, path)


# the first curve solid and wide, the others dashed and dotted over it: a curve equal to an
# earlier one (the network and its reference, bit for bit) still shows both
STYLES = ((1.8, "-"), (1.1, "--"), (1.1, ":"), (1.1, "-."))


def consensus(curves: Mapping[str, tuple[np.ndarray, np.ndarray]], path: Path,
              title: str = r"Consensus error $\|\delta(t)\|$") -> Path:
    """``||delta(t)||`` on a log scale, one line per labelled run."""
    return _save(consensus_figure(curves, title), path)


def consensus_figure(curves: Mapping[str, tuple[np.ndarray, np.ndarray]], title: str) -> plt.Figure:
    """The figure of :func:`consensus`; a curve identical to an earlier one says so."""
    fig, ax = plt.subplots(figsize=(7, 3.2))
    drawn: list[tuple[str, np.ndarray, np.ndarray]] = []
    for k, (label, (t, err)) in enumerate(curves.items()):
        same = next((other for other, t2, e2 in drawn
                     if np.array_equal(t, t2) and np.array_equal(err, e2)), None)
        lw, ls = STYLES[0] if k == 0 else STYLES[1 + (k - 1) % (len(STYLES) - 1)]
        ax.semilogy(t, np.maximum(err, 1e-18), lw=lw, ls=ls,
                    label=label if same is None else f"{label} (identical to {same})")
        drawn.append((label, t, err))
    ax.set_xlabel("t (s)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    ax.set_title(title)
    return fig


@dataclass(frozen=True)
class ParetoPanel:
    """One panel of :func:`pareto`: per rule its ``(error, events)`` points and envelope."""

    xlabel: str
    curves: Mapping[str, tuple[Sequence[tuple[float, float]], Sequence[tuple[float, float]]]]
    floor: float
    marks: Sequence[float] = ()


# errors past this multiple of the noise floor are runs that diverged (a period too long):
# shown as a count, off the axis, which would otherwise span twenty decades
DIVERGED = 20.0


def pareto(panels: Sequence[ParetoPanel], path: Path, title: str) -> Path:
    """Events against error (log-log): grid points as dots, each rule's envelope as a line,
    the noise floor as a black and the matched error levels as dotted vertical lines."""
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4.2), squeeze=False)
    for ax, panel in zip(axes[0], panels):
        errors = [e for dots, _ in panel.curves.values() for e, _ in dots]
        off = sum(e > DIVERGED * panel.floor for e in errors)
        if off:
            shown = [e for e in errors if e <= DIVERGED * panel.floor] + [panel.floor]
            ax.set_xlim(min(shown) / 1.2, max(shown) * 1.2)
            ax.text(0.98, 0.02, f"{off} points past {DIVERGED:g}x the floor (diverged) off the axis",
                    transform=ax.transAxes, ha="right", va="bottom", fontsize=7)
        for rule, (dots, env) in panel.curves.items():
            line, = ax.plot([e for e, _ in env], [n for _, n in env], "-", lw=1.5, label=rule)
            ax.plot([e for e, _ in dots], [n for _, n in dots], "o", ms=3, alpha=0.6,
                    color=line.get_color())
        ax.axvline(panel.floor, color="k", lw=1, label="periodic (noise floor)")
        for x in panel.marks:
            ax.axvline(x, color="grey", lw=0.8, ls=":")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(panel.xlabel)
        ax.set_ylabel("events after t = 0 (mean over seeds)")
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title)
    return _save(fig, path)


def _save(fig: plt.Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
