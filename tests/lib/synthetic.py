"""A run folder made from the reference simulator, for views of many agents.

Two cores cannot run 100 agent processes in real time (docs/performance.md), so
the figures, dashboard and report at N = 100 are looked at on a folder written from the
reference: the same files, in the same format, as ``etcnet run`` writes (``agent_summaries.jsonl``
with full-precision states, ``telemetry.jsonl`` every few steps, ``events.jsonl``, ``log.txt``),
then the same ``write_outputs`` as a network run. Usage::

    python -m tests.lib.synthetic OUT [--N 100] [--T 20]
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import numpy as np

from devkit.graphs import random_scenario_text
from protocol.reference import Reference
from protocol.scenario import load
from supervisor.runfolder.recorder import Recorder
from supervisor.runfolder.report import write_outputs
from supervisor.runfolder.result import RunResult

EVERY = 5  # telemetry every this many steps, as etcnet run's default


def write_run(out: Path, N: int = 100, T: float = 20.0, seed: int = 1,
              scenario: Path | None = None, rule: str = "zero-input", c1: float = 0.05) -> Path:
    """Write a complete run folder under ``out`` from the reference run of a scenario.

    The default is zero-input with a small ``c1``: many events, and fast (the predictor's step
    costs 7 times more at N = 100).
    """
    out.mkdir(parents=True, exist_ok=True)
    path = out / "scenario.toml"
    if scenario is None:
        path.write_text(random_scenario_text(N, T, seed).replace("c1 = 0.6", f"c1 = {c1}"))
    else:
        shutil.copyfile(scenario, path)
    sc = load(path).with_rule(rule)
    ref = Reference(sc)
    _, trace = ref.run()
    t0 = 1.0e9  # a wall instant; scale 1
    rec = Recorder(out)
    rec.log(f"run synthetic: {sc.name}, rule {sc.trigger.rule}, N = {sc.N}, scale 1", echo=False)
    summaries = {}
    thr = trace.threshold
    for s in range(0, sc.run.steps + 1, EVERY):
        for i, core in enumerate(ref.cores):
            c = _counters(s, trace.event_steps[i])
            rec.jsonl("telemetry.jsonl", {"agent": i + 1, **c, "x": trace.x[s, i].tolist(),
                                          "e": float(trace.error_norm[s, i]),
                                          "threshold": float(thr[s]), "wall": t0 + s * sc.run.h})
    for i, steps in enumerate(trace.event_steps):
        for k, s in enumerate([0, *steps]):
            rec.jsonl("events.jsonl", {"agent": i + 1, "seq": k, "step": s, "t": s * sc.run.h,
                                       "x": trace.x[s, i].tolist(), "wall": t0 + s * sc.run.h})
    for i, core in enumerate(ref.cores):
        summary = {**_counters(sc.run.steps, trace.event_steps[i]),
                   "event_steps": list(trace.event_steps[i]),
                   "x": trace.x[:, i].ravel().tolist(), "e": trace.error_norm[:, i].tolist(),
                   "restarts": [], "sent": {"events": len(trace.event_steps[i]) + 1,
                                            "event_bytes": 0, "handshake": 0},
                   "max_lag": 0.0, "overrun_steps": []}
        summaries[i + 1] = summary
        rec.jsonl("agent_summaries.jsonl", {"agent": i + 1, **summary})
    result = RunResult(sc, path, out, "synthetic", 1.0, summaries, ["stopped"] * sc.N, t0=t0,
                       log_wall0=rec.wall_start)
    write_outputs(result, rec)
    rec.close()
    return out


def _counters(step: int, event_steps: list[int]) -> dict:
    done = int(np.searchsorted(event_steps, step, side="right"))
    return {"step": step, "events": done, "late": 0, "stale": 0, "superseded": 0, "overruns": 0,
            "rejected": {}, "gaps": 0, "refetched": 0, "unrecovered": 0, "queries": 0,
            "duplicates": 0}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("out")
    ap.add_argument("--N", type=int, default=100)
    ap.add_argument("--T", type=float, default=20.0)
    ap.add_argument("--rule", default="zero-input")
    a = ap.parse_args()
    print(write_run(Path(a.out), a.N, a.T, rule=a.rule))
