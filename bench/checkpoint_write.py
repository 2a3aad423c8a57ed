"""What checkpointing costs an agent, beside the step it has to fit in.

Usage: python bench/checkpoint_write.py [--scale 4]

Runs the paper's example with ``etcnet run --restart`` (every agent checkpoints every 20
steps and before each record it sends) and, in the same invocation, without it; prints the
checkpoint write times the agents measured (median, p99, max), the wall time of one step,
and the overruns of both runs.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def run(out: Path, scale: float, *extra: str) -> list[dict]:
    subprocess.run([sys.executable, "-m", "supervisor", "run", str(REPO / "scenarios" / "paper.toml"),
                    "--scale", str(scale), "--out", str(out), *extra], cwd=REPO, check=True,
                   stdout=subprocess.DEVNULL)
    return [json.loads(x) for x in (out / "agent_summaries.jsonl").read_text().splitlines()]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=4.0)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        with_ckpt = run(Path(tmp) / "ckpt", a.scale, "--restart")
        without = run(Path(tmp) / "plain", a.scale)
        size = max(p.stat().st_size for p in (Path(tmp) / "ckpt" / "checkpoints").glob("*.ckpt"))
    times = np.concatenate([s["checkpoint_s"] for s in with_ckpt]) * 1e3
    step_ms = 10.0 / a.scale  # h = 0.01 s
    print(f"checkpoints written: {times.size} by 6 agents, largest file {size / 1024:.0f} KiB")
    print(f"write time ms: median {np.median(times):.3f}, p99 {np.percentile(times, 99):.3f}, "
          f"max {times.max():.3f}; one step {step_ms:.2f} ms (median / step = "
          f"{np.median(times) / step_ms:.3f})")
    print(f"overruns with checkpoints {sum(s['overruns'] for s in with_ckpt)}, "
          f"without {sum(s['overruns'] for s in without)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
