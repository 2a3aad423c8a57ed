"""The reference simulator at scale: wall time, CPU, max RSS and events of ``etcnet simulate``.

Usage: python bench/reference_scale.py [--cases 200:2,500:1] [--c1 0.6] [--before REV]
                                      [--before-timeout 400]

Each case ``N:T`` is a random digraph with a spanning tree (``bench/realtime.py``'s
``random_scenario``, predictor rule, h = 0.01 s, threshold ``c1`` 0.6 unless ``--c1``: at 0.6
these runs have no event after t = 0, at 0.05 they have many) run by ``etcnet simulate --json`` in a child
process; its CPU and maximum resident set come from ``os.wait4`` of that child. With
``--before REV``, the same scenario is also run by the code of git revision REV (its
``protocol/`` and ``supervisor/``, extracted to a temporary folder), side by side, with
whether the events are equal and the relative difference of the final consensus error; a
run past ``--before-timeout`` seconds is stopped and shown as such.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from bench.realtime import random_scenario  # noqa: E402


def simulate(scenario: Path, code: Path, timeout: float, out: Path) -> dict:
    """One ``simulate --json`` child of ``code``: wall s, CPU s and max RSS MB (from
    ``os.wait4`` of that child), its summary (None when stopped at ``timeout``)."""
    env = {**os.environ, "PYTHONPATH": str(code)}
    t0 = time.monotonic()
    with out.open("w") as f:
        proc = subprocess.Popen([sys.executable, "-m", "supervisor", "simulate", str(scenario),
                                 "--json", "--force"], stdout=f, stderr=subprocess.DEVNULL,
                                env=env, cwd=code, start_new_session=True)
    stop = threading.Timer(timeout, os.killpg, (proc.pid, signal.SIGKILL))
    stop.start()
    _, status, usage = os.wait4(proc.pid, 0)
    stop.cancel()
    proc.returncode = os.waitstatus_to_exitcode(status)
    text = out.read_text()
    return {"wall": time.monotonic() - t0, "cpu": usage.ru_utime + usage.ru_stime,
            "rss_mb": usage.ru_maxrss / 1024,
            "summary": json.loads(text) if proc.returncode == 0 and text else None}


def extract(rev: str, into: Path) -> Path:
    """The tree of ``rev`` (protocol/, supervisor/, agent/) in ``into``."""
    tar = subprocess.run(["git", "-C", str(REPO), "archive", rev, "protocol", "supervisor", "agent"],
                         check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=tar, check=True)
    return into


def row(label: str, r: dict) -> str:
    s = r["summary"]
    if s is None:
        return f"{label:>10} {'> ' + format(r['wall'], '.0f'):>8} {'':>7} {'':>7}  (stopped)"
    return (f"{label:>10} {r['wall']:>8.1f} {r['cpu']:>7.1f} {r['rss_mb']:>7.0f} "
            f"{s['events_total']:>7} {s['consensus_error_final']:>12.6e}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cases", default="200:2,500:1", help="N:T pairs")
    ap.add_argument("--c1", type=float, default=0.6, help="threshold c1 of the scenarios")
    ap.add_argument("--before", help="git revision to run side by side")
    ap.add_argument("--before-timeout", type=float, default=400.0)
    a = ap.parse_args()
    cases = [(int(c.split(":")[0]), float(c.split(":")[1])) for c in a.cases.split(",")]
    print(f"{'N':>4} {'T s':>4} {'code':>10} {'wall s':>8} {'cpu s':>7} {'RSS MB':>7} {'events':>7} "
          f"{'final error':>12}")
    with tempfile.TemporaryDirectory() as tmp:
        old = None
        if a.before:
            (Path(tmp) / "before").mkdir()
            old = extract(a.before, Path(tmp) / "before")
        for N, T in cases:
            sc = Path(tmp) / f"random{N}.toml"
            sc.write_text(random_scenario(N, T).replace("c1 = 0.6", f"c1 = {a.c1}"))
            now = simulate(sc, REPO, 3600, Path(tmp) / "now.json")
            print(f"{N:>4} {T:>4g} {row('this', now)}", flush=True)
            if old is None:
                continue
            then = simulate(sc, old, a.before_timeout, Path(tmp) / "then.json")
            print(f"{N:>4} {T:>4g} {row(a.before[:10], then)}", flush=True)
            if now["summary"] and then["summary"]:
                fa, fb = now["summary"]["consensus_error_final"], then["summary"]["consensus_error_final"]
                same = now["summary"]["events"] == then["summary"]["events"]
                print(f"{'':>9} events equal per agent: {same}; final error rel. diff "
                      f"{abs(fa - fb) / abs(fb):.1e}")


if __name__ == "__main__":
    main()
