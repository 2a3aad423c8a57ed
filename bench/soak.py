"""Soak: a long real run with events; memory, CPU, late records and overruns minute by minute.

Usage: python bench/soak.py [--N 50] [--minutes 10] [--scale 1] [--rate 1.5] [--every 10]
                            [--rt-priority P]

One ``etcnet run`` of a random digraph of N agents with about ``--rate`` events per agent per
second (bench/loads.py; c1 found on a 60 s reference run and kept for the whole horizon: the
threshold's decay is slow), for ``--minutes`` of wall time. Every ``--every`` seconds the RSS
of every agent and of the supervisor (with its embedded router) is read from /proc, and their
CPU from schedstat. Per minute: CPU per agent-step (agents, supervisor), and from the agents'
telemetry (its counters, cumulative) late records and overruns. At the end: every process's
RSS growth after the first minute (limit 5 %), agents lost, events equal to the reference.
With ``--rt-priority P`` the run is ``etcnet run --rt-priority P`` (transport/sched.py).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from bench.loads import with_events  # noqa: E402
from bench.realtime import run_ns_or_0, when_idle  # noqa: E402

H = 0.01
# RSS may grow this much after the first minute
GROWTH_LIMIT = 0.05
# the scenario's c1 is found on this much simulated time, then used for the whole run
SEARCH_T = 60.0


def rss_kb(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


def sample(pids: dict[str, int]) -> dict[str, tuple[int | None, int]]:
    """(RSS in kB, run ns) of each named process now, read under ``SCHED_IDLE``
    (:func:`bench.realtime.when_idle`: not a core taken from the run every 10 s)."""
    def read() -> dict[str, tuple[int | None, int]]:
        return {name: (rss_kb(pid), run_ns_or_0(pid)) for name, pid in pids.items()}
    return when_idle(read)


def scenario(N: int, T: float, rate: float) -> str:
    loaded = with_events(N, SEARCH_T, rate)
    print(f"N = {N}: c1 = {loaded.c1:.6g}, {loaded.events} events in {SEARCH_T:g} s of the "
          "reference", file=sys.stderr, flush=True)
    return loaded.text.replace(f"T = {SEARCH_T}", f"T = {T}")


def telemetry_by_minute(out: Path, t0: float, minutes: int) -> list[tuple[int, int]]:
    """Late records and overruns of all agents at the end of each minute (the latest sample
    of each agent before it; counters are cumulative), as increments per minute."""
    last: dict[int, dict] = {}
    ends = [t0 + 60 * (m + 1) for m in range(minutes)]
    totals, k = [], 0
    lines = (out / "telemetry.jsonl").read_text().splitlines() if (out / "telemetry.jsonl").exists() else []
    for line in lines + [None]:
        obj = json.loads(line) if line else None
        while k < len(ends) and (obj is None or obj["wall"] > ends[k]):
            totals.append((sum(v["late"] for v in last.values()),
                           sum(v["overruns"] for v in last.values())))
            k += 1
        if obj is not None:
            last[obj["agent"]] = obj
    return [(a[0] - b[0], a[1] - b[1]) for a, b in zip(totals, [(0, 0)] + totals[:-1])]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--N", type=int, default=50)
    ap.add_argument("--minutes", type=int, default=10)
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--rate", type=float, default=1.5)
    ap.add_argument("--every", type=float, default=10.0, help="seconds between two samples")
    ap.add_argument("--rt-priority", type=int, default=0, metavar="P",
                    help="etcnet run --rt-priority P (root or CAP_SYS_NICE)")
    a = ap.parse_args()
    T = 60.0 * a.minutes * a.scale
    with tempfile.TemporaryDirectory() as tmp:
        sc, out = Path(tmp) / "soak.toml", Path(tmp) / "run"
        sc.write_text(scenario(a.N, T, a.rate))
        sup = subprocess.Popen([sys.executable, "-m", "supervisor", "run", str(sc), "--scale",
                                str(a.scale), "--out", str(out),
                                *(["--rt-priority", str(a.rt_priority)] if a.rt_priority else [])],
                               stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, text=True, cwd=REPO)
        t0, pids = None, {}
        log = out / "log.txt"
        while t0 is None and sup.poll() is None:
            text = log.read_text() if log.exists() else ""
            m = re.search(r"start: t0 = ([0-9.]+)", text)
            t0 = float(m.group(1)) if m else None
            time.sleep(0.2)
        if t0 is None:
            sys.exit(f"soak: the run did not start: {sup.stderr.read().strip()[-300:]}")
        pids = {f"agent {a_}": int(p) for a_, p in re.findall(r"agent (\d+): pid (\d+)", log.read_text())}
        pids["supervisor"] = sup.pid
        samples: list[tuple[float, dict]] = []
        # the last samples stop half an interval before the end: the summaries are built then
        while sup.poll() is None and time.time() + a.every / 2 < t0 + 60 * a.minutes:
            samples.append((time.time(), sample(pids)))
            time.sleep(max(0.0, t0 + a.every * len(samples) - time.time()))
        code = sup.wait()
        report(a, out, t0, samples, code)


def report(a, out: Path, t0: float, samples: list[tuple[float, dict]], code: int) -> None:
    load = Path("/proc/loadavg").read_text().split()[:3]
    per_min = telemetry_by_minute(out, t0, a.minutes)
    agents = [k for k in samples[0][1] if k.startswith("agent")]
    print(f"soak: N = {a.N}, scale {a.scale:g}, {a.minutes} min, exit {code}, load at the end {' '.join(load)}")
    print(f"{'minute':>6} {'agent us/step':>13} {'sup us/step':>11} {'late':>6} {'overruns':>8} "
          f"{'agent RSS MB (min-max)':>22} {'sup RSS MB':>10}")
    steps_per_s = a.N * a.scale / H
    for m in range(a.minutes):
        window = [s for s in samples if t0 + 60 * m <= s[0] <= t0 + 60 * (m + 1)]
        if len(window) < 2:
            continue
        (w0, s0), (w1, s1) = window[0], window[-1]
        cpu = lambda names: sum(s1[n][1] - s0[n][1] for n in names) / 1e3 / (steps_per_s * (w1 - w0))  # noqa: E731
        rss = [s1[n][0] / 1024 for n in agents if s1[n][0]]
        late, over = per_min[m] if m < len(per_min) else ("-", "-")
        print(f"{m + 1:>6} {cpu(agents):>13.1f} {cpu(['supervisor']):>11.1f} {late:>6} {over:>8} "
              f"{min(rss):>10.1f}-{max(rss):<11.1f} {(s1['supervisor'][0] or 0) / 1024:>10.1f}")
    growth = {}
    first = [s for s in samples if s[0] >= t0 + 60]
    for name in samples[0][1]:
        base = first[0][1][name][0] if first else None
        end = [s[1][name][0] for s in samples if s[1][name][0]]
        if base and end:
            growth[name] = end[-1] / base - 1
    worst = max(growth, key=growth.get)
    print(f"RSS growth after the first minute: worst {worst} {100 * growth[worst]:+.1f} %, "
          f"{sum(g > GROWTH_LIMIT for g in growth.values())} processes above "
          f"{100 * GROWTH_LIMIT:.0f} % (of {len(growth)})")
    summary = out / "summary.json"
    if summary.exists():
        s = json.loads(summary.read_text())
        print(f"agents lost: {len(s['agents_lost'])}; events {s['events_total']} "
              f"(reference {s['reference']['events_total']}), equal: {s.get('events_equal_reference')}; "
              f"late {sum(v or 0 for v in s['late_records'])}, overruns {sum(v or 0 for v in s['overruns'])}")


if __name__ == "__main__":
    main()
