"""Initialising ``thetahat_i(0)`` (DESIGN.md section 4).

``relay``: synchronous rounds over the graph. In round r every agent sends
``x_i(0)``, its ``thetahat_i(0)`` and which blocks it knows; agent i fills the
p-block from in-neighbour j as ``(x_i(0) - x_j(0)) + thetahat_jp(0)``. After
round r every agent at distance <= r + 1 upstream is exact.
``neighbors``: one round, only ``x_j(0)`` of in-neighbours is used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from protocol.matrices import block_of, others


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
    dist, frontier = {i: 0}, [i]
    while frontier:
        nxt = []
        for q in frontier:
            for j in np.flatnonzero(adj[q] > 0):
                if int(j) not in dist:
                    dist[int(j)] = dist[q] + 1
                    nxt.append(int(j))
        frontier = nxt
    del dist[i]
    return dist


def handshake_rounds(adj: np.ndarray, init: str, has_theta: bool) -> int:
    """Rounds every agent runs; all agents derive the same number from the graph."""
    if not has_theta:
        return 0
    if init == "neighbors":
        return 1
    depth = [max(upstream_distances(adj, i).values(), default=1) for i in range(adj.shape[0])]
    return max(max(depth), 1)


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
        known_before = list(self.known)
        n = self.n
        for j in self.in_nb:
            msg = msgs[j]
            diff = self.x0 - msg.x0
            self._fill(block_of(self.k, j), diff, known_before)
            for b_jp, p in enumerate(others(self.N, j)):
                if p != self.k and msg.known[b_jp]:
                    self._fill(block_of(self.k, int(p)), diff + msg.theta[b_jp * n:(b_jp + 1) * n],
                               known_before)
        self.round += 1

    def _fill(self, block: int, value: np.ndarray, known_before: list[bool]) -> None:
        # first source wins, and a block known before this round is never rewritten
        if not known_before[block] and not self.known[block]:
            self.theta[block * self.n:(block + 1) * self.n] = value
            self.known[block] = True
