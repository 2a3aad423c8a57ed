"""Event latency between agent processes on loopback, beside a bare zenoh-python ping-pong.

Usage: python bench/latency.py [--scale 4] [--T 5] [--pings 2000]

1. ``etcnet run`` of the paper's example under the ``periodic`` rule (every agent
   publishes every step): for every record, the wall time from the moment the sender
   hands it to Zenoh to the moment it enters the receiving process (stamped in the
   transport's subscriber handler: publish -> arrival), and from there to the moment
   the receiver takes it at its next step boundary (arrival -> taken, applied at that
   boundary). The second is bounded by one step of wall time by design: records are
   used at the boundary after their stamp.
2. A bare ping-pong between two client processes through a Python router, the
   same topology as the agents: one-way = round trip / 2. Both ends spin in ``recv``, so
   their caches are always warm: the least Zenoh can do here.
3. Bare Zenoh *paced like the agents*: six client processes of a Python router in a ring,
   each sleeping to its deadline every step of the run's wall length, stamping the wall
   clock and putting a 160-byte payload (congestion control BLOCK, as the agents), and
   stamping arrivals in a callback subscriber (as the agents' transport does). Sender and
   receiver wake from a sleep for every message, as agents do: the like-for-like floor.
All run here, one after the other in the same invocation; publish -> arrival is compared
with both bare one-ways (the ratios of the medians).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import zenoh

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from transport.config import make_config  # noqa: E402


def conf(mode: str, connect=(), listen=()) -> zenoh.Config:
    """The etcnet sessions' settings (transport/settings.py)."""
    return make_config(mode, connect, listen, None, [])


def etcnet_latency(scale: float, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Publish -> arrival and arrival -> taken of every record of a run, in seconds."""
    with tempfile.TemporaryDirectory() as tmp:
        sc = Path(tmp) / "paper.toml"
        sc.write_text((REPO / "scenarios" / "paper.toml").read_text().replace("T = 20.0", f"T = {T}"))
        out = Path(tmp) / "run"
        subprocess.run([sys.executable, "-m", "supervisor", "run", str(sc), "--rule", "periodic",
                        "--scale", str(scale), "--out", str(out)], check=True, capture_output=True)
        s = {int(k): v for k, v in _summaries(out).items()}
    arrival, taken = [], []
    for si in s.values():
        for sender, seq, arrived, took in si["recv_wall"]:
            pub = s[sender]["pub_wall"]
            if seq < len(pub):
                arrival.append(arrived - pub[seq])
                taken.append(took - arrived)
    return np.array(arrival), np.array(taken)


def _summaries(out: Path) -> dict:
    found = {}
    for line in (out / "agent_summaries.jsonl").read_text().splitlines():
        obj = json.loads(line)
        found[obj["agent"]] = obj
    return found


def pong(endpoint: str, key: str) -> None:
    with zenoh.open(conf("client", [endpoint])) as s:
        pub = s.declare_publisher(f"{key}/pong", congestion_control=zenoh.CongestionControl.BLOCK)
        sub = s.declare_subscriber(f"{key}/ping")
        token = s.liveliness().declare_token(f"{key}/pong-ready")
        for sample in sub:
            if sample.payload.to_bytes() == b"stop":
                break
            pub.put(sample.payload)
        token.undeclare()
        sub.undeclare()
        pub.undeclare()


def ping(endpoint: str, key: str, count: int) -> None:
    with zenoh.open(conf("client", [endpoint])) as s:
        live = s.liveliness().declare_subscriber(f"{key}/pong-ready", history=True)
        live.recv()
        pub = s.declare_publisher(f"{key}/ping", congestion_control=zenoh.CongestionControl.BLOCK)
        sub = s.declare_subscriber(f"{key}/pong")
        payload = bytes(160)  # about the size of one paper record
        rtt = []
        for _ in range(count):
            t0 = time.perf_counter()
            pub.put(payload)
            sub.recv()
            rtt.append(time.perf_counter() - t0)
        pub.put(b"stop")
        print(json.dumps(rtt))
        for d in (live, sub, pub):
            d.undeclare()


def paced(endpoint: str, key: str, me: int, ring: int, t0: float, period: float, steps: int) -> None:
    """One ring member: a put every ``period`` from ``t0``, arrivals stamped in the callback."""
    arrivals: list[tuple[int, float]] = []
    with zenoh.open(conf("client", [endpoint])) as s:
        pub = s.declare_publisher(f"{key}/{me}", congestion_control=zenoh.CongestionControl.BLOCK,
                                  reliability=zenoh.Reliability.RELIABLE)
        sub = s.declare_subscriber(f"{key}/{(me - 1) % ring}", lambda sample: arrivals.append(
            (int.from_bytes(sample.payload.to_bytes()[:4], "little"), time.time())))
        sent = []
        for step in range(steps):
            time.sleep(max(0.0, t0 + step * period - time.time()))
            sent.append(time.time())
            pub.put(step.to_bytes(4, "little") + bytes(156))
        time.sleep(0.2)  # the last puts of the ring on their way (a bench, not a test)
        sub.undeclare()
        pub.undeclare()
    print(json.dumps({"sent": sent, "arrivals": arrivals}))


def paced_one_way(period: float, steps: int, ring: int = 6) -> np.ndarray:
    """Publish -> arrival of the paced ring (every member's arrivals against its sender)."""
    from transport.config import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with zenoh.open(conf("router", listen=[endpoint])):
        t0 = time.time() + 3.0  # every member's session is open by then
        procs = [subprocess.Popen([sys.executable, __file__, "--role", "paced", "--endpoint", endpoint,
                                   "--member", str(i), "--t0", str(t0), "--period", str(period),
                                   "--steps", str(steps)], stdout=subprocess.PIPE, text=True)
                 for i in range(ring)]
        out = [json.loads(p.communicate(timeout=60 + steps * period)[0]) for p in procs]
    return np.array([arrived - out[(i - 1) % ring]["sent"][step]
                     for i, o in enumerate(out) for step, arrived in o["arrivals"]])


def bare_one_way(count: int) -> np.ndarray:
    from transport.config import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with zenoh.open(conf("router", listen=[endpoint])):
        me = [sys.executable, __file__]
        po = subprocess.Popen(me + ["--role", "pong", "--endpoint", endpoint])
        pi = subprocess.run(me + ["--role", "ping", "--endpoint", endpoint, "--pings", str(count)],
                            capture_output=True, text=True, check=True)
        po.wait(timeout=30)
    return np.array(json.loads(pi.stdout.strip().splitlines()[-1])) / 2


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scale", type=float, default=4.0)
    ap.add_argument("--T", type=float, default=5.0)
    ap.add_argument("--pings", type=int, default=2000)
    ap.add_argument("--role", choices=["pong", "ping", "paced"])
    ap.add_argument("--endpoint")
    ap.add_argument("--member", type=int)
    ap.add_argument("--t0", type=float)
    ap.add_argument("--period", type=float)
    ap.add_argument("--steps", type=int)
    a = ap.parse_args()
    zenoh.init_log_from_env_or("error")
    if a.role == "pong":
        return pong(a.endpoint, "bench")
    if a.role == "ping":
        return ping(a.endpoint, "bench", a.pings)
    if a.role == "paced":
        return paced(a.endpoint, "paced", a.member, 6, a.t0, a.period, a.steps)
    arrival, taken = (v * 1e3 for v in etcnet_latency(a.scale, a.T))
    bare = bare_one_way(a.pings) * 1e3
    step_ms = 10.0 / a.scale
    like = paced_one_way(step_ms / 1e3, int(a.T * 100)) * 1e3
    ms = lambda v: f"median {np.median(v):.3f} ms, p99 {np.percentile(v, 99):.3f} ms"  # noqa: E731
    print(f"etcnet publish -> arrival (periodic, scale {a.scale:g}, {arrival.size} records): {ms(arrival)}")
    print(f"bare zenoh one-way via a Python router ({bare.size} pings, 160 B): {ms(bare)}")
    print(f"ratio of the medians: {np.median(arrival) / np.median(bare):.2f}x")
    print(f"bare zenoh paced like the agents (6 clients in a ring, a put every {step_ms:.2f} ms "
          f"after a sleep, arrival stamped in a callback; {like.size} puts): {ms(like)}")
    print(f"ratio of the medians, etcnet / paced bare zenoh: {np.median(arrival) / np.median(like):.2f}x")
    print(f"etcnet arrival -> taken at the next boundary (one step = {step_ms:.2f} ms wall): "
          f"{ms(taken)}; {np.median(taken) / step_ms:.0%} of a step, by design")


if __name__ == "__main__":
    main()
