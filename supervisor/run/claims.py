"""Agents' ids, claimed at their join and decided by the run's one authority, its supervisor.

An agent holds a claimant token (``etcnet/<run>/claimant/<nonce>``) from before its claim to
its exit, then asks the supervisor's claim queryable for an id (docs/wire.md section 8). The
supervisor answers from its main loop, one claim after the other in arrival order, so two
claims never race for one id: an id is *held* while the claimant token of the agent granted it
is live (or that agent's own token is), and a claim gets only an id no one holds.

A claim that cannot be granted at once waits: for its claimant's token (it may come after the
query), or for an id to come free (a process that died a moment ago: its tokens' DELETE may
still be on its way). Past its wait it is refused with the reason. This module knows no Zenoh
and no process: it is driven by claims, claimant tokens and a clock.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from protocol.wire.messages import Claim, Grant

# how long a claim may wait for its token or for an id to come free: a SIGKILLed process's
# tokens go within milliseconds (its TCP connection closes)
CLAIM_WAIT_S = 3.0
# a claim that holds checkpoints (a restarted agent) waits out the lease as well (10 s): the
# process it replaces may have lost its link rather than died
RESUME_WAIT_S = 12.0


@dataclass
class Pending:
    """A claim not answered yet: its reply is deferred to the supervisor's main loop."""

    claim: Claim
    answer: Callable[[Grant], None]
    deadline: float


class Claims:
    """The ids of one run of ``N`` agents: who holds which, and the claims still waiting.

    Parameters
    ----------
    agent_live : callable
        ``agent_live(k)``: agent ``k``'s own liveliness token is here (an id is held by it too).
    started : callable
        The run has started: only a claim that resumes a checkpoint gets an id still free.
    log : callable
        ``log(line, echo)``: every grant (``echo`` False) and refusal (``echo`` True).
    """

    def __init__(self, run: str, N: int, clock: Callable[[], float],
                 agent_live: Callable[[int], bool], started: Callable[[], bool],
                 log: Callable[[str, bool], None]) -> None:
        self.run, self.N, self.clock = run, N, clock
        self.agent_live, self.started, self.log = agent_live, started, log
        self.holders: dict[str, int] = {}  # claimant nonce -> the id granted to it
        self.tokens: set[str] = set()      # claimant tokens live now
        self.pending: list[Pending] = []
        self.granted_to: set[str] = set()
        self.refused: dict[str, int] = {}

    # ---- what comes in ------------------------------------------------------------------
    def claim(self, msg: Claim, answer: Callable[[Grant], None]) -> None:
        """A claim arrived; ``answer`` sends its reply (once)."""
        wait = RESUME_WAIT_S if msg.resume else CLAIM_WAIT_S
        self.pending.append(Pending(msg, answer, self.clock() + wait))
        self.decide()

    def token(self, nonce: str, put: bool) -> None:
        """A claimant token appeared (``put``) or went."""
        (self.tokens.add if put else self.tokens.discard)(nonce)
        self.decide()

    def decide(self) -> None:
        """Answer every waiting claim that can be answered now, in arrival order."""
        if not self.pending:
            return
        now, waiting, held = self.clock(), [], self._held()
        for p in self.pending:
            grant = self._try(p.claim, now >= p.deadline, held)
            if grant is None:
                waiting.append(p)
            else:
                self._answer(p, grant)
        self.pending = waiting

    def next_deadline(self) -> float | None:
        """When the first waiting claim's wait is over (its refusal is due)."""
        return min((p.deadline for p in self.pending), default=None)

    def close(self) -> None:
        """The run is over: every claim still waiting is refused."""
        for p in self.pending:
            self._answer(p, self._refusal(p.claim, "ended"))
        self.pending = []

    def counts(self) -> dict:
        """For summary.json: claims granted, and refused by reason."""
        return {"granted": len(self.granted_to), "refused": dict(sorted(self.refused.items()))}

    # ---- deciding -----------------------------------------------------------------------
    def _held(self) -> set[int]:
        """The ids a live agent holds: by its claimant token, or by its own token."""
        return ({k for nonce, k in self.holders.items() if nonce in self.tokens}
                | {k for k in range(1, self.N + 1) if self.agent_live(k)})

    def _try(self, c: Claim, last: bool, held: set[int]) -> Grant | None:
        """The answer to ``c`` now, or None to let it wait (``last``: its wait is over);
        ``held`` gains the id granted."""
        if c.N != self.N:
            return self._refusal(c, "agents")
        if c.nonce in self.holders:  # asked again: the reply to its first claim was lost
            agent = self.holders[c.nonce]
            return Grant(self.run, c.nonce, agent, self.N, "", agent in c.resume)
        if c.nonce not in self.tokens:
            return self._refusal(c, "token") if last else None
        agent, reason = self._choose(c, held)
        if agent:
            held.add(agent)
            # whoever had it before is gone (else it would be held): its nonce no longer counts
            self.holders = {n: k for n, k in self.holders.items() if k != agent}
            self.holders[c.nonce] = agent
            return Grant(self.run, c.nonce, agent, self.N, "", agent in c.resume)
        return self._refusal(c, reason) if last else None

    def _choose(self, c: Claim, held: set[int]) -> tuple[int, str]:
        """``(id, "")`` for ``c``, or ``(0, why not)``."""
        free = [k for k in range(1, self.N + 1) if k not in held]
        if c.exact:
            return (c.want, "") if c.want in free else (0, "held")
        resumable = [k for k in c.resume if k in free]
        if resumable:
            return (c.want if c.want in resumable else min(resumable)), ""
        if not free:
            return 0, "full"
        if self.started():
            return 0, "started"  # a fresh agent would wait for a handshake long gone
        return (c.want if c.want in free else free[0]), ""

    def _refusal(self, c: Claim, reason: str) -> Grant:
        return Grant(self.run, c.nonce, 0, self.N, reason, False)

    def _answer(self, p: Pending, g: Grant) -> None:
        c = p.claim
        who = f"{c.host} pid {c.pid}"
        asked = (f"--id {c.want}" if c.exact else "--id auto" + (f", hint {c.want}" if c.want else "")
                 + (f", checkpoints of {c.resume}" if c.resume else ""))
        if g.refused:
            self.refused[g.refused] = self.refused.get(g.refused, 0) + 1
            self.log(f"CLAIM REFUSED ({g.refused}): {asked} from {who}", True)
        elif c.nonce not in self.granted_to:  # a claim asked again is one grant
            self.granted_to.add(c.nonce)
            self.log(f"agent {g.agent}: id granted to {who} ({asked})"
                     + (", resuming its checkpoint" if g.resume else ""), False)
        p.answer(g)
