"""CPU a received record costs a process, with Zenoh's default runtimes and with etcnet's.

Three processes on loopback, as in a run: a router, a publisher putting record-sized payloads
(1.6 KB, a record at N = 100) on a fixed period, and a subscriber that does what an agent does
with a record (its callback stamps it and queues it, the main thread blocks on the queue and
takes it). Every thread's run time of the subscriber and of the router is read from
``/proc/<pid>/task/*/schedstat`` over the messages; the subscriber also measures publish to
arrival. Arms alternate (A B A B), all three processes with the same ``ZENOH_RUNTIME``:

- ``zenoh``: Zenoh's own default (two rx workers);
- ``etcnet``: transport/settings.py ``RUNTIME`` (the rx runtime handed over to the app runtime).

    python bench/zenoh_runtime.py [--messages 3000] [--period 0.002] [--rounds 3]
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from transport.config import free_port, make_config  # noqa: E402
from transport.samples import payload  # noqa: E402

ZENOH_DEFAULT = "(rx: (worker_threads: 2))"
PAD = b"x" * 1600


def threads(pid: int | str = "self") -> Counter:
    """Run time (ns) of each thread of ``pid`` by name, numbers dropped (rx-0, rx-1: rx)."""
    c: Counter = Counter()
    for t in os.listdir(f"/proc/{pid}/task"):
        try:
            name = open(f"/proc/{pid}/task/{t}/comm").read().strip()
            ns = int(open(f"/proc/{pid}/task/{t}/schedstat").read().split()[0])
        except OSError:
            continue
        main = t == str(pid if pid != "self" else os.getpid())
        c["main" if main else name.rstrip("0123456789").rstrip("-")] += ns
    return c


def router(port: int) -> None:
    import zenoh
    with zenoh.open(make_config("router", [], [f"tcp/127.0.0.1:{port}"], None, [])):
        print(os.getpid(), flush=True)
        sys.stdin.read()  # until the bench closes our stdin


def subscriber(port: int, n: int, router_pid: int) -> None:
    import zenoh
    q: queue.SimpleQueue = queue.SimpleQueue()
    with zenoh.open(make_config("client", [f"tcp/127.0.0.1:{port}"], [], None, [])) as s:
        sub = s.declare_subscriber("bench/rec", lambda smp: q.put((payload(smp), time.time())))
        token = s.liveliness().declare_token("bench/ready")
        lat = []
        for k in range(n):
            data, at = q.get()
            if k == 0:  # the first message starts the window: its own wake is not counted
                own0, r0 = threads(), threads(router_pid)
            else:
                lat.append(at - float(data[:20]))
        own1, r1 = threads(), threads(router_pid)
        token.undeclare()
        sub.undeclare()
    per = lambda a, b: {k: (b[k] - a.get(k, 0)) / 1e3 / (n - 1) for k in b}  # noqa: E731
    lat.sort()
    print(json.dumps({"sub": per(own0, own1), "router": per(r0, r1),
                      "p50": lat[len(lat) // 2] * 1e3, "p99": lat[int(len(lat) * 0.99)] * 1e3}))


def publisher(port: int, n: int, period: float) -> None:
    import zenoh
    with zenoh.open(make_config("client", [f"tcp/127.0.0.1:{port}"], [], None, [])) as s:
        ready = queue.SimpleQueue()
        live = s.liveliness().declare_subscriber("bench/ready", lambda smp: ready.put(1), history=True)
        ready.get(timeout=30)
        nxt = time.monotonic()
        for _ in range(n):
            nxt += period
            time.sleep(max(0.0, nxt - time.monotonic()))
            s.put("bench/rec", f"{time.time():20.6f}".encode() + PAD)
        live.undeclare()


def arm(runtime: str | None, n: int, period: float) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "ZENOH_RUNTIME"}
    if runtime is not None:
        env["ZENOH_RUNTIME"] = runtime
    port, me = free_port(), [sys.executable, __file__]
    r = subprocess.Popen([*me, "--role", "router", "--port", str(port)], env=env,
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        rpid = r.stdout.readline().strip()  # the router is up: it prints its pid
        sub = subprocess.Popen([*me, "--role", "sub", "--port", str(port), "--messages", str(n),
                                "--router-pid", rpid], env=env, stdout=subprocess.PIPE, text=True)
        subprocess.run([*me, "--role", "pub", "--port", str(port), "--messages", str(n),
                        "--period", str(period)], env=env, check=True, timeout=600)
        out, _ = sub.communicate(timeout=60)
        return json.loads(out.strip().splitlines()[-1])
    finally:
        r.stdin.close()
        r.wait(timeout=30)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--messages", type=int, default=3000)
    ap.add_argument("--period", type=float, default=0.002)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--role", choices=["router", "sub", "pub"], help=argparse.SUPPRESS)
    ap.add_argument("--port", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--router-pid", type=int, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.role == "router":
        return router(a.port)
    if a.role == "sub":
        return subscriber(a.port, a.messages, a.router_pid)
    if a.role == "pub":
        return publisher(a.port, a.messages, a.period)
    print(f"{a.messages} messages of {len(PAD) + 20} B every {a.period * 1e3:g} ms, "
          f"us of CPU per message (thread run time), A = Zenoh's default, B = etcnet's")
    print(f"{'round':>5} {'arm':>6} {'subscriber':>10} {'its threads':<44} {'router':>7} "
          f"{'p50 ms':>7} {'p99 ms':>7}")
    ratios = []
    for k in range(1, a.rounds + 1):
        got = {}
        for name, runtime in (("zenoh", ZENOH_DEFAULT), ("etcnet", None)):
            g = got[name] = arm(runtime, a.messages, a.period)
            parts = " ".join(f"{t} {v:.0f}" for t, v in sorted(g["sub"].items(), key=lambda kv: -kv[1])
                             if v >= 1)
            print(f"{k:>5} {name:>6} {sum(g['sub'].values()):>10.1f} {parts:<44} "
                  f"{sum(g['router'].values()):>7.1f} {g['p50']:>7.3f} {g['p99']:>7.3f}", flush=True)
        ratios.append((sum(got["etcnet"]["sub"].values()) / sum(got["zenoh"]["sub"].values()),
                       sum(got["etcnet"]["router"].values()) / sum(got["zenoh"]["router"].values())))
    print("B / A per round, subscriber: " + ", ".join(f"{s:.2f}" for s, _ in ratios)
          + "; router: " + ", ".join(f"{r:.2f}" for _, r in ratios))


if __name__ == "__main__":
    main()
