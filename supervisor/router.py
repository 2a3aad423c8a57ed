"""``etcnet router``: a Zenoh session in router mode (no ``zenohd`` needed)."""

from __future__ import annotations

import argparse
import signal
import threading

import zenoh

from supervisor.session import make_config

DEFAULT_LISTEN = "tcp/0.0.0.0:7447"


def main(args: argparse.Namespace) -> int:
    """Route until SIGTERM or SIGINT; agents and supervisors connect with ``-e``."""
    listen = args.listen or [DEFAULT_LISTEN]
    conf = make_config("router", [], listen, args.config, args.cfg)
    done = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: done.set())
    zenoh.init_log_from_env_or("error")
    with zenoh.open(conf) as session:
        token = session.liveliness().declare_token("etcnet/router/alive")
        print(f"etcnet router: listening on {', '.join(listen)}", flush=True)
        done.wait()
        token.undeclare()
    return 0
