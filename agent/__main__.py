"""``python -m agent SCENARIO --id I --run RUN [--credentials FILE] [-m MODE] [-e EP] [-l EP] [-c FILE] [--cfg K:V]``."""

from __future__ import annotations

import sys
from pathlib import Path

import zenoh

from agent import checkpoint
from agent.node import AgentNode, AgentOptions
from agent.orphan import stop_with_parent
from agent.session import make_config, security
from protocol.errors import EtcnetError
from protocol.flags import OneLineParser, add_zenoh_flags, integer, number, run_id
from protocol.scenario import INITS, RULES, Scenario, load
from transport.agent import AgentLink
from transport.session import open_session


def main(conf: zenoh.Config, scenario: Scenario, opts: AgentOptions) -> int:
    """Open the session, run the agent, close everything whatever happens."""
    zenoh.init_log_from_env_or("error")
    say = lambda line: print(f"etcnet agent {opts.agent_id}: {line}", flush=True)  # noqa: E731
    with open_session(conf, opts.connect, say) as session:
        say(f"session open ({', '.join(opts.connect) or 'configured endpoints'}), run {opts.run}")
        node = AgentNode(scenario, opts, lambda put, reply, nbrs: AgentLink(
            session, opts.run, opts.agent_id, nbrs, put, reply))
        say("joined (liveliness token declared); waiting for the supervisor's handshake")
        try:
            return node.main()
        finally:
            node.close()


def parse(argv: list[str]) -> tuple[zenoh.Config, Scenario, AgentOptions]:
    p = OneLineParser(prog="etcnet agent", description=__doc__)
    p.add_argument("scenario")
    p.add_argument("--id", type=integer(1), required=True, help="1-based agent id")
    p.add_argument("--run", type=run_id, required=True, help="run id given by the supervisor")
    p.add_argument("--rule", choices=RULES)
    p.add_argument("--init", choices=INITS)
    p.add_argument("--telemetry-every", type=integer(1), default=5, metavar="STEPS",
                   help="at least STEPS steps between two telemetry messages, and at most "
                        "10 a second of wall time whatever the scale")
    p.add_argument("--clock-offset", type=number(), default=0.0, metavar="SECONDS",
                   help="pretend this host's clock is off by SECONDS (tests)")
    p.add_argument("--stop-grace", type=number(minimum=0), default=10.0, metavar="SECONDS",
                   help="after the summary, wait this long for the supervisor's stop")
    p.add_argument("--supervisor-grace", type=number(above=0), default=5.0, metavar="SECONDS",
                   help="stop if the supervisor's liveliness token stays gone this long")
    p.add_argument("--checkpoint", metavar="DIR", help="write atomic checkpoints to DIR")
    p.add_argument("--restore", action="store_true",
                   help="resume from the checkpoint in --checkpoint DIR (after a crash)")
    p.add_argument("--resume", action="store_true",
                   help="restore by itself when --checkpoint DIR holds a checkpoint of this run "
                        "that is not over (an agent started again by Docker's restart policy)")
    p.add_argument("--parent", type=integer(1), metavar="PID",
                   help="stop when this process (the supervisor that launched us) is gone")
    p.add_argument("--credentials", metavar="FILE", help="'user:password' file of a secure router")
    add_zenoh_flags(p)
    a = p.parse_args(argv)
    sc = load(a.scenario)
    sc = sc.with_rule(a.rule) if a.rule else sc
    sc = sc.replace(init=a.init) if a.init else sc
    if not 1 <= a.id <= sc.N:
        p.error(f"--id: expected 1..{sc.N}, found {a.id}")
    if not a.connect and not a.config:
        p.error("-e/--connect: expected the router's endpoint, e.g. -e tcp/10.0.0.1:7447")
    for flag, given in (("--restore", a.restore), ("--resume", a.resume)):
        if given and not a.checkpoint:
            p.error(f"{flag}: expected --checkpoint DIR too")
    restore = a.restore or (a.resume and checkpoint.resumable(Path(a.checkpoint), a.id, a.run, sc.run.T))
    opts = AgentOptions(a.id, a.run, a.telemetry_every, a.clock_offset, a.stop_grace,
                        a.supervisor_grace, a.checkpoint, restore, tuple(a.connect))
    extra = security(a.credentials, a.tls_ca, a.tls_cert, a.tls_key)
    if a.parent:
        stop_with_parent(a.parent)
    return make_config(a.mode, a.connect, a.listen, a.config, a.cfg, extra), sc, opts


if __name__ == "__main__":
    try:
        conf, sc, opts = parse(sys.argv[1:])
        raise SystemExit(main(conf, sc, opts))
    except (EtcnetError, ValueError, OSError) as exc:
        print(f"etcnet agent: error: {exc}", file=sys.stderr)
        raise SystemExit(2)
