"""Initialising ``thetahat_i(0)`` (docs/design.md section 4).

``relay``: synchronous rounds over the graph. In round r every agent sends
``x_i(0)``, its ``thetahat_i(0)`` and which blocks it knows; agent i fills the
p-block from in-neighbour j as ``(x_i(0) - x_j(0)) + thetahat_jp(0)``. After
round r every agent at distance <= r + 1 upstream is exact.
``neighbors``: one round, only ``x_j(0)`` of in-neighbours is used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from protocol.matrices import block_of, hops, others


@dataclass(frozen=True, eq=False)
class HandshakeMsg:
    """One relay round of one agent (ids 1-based)."""

    agent: int
    round: int
    x0: np.ndarray
    theta: np.ndarray
    known: tuple[bool, ...]


def upstream_distances(adj: np.ndarray, i: int) -> dict[int, int]:
    """Shortest path length from every agent upstream of i to i (0-based)."""
    dist = hops(adj, i)
    return {int(j): int(dist[j]) for j in np.flatnonzero(np.isfinite(dist)) if j != i}


def handshake_rounds(adj: np.ndarray, init: str, has_theta: bool) -> int:
    """Rounds every agent runs; all agents derive the same number from the graph."""
    if not has_theta:
        return 0
    if init == "neighbors":
        return 1
    dist = hops(adj)
    return max(int(np.max(dist, where=np.isfinite(dist), initial=1)), 1)


class Handshake:
    """One agent's side of the handshake; feed it messages, read ``theta``.

    Parameters
    ----------
    adj : ndarray
        Adjacency matrix of the scenario.
    agent_id : int
        1-based id of this agent.
    x0 : ndarray
        This agent's own initial state.
    rounds : int
        From :func:`handshake_rounds`.
    """

    def __init__(self, adj: np.ndarray, agent_id: int, x0: np.ndarray, rounds: int) -> None:
        self.adj = adj
        self.id = agent_id
        self.k = agent_id - 1
        self.N = adj.shape[0]
        self.n = x0.shape[0]
        self.x0 = np.array(x0, dtype=float)
        self.rounds = rounds
        self.round = 0
        self.theta = np.zeros((self.N - 1) * self.n)
        self.known = [False] * (self.N - 1)
        self.in_nb = tuple(int(j) for j in np.flatnonzero(adj[self.k] > 0))
        self.inbox: dict[int, dict[int, HandshakeMsg]] = {}

    @property
    def done(self) -> bool:
        return self.round >= self.rounds

    def message(self) -> HandshakeMsg:
        """The message of the current round."""
        return HandshakeMsg(self.id, self.round, self.x0.copy(), self.theta.copy(), tuple(self.known))

    def receive(self, msg: HandshakeMsg) -> None:
        """Keep an in-neighbour's message until its round is due; others are ignored."""
        if msg.agent - 1 in self.in_nb and msg.round >= self.round:
            self.inbox.setdefault(msg.round, {})[msg.agent - 1] = msg

    def ready(self) -> bool:
        """Every in-neighbour's message of the current round is here."""
        return not self.done and len(self.inbox.get(self.round, {})) == len(self.in_nb)

    def advance(self) -> None:
        """Use the current round's messages and move to the next round."""
        msgs = self.inbox.pop(self.round, {})
        # first source wins (in-neighbours in order, j's own block before its relayed
        # ones), and a block known before this round is never rewritten
        free = ~np.array(self.known, dtype=bool)
        theta = self.theta.reshape(self.N - 1, self.n)
        for j in self.in_nb:
            msg = msgs[j]
            diff = self.x0 - msg.x0
            own = block_of(self.k, j)
            if free[own]:
                theta[own], free[own] = diff, False
            # j's blocks p != i, as blocks of theta_i
            src = np.flatnonzero(np.array(msg.known, dtype=bool) & (others(self.N, j) != self.k))
            dst = others(self.N, j)[src]
            dst = dst - (dst > self.k)
            take = free[dst]
            theta[dst[take]] = diff + np.reshape(msg.theta, (self.N - 1, self.n))[src[take]]
            free[dst[take]] = False
        self.known = [not f for f in free.tolist()]
        self.round += 1
