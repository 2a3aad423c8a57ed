"""The agent's command line: flags, checks and options, without Zenoh.

A fork server (agent/forkserver.py) reads it before it forks, and no Zenoh may be loaded there;
``python -m agent`` (agent/__main__.py) turns the result into a session configuration.
"""

from __future__ import annotations

import argparse
import os
from typing import Callable

from agent.ids import AUTO, id_value, wish_of
from agent.node import AgentOptions
from transport.flags import OneLineParser, add_zenoh_flags, integer, number, rule_spec, run_id
from protocol.scenario import INITS, Scenario, load

# path -> scenario: ``load`` itself, or a cache of it (agent/forkserver.py)
Loader = Callable[[str], Scenario]


def parser() -> OneLineParser:
    """The flags of ``etcnet agent`` / ``python -m agent``."""
    p = OneLineParser(prog="etcnet agent", description="one agent process of an etcnet run")
    p.add_argument("scenario")
    p.add_argument("--id", type=_id_flag, metavar="ID|auto",
                   help="1-based agent id, or auto: any id no live agent of the run holds, "
                        "granted by its supervisor at the join (default: $ETCNET_ID)")
    p.add_argument("--run", type=run_id, required=True, help="run id given by the supervisor")
    p.add_argument("--rule", type=rule_spec, help="the rule and its parameters, as the "
                   "supervisor gives them (docs/rules.md)")
    p.add_argument("--init", choices=INITS)
    p.add_argument("--telemetry-every", type=integer(1), default=5, metavar="STEPS",
                   help="at least STEPS steps between two telemetry messages, and at most "
                        "5 a second of wall time whatever the scale")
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
                   help="stop when this process (the supervisor that launched us) is gone; "
                        "under its fork server, the server")
    p.add_argument("--credentials", metavar="FILE", help="'user:password' file of a secure router")
    p.add_argument("--every-step", action="store_true",
                   help="wake at every boundary, even one with nothing to do (a plant read every "
                        "step); by default such boundaries are taken late, together")
    p.add_argument("--rt-priority", type=integer(1), default=0, metavar="P",
                   help="the real-time phase's record path under SCHED_FIFO: Zenoh's threads "
                        "at P (1-99; root or CAP_SYS_NICE), the main thread at P - 1 from the "
                        "wake before an own event to its send")
    add_zenoh_flags(p)
    return p


def options(argv: list[str], loader: Loader = load) -> tuple[argparse.Namespace, Scenario, AgentOptions]:
    """The parsed flags, the scenario under the asked rule and init, the agent's options.

    A usage error exits 2 with one line (argparse); a bad scenario raises its EtcnetError.
    """
    p = parser()
    a = p.parse_args(argv)
    sc = loader(a.scenario)
    sc = sc.with_rule(a.rule) if a.rule else sc
    sc = sc.replace(init=a.init) if a.init else sc
    raw = _agent_id(p, a.id, sc.N)
    if not a.connect and not a.config:
        p.error("-e/--connect: expected the router's endpoint, e.g. -e tcp/10.0.0.1:7447")
    for flag, given in (("--restore", a.restore), ("--resume", a.resume)):
        if given and not a.checkpoint:
            p.error(f"{flag}: expected --checkpoint DIR too")
    wish = wish_of(raw, a.resume, a.restore, a.checkpoint, a.run, sc.N, sc.run.T)
    if a.restore and not wish.resume:
        p.error(f"--restore: expected a checkpoint of run {a.run} that is not over in "
                f"{a.checkpoint}, found none")
    # the id and the restore are the supervisor's grant (agent/ids.py: join)
    opts = AgentOptions(0, a.run, a.telemetry_every, a.clock_offset, a.stop_grace,
                        a.supervisor_grace, a.checkpoint, False, tuple(a.connect), a.rt_priority,
                        not a.every_step, wish)
    return a, sc, opts


def _id_flag(text: str) -> int | str:
    try:
        return id_value(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _agent_id(p: OneLineParser, given: int | str | None, N: int) -> int | str:
    """``--id``, else ``$ETCNET_ID``: ``auto`` or an id of ``1..N``."""
    flag = "--id"
    if given is None:
        env = os.environ.get("ETCNET_ID")
        if env is None:
            p.error("--id: expected an agent id or auto (or ETCNET_ID in the environment)")
        flag = "ETCNET_ID"
        try:
            given = id_value(env)
        except ValueError as exc:
            p.error(f"{flag}: {exc}")
    if given != AUTO and not 1 <= int(given) <= N:
        p.error(f"{flag}: expected 1..{N} or auto, found {given}")
    return given
