"""An agent's side of the id claim (docs/wire.md section 8): its claimant token, the run's
supervisor watched, the claim query. What to claim and what a grant means: agent/ids.py.

The claimant token is declared first and held until the process ends: the supervisor counts
an id as held while the token of the agent it was granted to is live, so a process that dies
frees its id within milliseconds (its TCP connection closes) and never before.
"""

from __future__ import annotations

import queue
from typing import Callable

import zenoh

from protocol.wire import keys
from transport.samples import liveliness as _liveliness


class Claimant:
    """The claimant token ``nonce`` of run ``run`` and a watch on that run's supervisor."""

    def __init__(self, session: zenoh.Session, run: str, nonce: str) -> None:
        self.s, self.run = session, run
        self.seen: queue.SimpleQueue[bool] = queue.SimpleQueue()  # supervisor token PUT/DELETE
        self.here = False
        live = session.liveliness()
        self.token = live.declare_token(keys.claimant_key(run, nonce))
        self.watch: zenoh.Subscriber | None = live.declare_subscriber(
            keys.supervisor_alive(run), lambda s: self.seen.put(_liveliness(s)[1]), history=True)

    def wait_supervisor(self, every: float, say: Callable[[str], None]) -> None:
        """Block until the run's supervisor token is here (its claim queryable is declared
        before it); say so every ``every`` s meanwhile. No query is made while waiting: every
        ``get`` costs about 1 KB that Zenoh never gives back."""
        waited = 0.0
        while True:
            try:
                while True:
                    self.here = self.seen.get_nowait()
            except queue.Empty:
                pass
            if self.here:
                return
            try:
                self.here = self.seen.get(timeout=every)
            except queue.Empty:
                waited += every
                say(f"waiting for the supervisor of run {self.run}: {waited:.0f} s")

    def ask(self, payload: bytes, timeout: float) -> bytes | str | None:
        """One claim: the supervisor's reply (bytes), its error reply (a str: the claim did
        not decode), or None when none came within ``timeout``."""
        for reply in self.s.get(keys.claim_key(self.run), payload=payload, timeout=timeout):
            if reply.ok is not None:
                return reply.ok.payload.to_bytes()
            text = reply.err.payload.to_string()
            if text != "Timeout":  # Zenoh's own error reply when no answer came in time
                return text
        return None

    def granted(self) -> None:
        """The id is ours: the agent's link watches the supervisor from now on."""
        if self.watch is not None:
            self.watch.undeclare()
            self.watch = None

    def close(self) -> None:
        """Undeclare the watch and the token (docs/design.md section 8: no hang at exit)."""
        self.granted()
        self.token.undeclare()
