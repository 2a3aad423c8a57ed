"""What one agent process is told on its command line, and the runtime's fixed periods."""

from __future__ import annotations

from dataclasses import dataclass

# steps between checkpoints, each agent at its own phase (agent/runtime.py checkpoint_phase;
# one is also written after each own record is sent)
CHECKPOINT_EVERY = 20
# a restored agent publishes once the router has told its fresh session who subscribes, or
# after this long anyway
MATCH_TIMEOUT_S = 5.0


@dataclass(frozen=True)
class Wish:
    """The id an agent asks its run for at its join (agent/ids.py)."""

    want: int = 0                   # 0: any; else the id asked for (exact) or hinted
    exact: bool = False             # --id K: that id or none
    resume: tuple[int, ...] = ()    # ids whose checkpoint in --checkpoint DIR it can resume
    why: str = ""                   # where ``want`` came from, for the agent's log


@dataclass(frozen=True)
class AgentOptions:
    """What one agent process is told on its command line."""

    agent_id: int  # 0 until the run's supervisor has granted the id (--id auto)
    run: str
    telemetry_every: int = 5
    clock_offset: float = 0.0
    stop_grace: float = 10.0
    supervisor_grace: float = 5.0
    checkpoint_dir: str | None = None
    restore: bool = False
    connect: tuple[str, ...] = ()
    rt_priority: int = 0  # SCHED_FIFO priority of the real-time phase (transport/sched.py); 0: off
    coalesce: bool = True  # boundaries with nothing to do taken late, together (runtime.next_wake)
    wish: Wish = Wish()  # what it claims at its join; agent_id and restore follow the grant
