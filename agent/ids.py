"""An agent's id: asked for at its join, granted by the run's supervisor (docs/wire.md section 8).

``--id K`` (or ``ETCNET_ID=K``) asks for K and nothing else; ``--id auto`` (``ETCNET_ID=auto``)
takes any id no live agent holds. An index an orchestrator gives a replica is the id it would
rather have: ``JOB_COMPLETION_INDEX`` (a Kubernetes Indexed Job, 0-based), ``SLOT`` (a Swarm
``{{.Task.Slot}}``, 1-based), a StatefulSet ordinal at the end of the host name (``name-3``,
0-based, under Kubernetes only). It is a hint, never a proof: a Swarm replicated job measured
here gave one task its node id instead of a slot, and two replicas may say the same index.

With ``--checkpoint DIR --resume`` the agent also names the ids whose checkpoint of the run it
could resume; an agent restarted by its orchestrator gets one of those back (its own: the
other ids are held by their live agents) and restores from it. No Zenoh here: the fork server
loads this module, and the claimant (transport/claimant.py) is handed in.
"""

from __future__ import annotations

import os
import re
import secrets
import socket
from dataclasses import replace
from pathlib import Path
from typing import Callable, Mapping, Protocol

from agent import checkpoint
from agent.options import AgentOptions, Wish
from protocol.errors import EtcnetError, RejectError
from protocol.wire.messages import Claim, Expect, Grant, decode, encode

AUTO = "auto"
# orchestrators' indexes, in the order they are believed: (variable, what makes it 1-based)
INDEXES = (("JOB_COMPLETION_INDEX", 1), ("SLOT", 0))
# a StatefulSet pod's host name ends in its ordinal
ORDINAL = re.compile(r"^.+-(\d+)$")
# a claim not answered in this long is asked again (the supervisor answers from its main
# loop, which its clock check may hold for seconds; a claim waits up to 12 s there)
CLAIM_TIMEOUT_S = 30.0
SAY_EVERY_S = 5.0


class ClaimRefused(EtcnetError):
    """The run's supervisor refused the claim; the message is the one line the agent says."""


class Claiming(Protocol):
    """What :func:`join` needs of transport/claimant.py's ``Claimant``."""

    def wait_supervisor(self, every: float, say: Callable[[str], None]) -> None: ...

    def ask(self, payload: bytes, timeout: float) -> bytes | str | None: ...

    def granted(self) -> None: ...


def id_value(text: str) -> int | str:
    """``--id``'s argument: ``auto`` or an integer >= 1 (ValueError otherwise)."""
    if text.strip().lower() == AUTO:
        return AUTO
    if not text.strip().isdigit() or int(text) < 1:
        raise ValueError(f"expected an agent id >= 1 or auto, found {text!r}")
    return int(text)


def hint(env: Mapping[str, str], host: str, N: int) -> tuple[int, str]:
    """The id an orchestrator's index suggests, with where it came from; ``(0, note)`` if none
    fits (the note says why a variable that was there is ignored, else it is empty)."""
    notes = []
    found = [(name, env[name], base) for name, base in INDEXES if name in env]
    m = ORDINAL.match(host)
    if m and "KUBERNETES_SERVICE_HOST" in env:
        found.append(("the host name", m.group(1), 1))
    for name, raw, base in found:
        if not raw.strip().isdigit():
            notes.append(f"{name}={raw[:24]}: not an index, ignored")
            continue
        k = int(raw) + base
        if 1 <= k <= N:
            return k, f"{name} {raw}"
        notes.append(f"{name}={raw}: outside 1..{N}, ignored")
    return 0, "; ".join(notes)


def resumable_ids(folder: Path, run: str, T: float, N: int) -> tuple[int, ...]:
    """Ids of ``1..N`` whose checkpoint in ``folder`` belongs to ``run`` and is not over."""
    return tuple(k for k in range(1, N + 1) if checkpoint.resumable(folder, k, run, T))


def new_nonce() -> str:
    """The claimant's name: 16 hex digits, new for every process."""
    return secrets.token_hex(8)


def join(claimant: Claiming, nonce: str, N: int, opts: AgentOptions, scenario: str,
         say: Callable[[str], None]) -> AgentOptions:
    """Claim an id of run ``opts.run`` once its supervisor is here; the options with the id
    granted (and ``restore`` when it is one whose checkpoint we hold), or ClaimRefused."""
    w = opts.wish
    if w.why:
        say(w.why)
    claim = Claim(opts.run, nonce, socket.gethostname(), os.getpid(), N, w.want, w.exact,
                  list(w.resume))
    grant = _grant(_ask(claimant, encode(claim), say), nonce, opts.run)
    if grant.refused:
        raise ClaimRefused(refusal(grant, w, opts.run, N, scenario))
    claimant.granted()
    return replace(opts, agent_id=grant.agent, restore=grant.resume)


def _ask(claimant: Claiming, payload: bytes, say: Callable[[str], None]) -> bytes | str:
    """The supervisor's reply to the claim, asked once it is here and again (the same claim)
    only when no answer came in CLAIM_TIMEOUT_S."""
    while True:
        claimant.wait_supervisor(SAY_EVERY_S, say)
        reply = claimant.ask(payload, CLAIM_TIMEOUT_S)
        if reply is not None:
            return reply
        say(f"no answer to the claim in {CLAIM_TIMEOUT_S:g} s; asking again")


def _grant(reply: bytes | str, nonce: str, run: str) -> Grant:
    """The grant in ``reply``, strictly decoded; ClaimRefused if there is none to read."""
    if isinstance(reply, str):
        raise ClaimRefused(f"the supervisor of run {run} rejected the claim: {reply}")
    try:
        grant = decode(reply, Expect(run), Grant)
    except RejectError as exc:
        raise ClaimRefused(f"the supervisor of run {run} answered the claim with a message "
                           f"this agent rejects ({exc})") from None
    if grant.nonce != nonce:
        raise ClaimRefused(f"the supervisor of run {run} answered another claim "
                           f"({grant.nonce}, ours {nonce})")
    return grant


def refusal(g: Grant, w: Wish, run: str, N: int, scenario: str) -> str:
    """The one line an agent says for a refused claim, naming the problem."""
    asked = f"--id {w.want}" if w.exact else "--id auto"
    return {
        "held": f"{asked}: agent {w.want} of run {run} is held by a live agent; give another "
                "id, or --id auto",
        "full": f"{asked}: every id 1..{g.N} of run {run} is held by a live agent (the run is full)",
        "started": f"{asked}: run {run} has started; only an agent that resumes a checkpoint "
                   "of it can join now (--checkpoint DIR --resume)",
        "agents": f"{scenario}: {N} agents, but the supervisor of run {run} runs {g.N}: every "
                  "process of a run needs the same scenario",
        "token": f"{asked}: the supervisor of run {run} never saw this agent's claimant token",
        "ended": f"{asked}: run {run} is over",
    }[g.refused]


def speaks_as(w: Wish, user: str) -> Wish:
    """The wish of an agent whose ``--credentials`` are ``user``'s: a secure router lets user
    ``agentK`` speak as agent K alone (transport/settings.py), so K is the one id it can hold.
    ValueError when ``--id`` names another."""
    m = re.fullmatch(r"agent(\d+)", user)
    if m is None:
        return w
    k = int(m.group(1))
    if w.exact and w.want != k:
        raise ValueError(f"--id {w.want}: the credentials are user {user}'s, whom the router "
                         f"lets speak as agent {k} only")
    return w if w.exact else Wish(k, True, tuple(i for i in w.resume if i == k),
                                  f"id {k} from the credentials (user {user})")


def wish_of(raw: int | str, resume: bool, restore: bool, folder: str | None, run: str, N: int,
            T: float, env: Mapping[str, str] = os.environ) -> Wish:
    """What to claim for ``--id RAW`` (an int or auto) with the checkpoint flags."""
    if raw != AUTO:
        k = int(raw)
        mine = restore or (resume and checkpoint.resumable(Path(folder), k, run, T))  # type: ignore[arg-type]
        return Wish(k, True, (k,) if mine else ())
    found = resumable_ids(Path(folder), run, T, N) if folder and (resume or restore) else ()
    want, why = hint(env, socket.gethostname(), N)
    return Wish(want, False, found, f"preferred id {want} ({why})" if want else why)
