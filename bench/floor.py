"""The floor loop: what one process per agent costs at the least.

One process: a Zenoh client session of a router, 3 subscribers drained with ``try_recv`` at
every step, a put every 50 steps, a 2 x 2 matrix-vector product, and a sleep to the next
deadline ``t0 + s h / scale``. ``bench/scale.py`` starts N of these beside the real run and
compares the CPU per step from /proc.

With ``--plan FILE`` (a floor that sends, beside a run with events): the process wakes at
its agent's phase of the step (``t0 + s h / scale + offset``, as agent/runtime.py), puts a
payload of a record's encoded size at its agent's event steps (the reference's), on its own
key, put as the agents put their records (transport/samples.py ``PUT``), and subscribes with
callbacks to its agent's in-neighbours' keys, stamping each arrival as the agents' transport
does. It prints every put's wall instant and every arrival's ``(sender, step, wall)``: the
bench holds them against the same deadlines as the run's records. The plan file is JSON:
``{"size": bytes, "agents": {"<id>": {"events": [steps], "in": [ids], "offset": s}}}``.

Usage (one process): python bench/floor.py --id I --n N --endpoint E [--t0 WALL] --steps S --period P
                     [--plan FILE]
"""

from __future__ import annotations

import argparse
import json
import struct
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from transport import sched  # noqa: E402


def main(agent: int, n: int, endpoint: str, t0: float | None, steps: int, period: float,
         rt_priority: int = 0, plan: Path | None = None) -> dict:
    """Run the loop from wall time ``t0`` for ``steps`` steps of ``period`` seconds
    (``rt_priority``: once the session is open, every thread but the main one under
    SCHED_FIFO at it, and the main one just below from the wake before a put to the put, as an
    agent's real-time phase with ``--rt-priority``; ``t0`` None: :func:`start_at`)."""
    import zenoh

    from transport.config import make_config
    # the agents' session settings (transport/settings.py: lease, no shared memory)
    conf = make_config("client", [endpoint], [], None, [])
    zenoh.init_log_from_env_or("error")
    if plan is not None:
        with zenoh.open(conf) as session:
            return sending(session, agent, json.loads(plan.read_text()), t0, steps, period,
                           rt_priority)
    A = np.array([[0.99995, 0.01], [-0.01, 0.99995]])
    x = np.array([1.0, 0.0])
    overruns = received = 0
    with zenoh.open(conf) as session:
        pub = session.declare_publisher(f"floor/{agent}")
        subs = [session.declare_subscriber(f"floor/{(agent + k) % n + 1}") for k in range(3)]
        t0 = start_at(t0)
        if rt_priority:
            sched.others(rt_priority)
        for s in range(1, steps + 1):
            deadline = t0 + s * period
            delay = deadline - time.time()
            if delay > 0:
                time.sleep(delay)
            elif delay < -period:
                overruns += 1
            for sub in subs:
                while sub.try_recv() is not None:
                    received += 1
            x = A @ x
            if s % 50 == 0:
                pub.put(x.tobytes())
        for sub in subs:
            sub.undeclare()
        pub.undeclare()
    return {"agent": agent, "overruns": overruns, "received": received}


def start_at(t0: float | None) -> float:
    """``t0``, or (None) say ``ready`` on stdout once the session and its subscribers are up
    and read t0 from stdin: N processes starting on a loaded machine took longer than any
    fixed lead (6 of them 3.5 s at load 4.5)."""
    if t0 is not None:
        return t0
    print("ready", flush=True)
    return float(sys.stdin.readline())


def sending(session, agent: int, plan: dict, t0: float | None, steps: int, period: float,
            rt_priority: int) -> dict:
    """The floor that sends (see the module's docstring): puts at ``plan``'s event steps,
    arrivals stamped in the callbacks; returns the puts' and the arrivals' wall instants."""
    import zenoh

    from transport.samples import PUT

    me = plan["agents"][str(agent)]
    events, size, offset = set(me["events"]), plan["size"], me["offset"]
    arrivals: list[tuple[int, int, float]] = []
    stamp = lambda sample: arrivals.append(  # noqa: E731  (as transport/agent_link.py stamps)
        (*_header(sample.payload.to_bytes()), time.time()))
    subs = [session.declare_subscriber(f"floor/{j}", stamp) for j in me["in"]]
    key = zenoh.KeyExpr(f"floor/{agent}")
    A = np.array([[0.99995, 0.01], [-0.01, 0.99995]])
    x = np.array([1.0, 0.0])
    overruns, sent = 0, {}
    t0 = start_at(t0)
    if rt_priority:  # as an agent's real-time phase (agent/driver.py _realtime)
        sched.others(rt_priority)
    boost = sched.sender_priority(rt_priority) if rt_priority else 0
    for s in range(1, steps + 1):
        if boost and s in events:  # up from the wake before its put, as an agent's main thread
            sched.this_thread(boost)
        deadline = t0 + s * period + offset
        delay = deadline - time.time()
        if delay > 0:
            time.sleep(delay)
        elif delay < -period:
            overruns += 1
        x = A @ x
        if s in events:
            sent[s] = time.time()  # as agent/publishing.py: the instant it is handed over
            session.put(key, struct.pack("<ii", agent, s).ljust(size, b"\0"), **PUT)
            if boost:
                sched.this_thread(0)
    time.sleep(0.2 + 10 * period)  # the last puts on their way (a bench, not a test)
    for sub in subs:
        sub.undeclare()
    return {"agent": agent, "overruns": overruns, "sent": sent, "arrivals": arrivals}


def _header(payload: bytes) -> tuple[int, int]:
    return struct.unpack_from("<ii", payload)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--id", type=int, required=True)
    ap.add_argument("--n", type=int, required=True)
    ap.add_argument("--endpoint", required=True)
    ap.add_argument("--t0", type=float, help="wall time of step 0 (default: read from stdin after "
                    "saying ready)")
    ap.add_argument("--steps", type=int, required=True)
    ap.add_argument("--period", type=float, required=True)
    ap.add_argument("--rt-priority", type=int, default=0)
    ap.add_argument("--plan", type=Path, help="a floor that sends (see above)")
    a = ap.parse_args()
    print(json.dumps(main(a.id, a.n, a.endpoint, a.t0, a.steps, a.period, a.rt_priority, a.plan)),
          flush=True)
    sys.exit(0)
