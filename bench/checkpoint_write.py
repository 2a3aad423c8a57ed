"""What checkpointing costs an agent, beside the step it has to fit in, on a quiet disk and on
a busy one.

Usage: python bench/checkpoint_write.py [--scale 4] [--busy-mb 300]

Runs the paper's example with ``etcnet run --restart`` (every agent checkpoints every 20
steps and after each record it sends) on a quiet disk, again while another process writes
``--busy-mb`` MB files to the same file system and syncs them, in a loop (what an image build or
a container being made does beside a run), and once without checkpoints; prints the time a
checkpoint took in the agents' loops (its pickle, handed to the writer thread: median, p99, max),
late records and overruns of each run.
Then, on the busy disk, the two ways of writing one checkpoint of the largest size the run
wrote, side by side: in place into a slot file (agent/checkpoint.py) and a temporary file
renamed over the old one (what it did before).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
BUSY = """
import os, sys
path, mb = sys.argv[1], int(sys.argv[2])
chunk = bytes(1 << 20)
while True:
    with open(path, "wb") as f:
        for _ in range(mb):
            f.write(chunk)
        os.fsync(f.fileno())
"""


def run(out: Path, scale: float, *extra: str) -> list[dict]:
    subprocess.run([sys.executable, "-m", "supervisor", "run", str(REPO / "scenarios" / "paper.toml"),
                    "--scale", str(scale), "--out", str(out), *extra], cwd=REPO, check=True,
                   stdout=subprocess.DEVNULL)
    return [json.loads(x) for x in (out / "agent_summaries.jsonl").read_text().splitlines()]


@contextmanager
def busy_disk(folder: Path, mb: int):
    """Another process writing ``mb`` MB files to ``folder`` and syncing them, until the end."""
    proc = subprocess.Popen([sys.executable, "-c", BUSY, str(folder / "busy.bin"), str(mb)])
    try:
        yield
    finally:
        proc.kill()
        proc.wait()
        (folder / "busy.bin").unlink(missing_ok=True)


def line(name: str, summaries: list[dict]) -> str:
    late = sum(s["late"] for s in summaries)
    text = f"{name:<34} late {late:>3}, overruns {sum(s['overruns'] for s in summaries):>3}"
    times = np.concatenate([s["checkpoint_s"] for s in summaries]) * 1e3
    if times.size:
        text += (f"; {times.size} checkpoints, ms in the loop median {np.median(times):.3f}, "
                 f"p99 {np.percentile(times, 99):.3f}, max {times.max():.3f}")
    return text


def one_write(folder: Path, size: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """ms per checkpoint of ``size`` bytes, n each, alternating: in place, renamed over."""
    blob = os.urandom(size)
    fd = os.open(folder / "slot.ckpt", os.O_RDWR | os.O_CREAT, 0o644)
    inplace, renamed = [], []
    for _ in range(n):
        t = time.perf_counter()
        os.pwrite(fd, blob, 0)
        inplace.append(time.perf_counter() - t)
        t = time.perf_counter()
        with open(folder / "r.tmp", "wb") as f:
            f.write(blob)
        os.replace(folder / "r.tmp", folder / "r.ckpt")
        renamed.append(time.perf_counter() - t)
        time.sleep(0.01)  # a checkpoint every step at scale 1
    os.close(fd)
    return np.array(inplace) * 1e3, np.array(renamed) * 1e3


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=4.0)
    ap.add_argument("--busy-mb", type=int, default=300)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        quiet = run(base / "ckpt", a.scale, "--restart")
        with busy_disk(base, a.busy_mb):
            busy = run(base / "busy", a.scale, "--restart")
        without = run(base / "plain", a.scale)
        size = max(p.stat().st_size for p in (base / "ckpt" / "checkpoints").glob("*.ckpt*"))
        with busy_disk(base, a.busy_mb):
            inplace, renamed = one_write(base, size, 300)
    print(f"paper's example at scale {a.scale} (a step {10.0 / a.scale:.2f} ms), 6 agents; "
          f"largest checkpoint {size / 1024:.0f} KiB")
    print(line("--restart, quiet disk", quiet))
    print(line(f"--restart, busy disk ({a.busy_mb} MB + sync)", busy))
    print(line("no checkpoints", without))
    print(f"one checkpoint of {size / 1024:.0f} KiB on the busy disk, 300 each, alternating:")
    for name, t in (("in place (slot file)", inplace), ("temporary file renamed over", renamed)):
        print(f"  {name:<28} median {np.median(t):.3f} ms, p99 {np.percentile(t, 99):.3f}, "
              f"max {t.max():.3f}")
    print(f"  renamed / in place: median {np.median(renamed) / np.median(inplace):.1f}x, "
          f"max {renamed.max() / inplace.max():.0f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
