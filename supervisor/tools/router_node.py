"""``etcnet router``: a Zenoh session in router mode (no ``zenohd`` needed)."""

from __future__ import annotations

import signal
import threading
from pathlib import Path

from transport.settings import tls
from supervisor.credentials import Secrets, load_secrets, make_secrets
from transport.config import make_config
from transport.session import open_session, quiet_logs
from transport.flags import ZenohFlags
from transport.supervisor_link import RouterPresence
from transport import sched
from transport.title import set_title

DEFAULT_LISTEN = "tcp/0.0.0.0:7447"


def secrets_for(folder: Path, agents: int | None) -> Secrets:
    """The credentials in ``folder``, made for ``agents`` agents if there are none yet."""
    if agents is None:
        return load_secrets(folder)
    return make_secrets(folder, agents)


def route(flags: ZenohFlags, secure: Path | None = None, agents: int | None = None,
          exit_after_run: str | None = None, rt_priority: int = 0) -> None:
    """Route until SIGTERM or SIGINT (or the end of run ``exit_after_run``); agents and
    supervisors connect with ``-e``; ``flags.connect`` joins other routers; ``rt_priority``:
    its Zenoh threads under SCHED_FIFO at it (transport/sched.py)."""
    listen = list(flags.listen) or [DEFAULT_LISTEN]
    set_title(f"router {' '.join(listen)}" + (f" for run {exit_after_run}" if exit_after_run else ""))
    extra = tls(flags.tls_ca, flags.tls_cert, flags.tls_key)
    if secure is not None:
        found = secrets_for(secure, agents)
        extra += found.router_settings()
        print(f"etcnet router: {found.N} agent users and the supervisor's in {found.folder}; "
              "access control on", flush=True)
    # -e joins other routers: agents on either side reach each other through both
    conf = make_config("router", flags.connect, listen, flags.config, flags.cfg, extra)
    done = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: done.set())
    quiet_logs()
    with open_session(conf, [], print) as session:
        run = exit_after_run
        presence = RouterPresence(session, run, lambda: _exit(run, done))
        peers = f"; connected to {', '.join(flags.connect)}" if flags.connect else ""
        print(f"etcnet router: listening on {', '.join(listen)}{peers}", flush=True)
        if rt_priority:
            _keep_fifo(rt_priority, done)
        done.wait()
        presence.close()
    print("etcnet router: stopped", flush=True)


def _keep_fifo(priority: int, done: threading.Event) -> None:
    """Zenoh's threads under ``SCHED_FIFO`` at ``priority``, again each second until ``done``:
    some of its runtimes start their threads with the first link (transport/sched.py)."""
    seen = 0
    while not done.is_set():
        n = sched.zenoh_threads(priority)
        if n != seen:
            print(f"etcnet router: {n} Zenoh threads under SCHED_FIFO at priority {priority}",
                  flush=True)
            seen = n
        done.wait(1.0)


def _exit(run: str, done: threading.Event) -> None:
    """The supervisor decides when a run is over; a router that serves that one run (a compose
    service) ends with it, so every container of the run exits by itself."""
    print(f"etcnet router: the supervisor of run {run} is gone; exiting", flush=True)
    done.set()
