"""``etcnet run`` on the command line: arguments, security settings, the session, the run."""

from __future__ import annotations

import argparse
import os
import secrets
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from protocol import sched
from protocol.errors import ScenarioError
from protocol.flags import integer, number, rule_spec, run_id
from protocol.netconfig import SUPERVISOR_USER, tls
from protocol.scenario import INITS
from protocol import keys
from supervisor.launcher import LAUNCHERS
from supervisor.foxglove_live import add_foxglove_flag, start_live
from supervisor.outputs import fresh_folder, label
from supervisor.endings import ENDINGS, Signals
from transport.liveliness import live_tokens
from transport.session import open_session, quiet_logs
from transport.supervisor import SupervisorLink
from supervisor.run import RunOptions, Supervisor
from supervisor.scenarios import scenario_from_args
from supervisor.secrets import Secrets, load_secrets, make_secrets
from supervisor.session import free_port, make_config

if TYPE_CHECKING:
    import zenoh


ROUTER_TIMEOUT_S = 30.0
# a run longer than this in wall time is a mistyped --scale, not an experiment
MAX_WALL_S = 86400.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", help="default: scenarios/paper.toml")
    p.add_argument("--rule", type=rule_spec, help="a built-in rule, module:Name or an installed "
                   "rule, either with (key=value,...): docs/rules.md")
    p.add_argument("--init", choices=INITS)
    p.add_argument("--out", help="run folder (default runs/<time>-<scenario>-<rule>); an existing "
                   "one is refused unless --overwrite")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the run in an existing --out folder")
    add_foxglove_flag(p)
    p.add_argument("--scale", type=number(above=0), help="sim seconds per wall second (default: run.scale)")
    p.add_argument("--external", action="store_true", help="wait for N agents started elsewhere")
    p.add_argument("--run-id", type=run_id, help="run id (default: random); external agents need it")
    p.add_argument("--telemetry-every", type=integer(1), default=5, metavar="STEPS")
    p.add_argument("--grace", type=number(minimum=0), default=3.0, metavar="SECONDS")
    p.add_argument("--force", action="store_true", help="run even if Theorem 1 fails")
    p.add_argument("--restart", action="store_true",
                   help="agents checkpoint; one that dies is started again from its checkpoint")
    p.add_argument("--launcher", choices=LAUNCHERS, default="fork",
                   help="fork: agents forked from one warm interpreter (agent/forkserver.py, "
                        "default); subprocess: a fresh python per agent")
    p.add_argument("--supervisor-grace", type=number(above=0), default=5.0, metavar="SECONDS",
                   help="agents stop if this supervisor's liveliness is gone this long")
    p.add_argument("--secure", nargs="?", const="", metavar="DIR",
                   help="user/password on every session and the router's access control; "
                        "credentials in DIR (default: the run folder's secrets/)")
    p.add_argument("--router-timeout", type=number(above=0), default=ROUTER_TIMEOUT_S,
                   metavar="SECONDS", help="with -e: give up when no router answered this long "
                   f"(default {ROUTER_TIMEOUT_S:g})")
    p.add_argument("--join-timeout", type=number(above=0), metavar="SECONDS",
                   help="give up when the agents have not all joined and become ready this long "
                   "(default 60, or 1 s per agent beyond 60 agents)")
    p.add_argument("--every-step", action="store_true",
                   help="agents wake at every boundary, even one with nothing to do")
    p.add_argument("--rt-priority", type=integer(1), metavar="P",
                   help="the agents' real-time phase under SCHED_FIFO at priority P (1-99; root "
                        "or CAP_SYS_NICE): no deadline waits behind an ordinary thread")
    p.add_argument("--debug", action="store_true",
                   help="print the traceback of an unexpected error (always in log.txt)")
    p.add_argument("--clock-tolerance", type=number(minimum=0), metavar="SECONDS",
                   help="largest agent clock offset accepted at start (default: a tenth of a "
                        "step in wall time, h / (10 scale))")


def _security(args: argparse.Namespace, out: Path, N: int,
              embedded: bool) -> tuple[list[tuple[str, str]], Secrets | None]:
    """Session settings for ``--secure`` and TLS, and the credentials if any."""
    extra = tls(args.tls_ca, args.tls_cert, args.tls_key)
    if args.secure is None:
        return extra, None
    folder = (Path(args.secure) if args.secure else out / "secrets").resolve()
    if embedded:
        found = make_secrets(folder, N)
        return extra + found.router_settings(), found
    found = load_secrets(folder)
    return extra + found.client_settings(SUPERVISOR_USER), found


def main(args: argparse.Namespace) -> int:
    from supervisor.scenarios import PAPER

    path = args.scenario or str(PAPER)
    sc = scenario_from_args(path, args.rule, args.init, args.force)
    if sc.run.delay < 1:
        raise ScenarioError("run.delay", "an integer >= 1 for a network run (no network delivers "
                            "within the step that sent)", str(sc.run.delay))
    if args.rt_priority is not None:
        if args.external:
            raise ValueError("--rt-priority: only for the agents this supervisor starts; give "
                             "'etcnet agent ... --rt-priority P' to an external agent")
        sched.check(args.rt_priority)  # before anything launches: every agent would refuse it
    if args.restart and args.external:
        raise ValueError("--restart: the supervisor restarts only the agents it starts; restart an "
                         "external agent by hand with 'etcnet agent ... --checkpoint DIR --restore'")
    scale = args.scale or sc.run.scale
    if sc.run.T / scale > MAX_WALL_S:
        raise ValueError(f"--scale: {scale:g} makes T = {sc.run.T:g} s last {sc.run.T / scale:.3g} s "
                         f"of wall time, more than a day (expected >= {sc.run.T / MAX_WALL_S:.3g})")
    run_id = args.run_id or secrets.token_hex(4)
    out = Path(args.out) if args.out else Path("runs") / (
        time.strftime("%Y%m%d-%H%M%S") + f"-{sc.name}-{label(sc.trigger.spec)}-{run_id}")
    if args.connect:
        mode, endpoint, listen = args.mode or "client", args.connect[0], args.listen
    else:
        listen = args.listen or [f"tcp/127.0.0.1:{free_port()}"]
        endpoint = listen[0].replace("0.0.0.0", "127.0.0.1")
        mode = args.mode or "router"
    fresh_folder(out, args.overwrite)
    extra, creds = _security(args, out, sc.N, embedded=not args.connect)
    if args.connect:
        # a supervisor gives up on a router that never answers (agents started by hand wait)
        extra = extra + [("connect/timeout_ms", str(int(args.router_timeout * 1000)))]
    conf = make_config(mode, args.connect, listen, args.config, args.cfg, extra)
    opts = RunOptions(path, out, scale, args.external, args.telemetry_every, args.grace,
                      endpoint=endpoint, run_id=run_id, clock_tolerance=args.clock_tolerance,
                      secrets=creds, supervisor_grace=args.supervisor_grace,
                      client=mode == "client", restart=args.restart, launcher=args.launcher,
                      join_timeout=args.join_timeout or max(60.0, float(sc.N)),
                      agent_flags=(*(("--rt-priority", str(args.rt_priority)) if args.rt_priority else ()),
                                   *(("--every-step",) if args.every_step else ())))
    quiet_logs()
    with open_session(conf, args.connect, lambda line: print(f"etcnet run: {line}", flush=True)) as session:
        if args.connect:
            _no_other_supervisor(session, run_id)
        sup = Supervisor(lambda put: SupervisorLink(session, run_id, put, opts.client), sc, opts,
                         _fault_hook())
        sup.rec.log(f"run {run_id}: {sc.name}, rule {sc.trigger.spec}, N = {sc.N}, scale {scale:g}, "
                    f"{mode} session on {endpoint}; folder {out}")
        live = None
        try:
            live = start_live(args.foxglove, sup.view, sup.rec)
            with Signals() as signals:
                summary = sup.execute(signals)
        finally:
            if live is not None:
                live.close()
            sup.close()
    print(f"wrote {out / 'report.md'}")
    return _say_ending(summary, sup.trace if args.debug else None)


def _fault_hook() -> "Callable[[], None] | None":
    """Test hook: ``ETCNET_TEST_FAULT=monitor`` raises an unexpected exception once the run has
    started (``tests/test_endings.py``: how an unexpected error ends a run)."""
    if os.environ.get("ETCNET_TEST_FAULT") != "monitor":
        return None

    def fault() -> None:
        raise RuntimeError("injected fault (ETCNET_TEST_FAULT=monitor)")
    return fault


def _no_other_supervisor(session: "zenoh.Session", run_id: str) -> None:
    """Two supervisors on one run id would both send the start: refuse the second."""
    if live_tokens(session, keys.supervisor_alive(run_id)):
        raise ValueError(f"--run-id {run_id}: a supervisor of this run is already live on that router")


def _say_ending(summary: dict, trace: str | None) -> int:
    """One line on stderr for every ending but a complete run (the traceback with --debug)."""
    ending = summary["ending"]
    if ending != "complete":
        what = ENDINGS[ending].text
        if summary.get("signal"):
            what += f" ({summary['signal']})"
        detail = f": {summary['ending_detail']}" if summary.get("ending_detail") else ""
        print(f"etcnet: {what}{detail}", file=sys.stderr)
        if trace:
            print(trace, file=sys.stderr, end="")
    return summary["exit_code"]
