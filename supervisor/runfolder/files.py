"""Writing a reference trace to CSV files."""

from __future__ import annotations

import csv
import json
import re
import shutil
from pathlib import Path

import numpy as np

from protocol.errors import EtcnetError
from protocol.reference import Trace, consensus_error

# files that mark a folder as etcnet's output (a run's, a replay's or reproduce's)
OUTPUT_MARKS = ("summary.json", "log.txt", "report.md", "events.jsonl", "table.json")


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


def label(text: str) -> str:
    """``text`` fit for a file name: ``periodic(period=12)`` -> ``periodic-period-12``."""
    return re.sub(r"[^A-Za-z0-9._-]+", "-", text).strip("-")


def fresh_folder(out: Path, overwrite: bool, flag: str = "--out") -> Path:
    """Make sure ``out`` is a folder to write a new run into.

    Writing over an old run mixes the two (``events.jsonl`` and ``log.txt`` are appended to), so
    a folder that holds anything is refused; ``overwrite`` empties it first, but only if it
    holds etcnet output (never a folder of something else).
    """
    if out.exists() and not out.is_dir():
        raise EtcnetError(f"{flag} {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".etcnet-write-test"  # a folder we can make but not write is no better
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise EtcnetError(f"{flag} {out}: expected a writable folder ({exc.strerror})") from None
    if not any(out.iterdir()):
        return out
    if not overwrite:
        raise EtcnetError(f"{flag} {out}: the folder already holds files (an earlier run?); "
                          "choose a new folder, or pass --overwrite to replace that run")
    if not any((out / m).exists() for m in OUTPUT_MARKS):
        raise EtcnetError(f"{flag} {out}: --overwrite empties only a folder of etcnet output "
                          f"(one of {', '.join(OUTPUT_MARKS)}); this one holds something else")
    shutil.rmtree(out)
    out.mkdir(parents=True)
    return out
