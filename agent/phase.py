"""The phases of one agent's runtime (agent/runtime.py) and what moves it from one to the next.

::

    HANDSHAKE --handshake(hash ok)--> RELAYING --rounds done--> INITIAL --every initial record-->
    READY --start--> RUNNING --step S--> FINISHING --next boundary--> SUMMARY_SENT
    --stop / stop grace--> STOPPED
    (restore) RESTORING --router matched / MATCH_TIMEOUT_S--> RUNNING

RUNNING's first ``PREROLL_STEPS`` boundaries (before t0) step a throwaway twin of the core
(agent/runtime.py): nothing is sent or counted. From every phase: a stop (control message or signal) or the supervisor gone for its grace sends
the summary and ends in STOPPED; a handshake with another scenario's hash answers ready with our
hash and goes to SUMMARY_SENT. Inbound items move the runtime (``take``); so does time
(``on_time`` at ``next_deadline``: a step boundary, the match timeout, the stop grace, the
supervisor's grace).
"""

from __future__ import annotations

from enum import Enum


class Phase(Enum):
    HANDSHAKE = "waiting for the handshake"
    RELAYING = "relaying the handshake"
    INITIAL = "waiting for the initial records"
    READY = "ready, waiting for the start"
    RESTORING = "restoring, waiting for the router to match"
    RUNNING = "running"
    FINISHING = "last step done, the summary goes at the next boundary"
    SUMMARY_SENT = "summary sent, waiting for the stop"
    STOPPED = "stopped"


# the control kind a phase waits for; any other (but stop) is counted as ignored
AWAITS = {Phase.HANDSHAKE: "handshake", Phase.READY: "start"}
# a handshake (of our scenario) again in these phases: send what the handshake sent, again
HANDSHAKE_AGAIN = (Phase.RELAYING, Phase.INITIAL, Phase.READY)
