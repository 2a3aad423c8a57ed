"""Scale: launch time, CPU per agent-step, overruns and deliveries of real runs, beside the floor.

Usage: python bench/scale.py [--sizes 6,20,50,100,200] [--T 4] [--scale 1] [--clean 0.25,0.5,1,2]
                             [--repeat 1] [--rt-priority P] [--load quiet,events] [--rate 1.5]
                             [--delay D] [--probe]

For each N (the paper's example for 6, random digraphs with a spanning tree otherwise), one
``etcnet run`` at ``--scale``: seconds from launch to the start (t0), CPU per agent-step in the
real-time phase (the middle 80 % of it, read from /proc/*/task/*/schedstat: the agents apart from the supervisor,
whose process holds the embedded router), overruns, late records, max lag, equality with the
reference. Then, in the same invocation, N floor processes (``bench/floor.py``: a client session
of an ``etcnet router``, 3 subscribers drained each step, a put every 50 steps, a 2 x 2
matrix-vector product, a sleep to the deadline) for the same wall time, and the ratio.
With ``--clean``, each N is also run at those scales until the first with an overrun or a late
record, to give the largest clean scale. With ``--repeat R``, each N runs R pairs (a real run,
then its floor), every pair on its own row, and a median row after them (this machine's CPU
per step moves by up to 2x from one minute to the next, the floor's as much as the runs').
With ``--rt-priority P``, the run is ``etcnet run --rt-priority P`` (the records' path under
SCHED_FIFO: transport/sched.py) and the floor does the same: its processes' Zenoh and callback
threads and its router's Zenoh threads at P, a process's main thread at P - 1 from the wake
before a put to the put.

``--load`` says which scenario families run per N: ``quiet`` (the above: few or no events in
T) and ``events`` (a random digraph of N agents whose threshold gives about ``--rate`` events
per agent per second, c1 found with the reference simulator: bench/loads.py). Beside an
``events`` run the floor sends too (``bench/floor.py --plan``): each floor process puts a
payload of the encoded size of a record at that N, at its agent's event steps of the
reference run, to its agent's in-neighbours' keys, put as the records are, and its deliveries
are held against the same deadlines. A second table gives every load's deliveries: events per
second, deliveries, late (the agents' count: applied after their due boundary), after the
deadline (arrival stamp past it), arrival minus deadline over every delivery (p50, p99, max),
arrival minus publish (p99), the senders' publish lag (p99), and the same for the floor, with
the agents' late count and p99s as ratios to the floor's (bench/deliveries.py); a third, the
deliveries after their deadline by the records stamped at their step (``by_burst``). ``--load
paper`` (``--sizes 6``) is the paper's example over its own 20 s with the sending floor;
``--delay D`` sets run.delay of the events and paper scenarios; ``--probe`` puts a client on
the run's router (bench/probe.py) and splits arrival minus publish at the router's ingress.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from agent.runtime import phase_offset  # noqa: E402
from bench.deliveries import BURST_TOP, deliveries, floor_deliveries, router_split  # noqa: E402
from bench.loads import Loaded, record_size, with_events  # noqa: E402
from protocol.reference import simulate  # noqa: E402
from protocol.scenario import from_mapping  # noqa: E402
from bench.realtime import paper, random_scenario, run_ns_or_0, when_idle  # noqa: E402
from devkit.processes import stop  # noqa: E402
from transport.config import free_port  # noqa: E402

H = 0.01
# the floor processes start this long after the last said it was ready
FLOOR_LEAD_S = 0.5


def cpu_of(pids: list[int], idle: bool = True) -> float:
    """CPU seconds of the live processes among ``pids``, every thread, from the scheduler's
    own account in nanoseconds (/proc/<pid>/task/*/schedstat): the 10 ms ticks of
    /proc/<pid>/stat are too coarse for the 0.2 s window of a T = 4 s run at scale 16.
    With ``idle``, read under ``SCHED_IDLE`` (:func:`bench.realtime.when_idle`), in the order
    given, so that each process's two reads are about the window apart; without, at once (a
    read whose instant matters more than its CPU, on a saturated machine)."""
    def read() -> int:
        return sum(run_ns_or_0(pid) for pid in pids)
    return (when_idle(read) if idle else read()) / 1e9


def wait_until(instant: float) -> None:
    delay = instant - time.time()
    if delay > 0:
        time.sleep(delay)


def window(t0: float, wall: float) -> tuple[float, float]:
    """The middle 80 % of the real-time phase: no start-up, no shutdown."""
    return t0 + 0.1 * wall, t0 + 0.9 * wall


def real_run(text: str, N: int, scale: float, T: float, tmp: Path, rt_priority: int = 0,
             probe: bool = False) -> dict:
    sc = tmp / f"s{N}-{scale:g}.toml"
    out = Path(tempfile.mkdtemp(prefix=f"run{N}-{scale:g}-", dir=tmp))  # its own folder each run
    sc.write_text(text)
    where, watcher = [], None
    if probe:  # the run's router on a known port, a probe client on it (bench/probe.py)
        endpoint, run_id = f"tcp/127.0.0.1:{free_port()}", f"probe{time.monotonic_ns()}"
        where = ["-l", endpoint, "--run-id", run_id]
        watcher = subprocess.Popen([sys.executable, str(REPO / "bench" / "probe.py"), endpoint,
                                    run_id, str(out / "probe.json")], stdout=subprocess.DEVNULL)
    launch = time.time()
    sup = subprocess.Popen([sys.executable, "-m", "supervisor", "run", str(sc), "--scale", str(scale),
                            "--out", str(out), *where,
                            *(["--rt-priority", str(rt_priority)] if rt_priority else [])],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                           text=True, cwd=REPO)
    try:
        return _measured(sup, out, N, scale, T, launch)
    finally:
        if watcher is not None:
            watcher.terminate()
            watcher.wait(timeout=30)


def _measured(sup: subprocess.Popen, out: Path, N: int, scale: float, T: float,
              launch: float) -> dict:
    """The figures of the run ``sup`` writes to ``out``, CPU read while it runs."""
    log = out / "log.txt"
    t0 = None
    pids: dict[int, int] = {}
    while t0 is None and sup.poll() is None:
        # the supervisor's own log says when it starts; read it as it grows
        text_now = log.read_text() if log.exists() else ""
        pids = {int(a): int(p) for a, p in re.findall(r"agent (\d+): pid (\d+)", text_now)}
        m = re.search(r"start: t0 = ([0-9.]+)", text_now)
        t0 = float(m.group(1)) if m else None
        time.sleep(0.05)
    if t0 is None:
        return {"error": (sup.stderr.read() or "no start").strip().splitlines()[-1:]}
    wall = T / scale
    a, b = window(t0, wall)
    wait_until(a)
    agents0, sup0 = cpu_of(list(pids.values())), cpu_of([sup.pid])
    wait_until(b)
    agents1, sup1 = cpu_of(list(pids.values())), cpu_of([sup.pid])
    code = sup.wait(timeout=wall + 120)
    steps = N * (b - a) * scale / H
    r = {"launch_to_start": t0 - launch, "agent_us": 1e6 * (agents1 - agents0) / steps,
         "sup_us": 1e6 * (sup1 - sup0) / steps, "code": code}
    summary = out / "summary.json"
    if summary.exists():
        s = json.loads(summary.read_text())
        total = lambda key: sum(v or 0 for v in s[key])  # noqa: E731  (None: no summary)
        r.update(overruns=total("overruns"), late=total("late_records"),
                 max_lag_ms=1e3 * max(v or 0 for v in s["max_lag_s"]),
                 equal=s.get("events_equal_reference"),
                 lost=len(s["agents_lost"]), agent_steps=N * round(T / H))
        if (out / "agent_summaries.jsonl").exists():
            r["deliveries"] = deliveries(out)
    r["out"] = out
    return r


def floor_plan(loaded, scale: float) -> dict:
    """What each floor process sends and listens to beside a run of ``loaded`` (bench/floor.py)."""
    sc, step_wall = loaded.scenario, H / scale
    return {"size": record_size(sc), "delay": sc.run.delay, "agents": {
        str(i + 1): {"events": steps, "in": [j + 1 for j in sc.graph.in_neighbours(i)],
                     "offset": phase_offset(i + 1, sc.N) * step_wall}
        for i, steps in enumerate(loaded.event_steps)}}


def floor_run(N: int, scale: float, T: float, rt_priority: int = 0, plan: dict | None = None,
              tmp: Path | None = None) -> dict:
    port = free_port()
    router = subprocess.Popen([sys.executable, "-m", "supervisor", "router", "-l", f"tcp/127.0.0.1:{port}",
                               *(["--rt-priority", str(rt_priority)] if rt_priority else [])],
                              stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=REPO)
    procs: list[subprocess.Popen] = []
    try:
        assert "listening" in router.stdout.readline(), "router did not start"
        wall, steps = T / scale, round(T / H)
        plan_args = []
        if plan is not None:
            path = Path(tempfile.mkstemp(suffix=".json", dir=tmp)[1])
            path.write_text(json.dumps(plan))
            plan_args = ["--plan", str(path)]
        procs += [subprocess.Popen([sys.executable, str(REPO / "bench" / "floor.py"), "--id", str(i),
                                   "--n", str(N), "--endpoint", f"tcp/127.0.0.1:{port}",
                                   "--steps", str(steps), "--period", str(H / scale),
                                   "--rt-priority", str(rt_priority), *plan_args],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                  # each its own session, as each agent is (agent/forkserver.py):
                                  # with autogroup scheduling a session is a scheduling group
                                  start_new_session=True)
                 for i in range(1, N + 1)]
        for p in procs:  # each says ready once its session and subscribers are up
            assert p.stdout.readline().strip() == "ready", "a floor process did not start"
        t0 = time.time() + FLOOR_LEAD_S
        for p in procs:
            p.stdin.write(f"{t0!r}\n")
            p.stdin.close()
        a, b = window(t0, wall)
        wait_until(a)
        c0, r0 = cpu_of([p.pid for p in procs]), cpu_of([router.pid])
        wait_until(b)
        c1, r1 = cpu_of([p.pid for p in procs]), cpu_of([router.pid])
        results = [json.loads(p.stdout.read()) for p in procs]
        for p in procs:
            p.wait(timeout=60)
    finally:
        stop(procs, 0.0)  # they have exited, unless the bench failed
        stop([router], 10.0)
    agent_steps = N * (b - a) * scale / H
    f = {"agent_us": 1e6 * (c1 - c0) / agent_steps, "router_us": 1e6 * (r1 - r0) / agent_steps,
         "overruns": sum(r["overruns"] for r in results)}
    if plan is not None:
        offsets = {int(i): p["offset"] for i, p in plan["agents"].items()}
        f["deliveries"] = floor_deliveries(results, t0, H / scale, plan["delay"], offsets)
    return f


def clean_scale(text: str, N: int, scales: list[float], T: float, tmp: Path,
                rt_priority: int = 0) -> float | None:
    best = None
    for scale in scales:
        r = real_run(text, N, scale, T, tmp, rt_priority)
        if "error" in r or r.get("overruns", 1) or r.get("late", 1):
            break
        best = scale
    return best


def figures(r: dict, f: dict) -> dict:
    """One pair's row: the run's figures, its floor and the ratio."""
    floor = f["agent_us"] + f["router_us"]
    return {"start": r["launch_to_start"], "agent": r["agent_us"], "sup": r["sup_us"], "floor": floor,
            "ratio": (r["agent_us"] + r["sup_us"]) / floor, "overruns": r["overruns"],
            "per1000": 1e3 * r["overruns"] / r["agent_steps"], "late": r["late"],
            "lag": r["max_lag_ms"], "equal": r["equal"], "lost": r["lost"],
            "floor_overruns": f["overruns"]}


def median_of(pairs: list[dict]) -> dict:
    """The median of every figure over the pairs (equal: all equal; late, lost: the worst)."""
    med = {k: statistics.median(p[k] for p in pairs) for k in pairs[0] if k not in ("equal", "late", "lost")}
    return {**med, "equal": all(p["equal"] for p in pairs), "late": max(p["late"] for p in pairs),
            "lost": max(p["lost"] for p in pairs)}


def row(label: str, p: dict, clean) -> str:
    return (f"{label:>11} {p['start']:>8.1f} {p['agent']:>9.0f} {p['sup']:>7.0f} {p['floor']:>9.0f} "
            f"{p['ratio']:>6.2f} {p['overruns']:>9.0f} {p['per1000']:>9.2f} {p['late']:>5} "
            f"{p['lag']:>7.1f} {str(p['equal']):>5} {p['lost']:>5} {p['floor_overruns']:>9.0f} {clean:>6}")


DELIVERY_HEAD = (f"{'N load':>11} {'ev/s':>6} {'deliv':>6} {'late':>5} {'>dl':>5} {'dl p50':>7} "
                 f"{'dl p99':>7} {'dl max':>7} {'tr p99':>7} {'pub p99':>7} | {'deliv':>6} "
                 f"{'late':>5} {'dl p99':>7} {'tr p99':>7} | {'late x':>6} {'tr99 x':>6}")


def ms(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}"


def ratio(a: float | None, b: float | None) -> str:
    if a is None or b is None:
        return "-"
    return f"{a / b:.2f}" if b > 0 else ("1.00" if a == 0 else "inf")


def delivery_row(label: str, d: dict, fd: dict | None) -> str:
    """Deliveries of a run (bench/deliveries.py) beside its sending floor's (ms)."""
    line = (f"{label:>11} {d['events_per_s']:>6.0f} {d['deliveries']:>6} {d['late']:>5} "
            f"{d['after_deadline']:>5} {ms(d['lateness']['p50']):>7} {ms(d['lateness']['p99']):>7} "
            f"{ms(d['lateness']['max']):>7} {ms(d['transit']['p99']):>7} "
            f"{ms(d['sender_lag']['p99']):>7}")
    if fd is None:
        return line
    return (line + f" | {fd['deliveries']:>6} {fd['late']:>5} {ms(fd['lateness']['p99']):>7} "
            f"{ms(fd['transit']['p99']):>7} | {ratio(d['late'], fd['late']):>6} "
            f"{ratio(d['transit']['p99'], fd['transit']['p99']):>6}")


def burst_row(label: str, d: dict, fd: dict | None) -> str:
    """After the deadline / delivered by records stamped at the delivery's step (bench/deliveries.py
    ``by_burst``), the run's, then its floor's."""
    def cells(b: dict) -> str:
        return " ".join(f"{'%d/%d' % (after, delivered):>9}"
                        for delivered, after in (b.get(k, (0, 0)) for k in range(1, BURST_TOP + 1)))
    return f"{label:>11} {cells(d['by_burst'])}" + (f" | {cells(fd['by_burst'])}" if fd else "")


def scenario_of(N: int, load: str, T: float, rate: float, delay: int | None = None):
    """The scenario text of N agents under ``load`` and, for ``events`` and ``paper``, what the
    floor sends (``delay``: run.delay set to it)."""
    if load == "quiet":
        return (paper(T) if N == 6 else random_scenario(N, T)), None
    if load == "paper":
        text = (REPO / "scenarios" / "paper.toml").read_text()
        text = text if delay is None else re.sub(r"(?m)^delay = \d+$", f"delay = {delay}", text)
        sc = from_mapping(tomllib.loads(text))
        return text, Loaded(text, sc, sc.trigger.c1, simulate(sc)[1].event_steps)
    loaded = with_events(N, T, rate)
    if delay is not None:
        text = loaded.text.replace("[run]\n", f"[run]\ndelay = {delay}\n")
        loaded = Loaded(text, from_mapping(tomllib.loads(text)), loaded.c1, loaded.event_steps)
    print(f"N = {N}, events: c1 = {loaded.c1:.6g}, alpha = {loaded.scenario.trigger.alpha:g}, "
          f"{loaded.events} events in the reference run", file=sys.stderr, flush=True)
    return loaded.text, loaded


def measure_load(N: int, load: str, a: argparse.Namespace, tmp: Path, rows: list[str],
                 drows: list[str], brows: list[str]) -> None:
    """``--repeat`` pairs (a run, its floor) of N agents under ``load``; their rows appended."""
    label = f"{N} {load}"
    text, loaded = scenario_of(N, load, a.T, a.rate, a.delay)
    T = loaded.scenario.run.T if loaded is not None else a.T
    plan = floor_plan(loaded, a.scale) if loaded is not None else None
    pairs = []
    for _ in range(a.repeat):
        r = real_run(text, N, a.scale, T, tmp, a.rt_priority, a.probe)
        if a.probe and (r.get("out", tmp) / "probe.json").exists():
            print(probe_line(label, router_split(r["out"], r["out"] / "probe.json")),
                  file=sys.stderr, flush=True)
        f = floor_run(N, a.scale, T, a.rt_priority, plan, tmp)
        if "error" in r or "overruns" not in r:
            rows.append(f"{label:>11} run failed: {r.get('error', r)}")
        else:
            pairs.append(figures(r, f))
            rows.append(row(label, pairs[-1], "-"))
            if "deliveries" in r:
                drows.append(delivery_row(label, r["deliveries"], f.get("deliveries")))
                if r["deliveries"]["deliveries"]:
                    brows.append(burst_row(label, r["deliveries"], f.get("deliveries")))
                print(drows[-1], file=sys.stderr, flush=True)
        print(rows[-1], file=sys.stderr, flush=True)
    best = clean_scale(text, N, [float(s) for s in a.clean.split(",")], T, tmp,
                       a.rt_priority) if a.clean else None
    if pairs and (a.repeat > 1 or a.clean):
        rows.append(row(f"{label} med" if a.repeat > 1 else label, median_of(pairs),
                        best if best is not None else "-"))
        print(rows[-1], file=sys.stderr, flush=True)


def probe_line(label: str, split: dict) -> str:
    """One run's transit split at the router (bench/deliveries.py ``router_split``)."""
    return f"{label}, split at the router (p50/p99 ms): " + ", ".join(
        f"{name} {ms(split[key]['p50'])}/{ms(split[key]['p99'])}"
        for key, name in (("to_router", "publish to router ingress"),
                          ("router_to_probe", "ingress to probe"),
                          ("router_to_receiver", "ingress to receivers")))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="6,20,50,100,200")
    ap.add_argument("--T", type=float, default=4.0)
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--clean", default="", help="scales to try for the largest clean one, e.g. 0.5,1,2,4")
    ap.add_argument("--repeat", type=int, default=1, help="pairs (run, floor) per N; median row after")
    ap.add_argument("--rt-priority", type=int, default=0, metavar="P",
                    help="the agents' real-time phase and the floor processes under SCHED_FIFO at P")
    ap.add_argument("--load", default="quiet,events",
                    help="scenario families per N: quiet (few events), events (--rate of them), "
                         "paper (N = 6 only: the paper's example over its whole T)")
    ap.add_argument("--delay", type=int, help="run.delay of the events and paper scenarios "
                    "(default: the scenario's, 1)")
    ap.add_argument("--rate", type=float, default=1.5,
                    help="events per agent per second of simulated time under --load events")
    ap.add_argument("--probe", action="store_true",
                    help="a probe on the run's router (bench/probe.py): arrival minus publish "
                         "split at the router's ingress stamp, one line per run")
    a = ap.parse_args()
    loads = a.load.split(",")
    if not set(loads) <= {"quiet", "events", "paper"}:
        ap.error(f"--load: expected quiet, events or paper, comma separated, found {a.load!r}")
    if "paper" in loads and a.sizes != "6":
        ap.error(f"--load paper: expected --sizes 6 (the paper's six agents), found {a.sizes!r}")
    head = (f"{'N load':>11} {'start s':>8} {'agent us':>9} {'sup us':>7} {'floor us':>9} {'ratio':>6} "
            f"{'overruns':>9} {'per 1000':>9} {'late':>5} {'lag ms':>7} {'=ref':>5} {'lost':>5} "
            f"{'floor ovr':>9} {'clean':>6}")
    rows, drows, brows = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for N in (int(n) for n in a.sizes.split(",")):
            for load in loads:
                measure_load(N, load, a, Path(tmp), rows, drows, brows)
    print(f"scale {a.scale:g}, T = {a.T:g} s (paper: its own 20 s), h = {H}"
          + (f", agents and floor under SCHED_FIFO {a.rt_priority}" if a.rt_priority else "")
          + "; CPU per agent-step in us "
          "(agent: the agent processes; sup: supervisor with its embedded router; floor: floor "
          "processes plus their router; ratio: (agent + sup) / floor)")
    print(head)
    print("\n".join(rows))
    print("\ndeliveries, ms (dl: arrival minus deadline, every delivery; tr: arrival minus publish; "
          "pub: publish minus the sender's own boundary; late: applied after the due boundary, "
          ">dl: arrival stamp after the deadline; then the sending floor's, late = after its "
          "deadline; then the agents' late and tr p99 over the floor's)")
    print(DELIVERY_HEAD)
    print("\n".join(drows))
    if brows:
        ks = " ".join(f"{k if k < BURST_TOP else f'{k}+':>9}" for k in range(1, BURST_TOP + 1))
        print("\nafter the deadline / delivered, by the records stamped at the delivery's step "
              "(the run's, then the floor's)")
        print(f"{'N load':>11} {ks} | {ks}")
        print("\n".join(brows))


if __name__ == "__main__":
    main()
