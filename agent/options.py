"""What one agent process is told on its command line, and the runtime's fixed periods."""

from __future__ import annotations

from dataclasses import dataclass

# steps between checkpoints (one is also written at every own event, before it is sent)
CHECKPOINT_EVERY = 20
# a restored agent publishes once the router has told its fresh session who subscribes, or
# after this long anyway
MATCH_TIMEOUT_S = 5.0


@dataclass(frozen=True)
class AgentOptions:
    """What one agent process is told on its command line."""

    agent_id: int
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
