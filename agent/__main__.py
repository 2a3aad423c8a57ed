"""``python -m agent SCENARIO --id I|auto --run RUN [--credentials FILE] [-m MODE] [-e EP] [-l EP] [-c FILE] [--cfg K:V]``."""

from __future__ import annotations

import sys
from dataclasses import replace

import zenoh

from agent.args import Loader, options
from agent.ids import join, new_nonce, speaks_as
from agent.node import AgentNode, AgentOptions
from agent.orphan import stop_with_parent
from agent.connection import make_config, security
from transport import sched
from protocol.errors import EtcnetError
from protocol.scenario import Scenario, load
from transport.agent_link import AgentLink
from transport.claimant import Claimant
from transport.session import open_session
from transport.title import set_title


def _sayer(agent: int):
    name = f"etcnet agent {agent}" if agent else "etcnet agent"
    return lambda line: print(f"{name}: {line}", flush=True)


def main(conf: zenoh.Config, scenario: Scenario, opts: AgentOptions) -> int:
    """Open the session, claim the id, run the agent, close everything whatever happens."""
    zenoh.init_log_from_env_or("error")
    say = _sayer(opts.wish.want if opts.wish.exact else 0)
    with open_session(conf, opts.connect, say) as session:
        say(f"session open ({', '.join(opts.connect) or 'configured endpoints'}), run {opts.run}")
        nonce = new_nonce()
        claimant = Claimant(session, opts.run, nonce)
        try:
            opts = join(claimant, nonce, scenario.N, opts, f"scenario {scenario.name}", say)
            say = _sayer(opts.agent_id)
            set_title(f"agent {opts.agent_id} run {opts.run}")  # the id is known from here on
            say(f"id {opts.agent_id} granted by the supervisor"
                + (", resuming its checkpoint" if opts.restore else ""))
            node = AgentNode(scenario, opts, lambda put, reply, nbrs: AgentLink(
                session, opts.run, opts.agent_id, nbrs, put, reply))
            say("joined (liveliness token declared); waiting for the supervisor's handshake")
            try:
                return node.main()
            finally:
                node.close()
        finally:
            claimant.close()


def parse(argv: list[str], loader: Loader = load) -> tuple[zenoh.Config, Scenario, AgentOptions]:
    """The session configuration, scenario and options of a command line (agent/args.py)."""
    a, sc, opts = options(argv, loader)
    extra, user = security(a.credentials, a.tls_ca, a.tls_cert, a.tls_key)
    if user is not None:
        opts = replace(opts, wish=speaks_as(opts.wish, user))
    if a.rt_priority:
        sched.check(a.rt_priority)  # refused here, in one line, not at the start of the run
    if a.parent:
        stop_with_parent(a.parent)
    return make_config(a.mode, a.connect, a.listen, a.config, a.cfg, extra), sc, opts


def run(argv: list[str], loader: Loader = load) -> int:
    """The whole agent process from its command line; the exit code (2: bad input)."""
    try:
        conf, sc, opts = parse(argv, loader)
        wish = opts.wish
        set_title(f"agent {wish.want} run {opts.run}" if wish.exact
                  else f"agent (claiming an id) run {opts.run}")
        return main(conf, sc, opts)
    except (EtcnetError, ValueError, OSError) as exc:
        print(f"etcnet agent: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # Ctrl-C while it waits for its router or supervisor (the run's own SIGINT handler
        # comes with the node): the session is closed on the way out, nothing was held
        print("etcnet agent: interrupted before its run started", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(run(sys.argv[1:]))
