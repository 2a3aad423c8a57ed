"""Writing a reference trace to CSV files."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from protocol.reference import Trace, consensus_error


def write_trace(trace: Trace, out: Path) -> list[Path]:
    """``trajectories.csv``, ``errors.csv`` and ``events.csv`` under ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    S1, N, n = trace.x.shape
    traj = out / "trajectories.csv"
    header = ["t"] + [f"x{i + 1}_{k + 1}" for i in range(N) for k in range(n)] + ["consensus_error"]
    body = np.column_stack([trace.t, trace.x.reshape(S1, N * n), consensus_error(trace.x)])
    np.savetxt(traj, body, delimiter=",", header=",".join(header), comments="", fmt="%.17g")
    errs = out / "errors.csv"
    header = ["t"] + [f"e{i + 1}" for i in range(N)] + ["threshold"]
    body = np.column_stack([trace.t, trace.error_norm, trace.threshold])
    np.savetxt(errs, body, delimiter=",", header=",".join(header), comments="", fmt="%.17g")
    ev = out / "events.csv"
    dt = float(trace.t[1] - trace.t[0]) if len(trace.t) > 1 else 0.0
    with ev.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["agent", "step", "t"])
        for i, steps in enumerate(trace.event_steps):
            for s in steps:
                w.writerow([i + 1, s, f"{s * dt:.10g}"])
    return [traj, errs, ev]


def write_json(obj: dict, path: Path) -> None:
    """Pretty JSON with a trailing newline."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, indent=2) + "\n")
