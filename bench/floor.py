"""The floor loop: what one process per agent costs at the least.

One process: a Zenoh client session of a router, 3 subscribers drained with ``try_recv`` at
every step, a put every 50 steps, a 2 x 2 matrix-vector product, and a sleep to the next
deadline ``t0 + s h / scale``. ``bench/scale.py`` starts N of these beside the real run and
compares the CPU per step from /proc.

Usage (one process): python bench/floor.py --id I --n N --endpoint E --t0 WALL --steps S --period P
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from protocol import sched  # noqa: E402


def main(agent: int, n: int, endpoint: str, t0: float, steps: int, period: float,
         rt_priority: int = 0) -> dict:
    """Run the loop from wall time ``t0`` for ``steps`` steps of ``period`` seconds
    (``rt_priority``: every thread under SCHED_FIFO at it once the session is open, as an
    agent's real-time phase with ``--rt-priority``)."""
    import zenoh

    conf = zenoh.Config()
    for key, value in (("mode", '"client"'), ("connect/endpoints", json.dumps([endpoint])),
                       ("scouting/multicast/enabled", "false")):
        conf.insert_json5(key, value)
    zenoh.init_log_from_env_or("error")
    A = np.array([[0.99995, 0.01], [-0.01, 0.99995]])
    x = np.array([1.0, 0.0])
    overruns = received = 0
    with zenoh.open(conf) as session:
        pub = session.declare_publisher(f"floor/{agent}")
        subs = [session.declare_subscriber(f"floor/{(agent + k) % n + 1}") for k in range(3)]
        if rt_priority:
            sched.realtime(rt_priority)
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


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--id", type=int, required=True)
    ap.add_argument("--n", type=int, required=True)
    ap.add_argument("--endpoint", required=True)
    ap.add_argument("--t0", type=float, required=True)
    ap.add_argument("--steps", type=int, required=True)
    ap.add_argument("--period", type=float, required=True)
    ap.add_argument("--rt-priority", type=int, default=0)
    a = ap.parse_args()
    print(json.dumps(main(a.id, a.n, a.endpoint, a.t0, a.steps, a.period, a.rt_priority)), flush=True)
    sys.exit(0)
