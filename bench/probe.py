"""A probe on a run's router: every record stamped where the router forwards it.

Usage: python bench/probe.py ENDPOINT RUN OUT   (stops on SIGTERM, then writes OUT)

A client session of the run's router subscribes to every record of run RUN and keeps, per
record, the wall time its callback saw it and the sample's timestamp, which the router set
when the record came in (a router stamps every sample that has none: Zenoh's HLC, this host's
clock). With the senders' ``pub_wall`` and the receivers' ``recv_wall`` that splits arrival
minus publish in two: publish to the router's ingress (the sender's put, its Zenoh tx thread,
the socket, the router's rx thread) and the router's ingress to a subscriber
(bench/deliveries.py ``router_split``). OUT is JSON: ``[[agent, seq, probe_wall, ingress], ...]``.
"""

from __future__ import annotations

import json
import signal
import sys
import threading
from pathlib import Path

import msgpack
import zenoh

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from protocol.wire import keys  # noqa: E402
from transport.config import make_config  # noqa: E402


def main(endpoint: str, run: str, out: Path) -> None:
    import time

    conf = make_config("client", [endpoint], [], None, [])
    zenoh.init_log_from_env_or("error")
    got: list[tuple[float, bytes, float]] = []
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())

    def stamp(sample: zenoh.Sample) -> None:
        ts = sample.timestamp
        got.append((time.time(), sample.payload.to_bytes(),
                    ts.get_time().timestamp() if ts is not None else 0.0))
    with zenoh.open(conf) as session:
        sub = session.declare_subscriber(keys.all_agents(run, "event"), stamp)
        while not stop.wait(0.2):
            pass
        sub.undeclare()  # before the session closes (a declared callback hangs the exit)
    rows = []
    for wall, payload, ingress in got:
        msg = msgpack.unpackb(payload)
        rows.append([msg["agent"], msg["seq"], wall, ingress])
    out.write_text(json.dumps(rows))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], Path(sys.argv[3]))
