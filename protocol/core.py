"""The agent core: one agent's state machine under the sampled-data semantics.

Driven only by :meth:`AgentCore.advance`, :meth:`AgentCore.control` and
:meth:`AgentCore.receive`; it knows no clock and no transport, so the
reference simulator and the network agent run the very same code
(docs/design.md sections 2 and 3; docs/architecture.md).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from protocol.matrices import block_of, others
from protocol.model import Model
from protocol.network import Track
from protocol.rules import Boundary, Rule
from protocol.stepmaths import step_maths

DEFAULT_HISTORY = 1024
# disturbance samples drawn at once: the same stream as one draw per step, fewer calls
NOISE_BATCH = 256
# quiet steps planned at once (AgentCore._plan), more than a telemetry period at scale 1 (20
# steps): the runtime lets pass the boundaries it knows (agent/runtime.py next_wake); a record
# applied drops the rest of a plan
PLAN_STEPS = 32


def spread(k: int, N: int, period: int) -> int:
    """The step of each ``period`` at which agent index ``k`` (0-based) of N does a periodic
    task: spread evenly by index, so that N agents do not all do it at one boundary (a plan,
    a telemetry sample, a checkpoint)."""
    return k * period // N


# rebuilt from the scenario on restore, not checkpointed
_REBUILT = ("model", "net", "maths", "weights", "in_nb", "in_blocks", "other_blocks", "others",
            "plan",  # the plan: planned again from the state
            "prepared",  # the next event made ahead: made again, or at its boundary
            "rule", "decide", "on_event")  # the rule's: its memory is the state


@dataclass(frozen=True, eq=False)
class Record:
    """Content of one event of agent ``agent`` (1-based): stamp, state, predictor."""

    agent: int
    seq: int
    step: int
    x: np.ndarray
    theta: np.ndarray

    @property
    def zeta(self) -> np.ndarray:
        return np.concatenate([self.x, self.theta])


@dataclass
class Counters:
    """What a run must show per agent (docs/observing.md)."""

    events: int = 0
    late: int = 0
    stale: int = 0
    superseded: int = 0
    applied: int = 0
    event_steps: list[int] = field(default_factory=list)
    made_ahead: int = 0  # events whose record was made at the boundary before (not reported)
    applied_ahead: int = 0  # records applied before the event boundary they were due at (same)
    planned_waiting: int = 0  # steps taken from the plan while a record waited for a later one


class AgentCore:
    """One agent: plant, own record, received records, predictor, trigger, control.

    Parameters
    ----------
    model : Model
        Matrices of the scenario under its rule.
    agent_id : int
        1-based id.
    history : int
        Steps of own ``x_i`` and of ``thetahat_i``'s touches kept to apply late records
        exactly.

    Notes
    -----
    Records and ``thetahat_i`` are network vectors (protocol/network.py). A record's
    ``xhat_j`` is looked up per step (:class:`Track`). ``thetahat_i`` is kept as ``Y``
    at its last touch (reset, re-base) and advanced only when it is read: at an own
    event, at a touch. Every touch of the last ``history`` steps is kept with ``Y``
    before it (``snaps``), so a late record replays the touches from its stamp on.

    The quiet step's vectors (``x``, ``u``, the rows of ``hist_x``, ``xhat_j``) are lists
    of floats for a small n and arrays otherwise (protocol/stepmaths.py).
    """

    def __init__(self, model: Model, agent_id: int, history: int = DEFAULT_HISTORY) -> None:
        sc = model.scenario
        if not 1 <= agent_id <= model.N:
            raise ValueError(f"agent_id: expected 1..{model.N}, found {agent_id}")
        self.model, self.id, self.k = model, agent_id, agent_id - 1
        self.n, self.H = model.n, history
        self.delay, self.h = sc.run.delay, sc.run.h
        self.sigma = sc.run.sigma
        # the rule's hooks, None where it keeps the default (protocol/rules.py): the default
        # trigger, error >= threshold, is then tested inline, the very same comparison
        self.rule = rule = model.rule
        self.decide = None if type(rule).fires is Rule.fires else rule.fires
        self.on_event = None if type(rule).event is Rule.event else rule.event
        self.memory = rule.start(agent_id, model.N)
        self.rng = np.random.default_rng([sc.run.seed, agent_id])
        self.noise_scale = self.sigma * np.sqrt(self.h)
        self.maths = step_maths(model.Ad, model.Bd, model.K, model.error_map, model.net.floats)
        self.noise: list = []  # drawn rows, next last
        self.in_nb = sc.graph.in_neighbours(self.k)
        self.weights = {j: float(model.adj[self.k, j]) for j in self.in_nb}
        self.degree = sum(self.weights.values())
        self.net = model.net
        self.s = 0
        self.x = self.maths.vector(sc.x0[self.k])
        self.u = self.maths.vector(np.zeros(model.m))
        self.hist_x = [self.maths.vector(np.zeros(self.n))] * history
        # thetahat_i as a network vector Y after the touches of step Y_step
        self.Y = np.zeros(self.net.size if model.has_theta else 0)
        self.Y_step = 0
        # Y before the touches of each touched step (and at the oldest kept step)
        self.snaps: dict[int, np.ndarray] = {}
        # the oldest stamp whose touch Y does not hold yet: the replay waits for a read
        self.replay_owed: int | None = None
        self.resets: dict[int, dict[int, np.ndarray]] = {}
        # predictor-rebase: the additive reset each own event added to thetahat_i, by step
        self.rebases: dict[int, np.ndarray] = {}
        self.in_blocks = [(j, block_of(self.k, j) * self.n) for j in self.in_nb]
        self.others = others(model.N, self.k)  # every agent but i, in index order
        self.other_blocks = [block_of(self.k, p) * self.n for p in range(model.N)
                             if p != self.k and p not in self.weights]
        self.own: Track | None = None
        self.seq = -1
        self.recv: dict[int, Track] = {}
        self.recv_seq: dict[int, int] = {}
        self.pending: list[Record] = []
        self.counters = Counters()
        self.plan: list = []  # the next quiet steps (_plan), last first
        # the planned own event of the next boundary, made ahead (prepare_event)
        self.prepared: tuple | None = None
        self.plan_phase = spread(self.k, model.N, PLAN_STEPS)
        self.error_norm = 0.0
        self.threshold = model.threshold(0)

    # ---- t = 0 ---------------------------------------------------------------
    def initial_record(self, theta0: np.ndarray | None = None) -> Record:
        """The event every agent has at t = 0, with ``thetahat_i(0)`` from the handshake."""
        theta = np.zeros(self.model.theta_size) if theta0 is None else np.asarray(theta0, float)
        if theta.shape != (self.model.theta_size,):
            raise ValueError(f"theta0: expected shape ({self.model.theta_size},), found {theta.shape}")
        self.hist_x[0] = self.x
        if self.model.has_theta:
            self.Y = self.net.from_record(self.k, self.x, theta)
            self.snaps = {0: self.Y.copy()}
        return self._event()

    def receive_initial(self, rec: Record) -> None:
        """An in-neighbour's t = 0 record: known before the start, never late."""
        j = rec.agent - 1
        if j in self.weights:
            self.recv[j], self.recv_seq[j] = self._track(rec), rec.seq

    def begin(self) -> None:
        """Compute ``u_i(0)``; every in-neighbour's initial record must be known."""
        missing = [j + 1 for j in self.in_nb if j not in self.recv]
        if missing:
            raise RuntimeError(f"agent {self.id}: no initial record from agents {missing}")
        self.net.warm([self.k, *self.in_nb])
        self._control()

    # ---- one boundary ----------------------------------------------------------
    def receive(self, rec: Record) -> None:
        """Queue an in-neighbour's record; it is applied at its due boundary."""
        if rec.agent - 1 in self.weights:
            self.pending.append(rec)

    def advance(self) -> Record | None:
        """Phases 1-4 of boundary ``s + 1``: plant, propagate, apply due records, trigger."""
        self._plant_and_predictors()
        self._apply_due(self.s - self.delay)
        self._measure()
        if self.decide is None:
            fire = self.error_norm >= self.threshold
        else:
            fire, self.memory = self.decide(self._boundary(), self.memory)
        if fire:
            return self.fresh_record()
        return None

    def step(self) -> Record | None:
        """One whole boundary of this agent alone: :meth:`advance`, then :meth:`control`.

        What an agent does at its boundary (the reference delivers the other agents' records
        between the two). A quiet step of the float arithmetic is done in one piece
        (:meth:`_quiet`), with the very same operations in the same order.
        """
        # the one-piece step is the float arithmetic's (a rule with records carrying thetahat);
        # a record waiting for a later boundary changes nothing at this one
        if self.maths.floats and (not self.pending or self._known_before_due() > 0):
            quiet = self._quiet()
            if quiet is not None:
                if self.pending:
                    self.counters.planned_waiting += 1
                return quiet or None
        rec = self.advance()  # drops the plan: a record applied changes every planned step
        self.control()
        return rec

    def twin(self) -> "AgentCore":
        """A throwaway copy: its state deep-copied, the model shared; stepping it leaves this
        core as it was (an agent rehearses its first boundaries on one, agent/runtime.py)."""
        return AgentCore.restore(self.model, self.id, copy.deepcopy(self.state()))

    def _quiet(self):
        """The quiet step from the plan, or None (nothing changed) when none can be made.

        Returns False for a quiet step done, or the event's record (control done too). The
        step of :meth:`advance` and :meth:`control` with no record due, the same arithmetic
        (the maths object's, in :meth:`_plan`) and the same trigger without the lookups and
        checks that only a record needs.
        """
        plan = self.plan
        if not plan:
            plan = self.plan = self._plan()
            if not plan:
                return None
        self.x, self.error_norm, self.threshold, u, moved, self.memory = plan.pop()
        self.s = s = self.s + 1
        self.hist_x[s % self.H] = self.x
        if moved is not None:  # a track entered its next block at this step
            self.own = moved[0]
            self.recv.update(moved[1])
        if u is not None:
            self.u = u
            return False
        rec = self.fresh_record()
        own, recv = self.own.at(self.net, s), self.recv
        self.u = self.maths.control(self.degree, own, [(a, recv[j].ahead[s - recv[j].base - 1])
                                                       for j, a in self.weights.items()])
        return rec

    def quiet_ahead(self) -> tuple[int, bool]:
        """``(L, event)``: the next L boundaries are known now, if no record comes (planned
        now if need be), the L-th an event if ``event``; ``(0, False)`` when nothing is.

        Nothing is planned ahead with a disturbance (its draws must follow the steps taken).
        A record waiting is applied at its due boundary and drops the plan there: only the
        boundaries before it are known, none when one is late. When it is due at the next
        boundary, that one is known only if it is an own event under the built-in trigger,
        whose state and decision such a record does not change (:meth:`apply_ahead`).
        """
        if not self.maths.floats or self.sigma > 0:
            return 0, False
        before = self._known_before_due() if self.pending else PLAN_STEPS
        if before < 0 or (before == 0 and self.decide is not None):
            return 0, False
        if not self.plan:
            # no further than the waiting record's boundary (+1: a plan that ends at an event
            # says so at its last step): its application drops the plan there
            self.plan = self._plan(before + 1 if self.pending else PLAN_STEPS)
        event = bool(self.plan) and self.plan[0][3] is None
        if before == 0:
            return (1, True) if event and len(self.plan) == 1 else (0, False)
        if before < len(self.plan):
            return before, False  # a plan's only event is its last step
        return len(self.plan), event

    def _known_before_due(self) -> int:
        """The boundaries before the first at which a waiting record is due: a record stamped
        k is applied at boundary ``k + delay`` (:meth:`advance`), and one late at the next."""
        return min(r.step for r in self.pending) + self.delay - self.s - 1

    def prepare_event(self) -> Record | None:
        """The record of the next boundary, made now if it is a planned own event: the record
        that boundary will send, if nothing changes before it (else it is made there, anew).

        Made with the very same operations as at the boundary (:meth:`_event`), on the same
        values: the planned state, ``thetahat_i`` advanced to that step, the own track. A
        runtime makes it at the boundary before the event, where it is awake anyway, so that at
        the event's own deadline only the sending is left (docs/choices.md, "Events are made ahead").
        Kept only while the plan's step and ``thetahat_i`` are the ones it was made from: a
        record applied meanwhile replaces either.
        """
        plan = self.plan
        if (len(plan) != 1 or plan[0][3] is not None or self.on_event is not None
                or self.model.rebase or self.sigma > 0):
            return None
        x, t = plan[0][0], self.s + 1
        made = self._made_from(x)
        if made is not None:
            return made[3]  # made already (the driver asks at each of its turns)
        rec = Record(self.id, self.seq + 1, t, np.array(x, dtype=float), self._theta_at(t))
        self.prepared = (x, self.Y, self.Y_step, rec, self._track(rec))
        return rec

    def apply_ahead(self) -> bool:
        """The records waiting for the next boundary, applied now, when that boundary is an
        own event made ahead (:meth:`prepare_event`); whether they were.

        That boundary applies them before its trigger, and under the built-in trigger (the own
        error against a threshold of time) they change neither its state nor its decision,
        only its record's ``thetahat_i`` and the control after it. Applied now, the record is
        made again before the deadline (at the runtime's next :meth:`prepare_event`), and only
        the sending is left there; taken at the deadline, they made the sender publish 0.4 ms
        later at the median (docs/performance.md). Only records due exactly there (stamped
        ``s + 1 - delay``); those due later wait for their boundaries, and a late one leaves
        them all to the boundary.
        """
        plan, due = self.plan, self.s + 1 - self.delay
        if (self.prepared is None or self.decide is not None or self.delay < 1 or not self.pending
                or len(plan) != 1 or plan[0][3] is not None or self._known_before_due() != 0):
            return False
        before, waiting = dict(self.recv), len(self.pending)
        self._apply_due(due)
        applied = waiting - len(self.pending)
        replaced = {j: tr for j, tr in self.recv.items() if tr is not before.get(j)}
        x, err, thr, u, moved, memory = plan[0]
        if moved is not None and replaced:
            # the plan moved the old tracks on to the boundary's block: the new ones stand
            plan[0] = (x, err, thr, u, (moved[0], {**moved[1], **replaced}), memory)
        self.counters.applied_ahead += applied
        return True

    def _plan(self, limit: int = PLAN_STEPS) -> list:
        """The next quiet steps, last first: ``(x, ||e||, threshold, u, moved, memory)`` each.

        Up to :data:`PLAN_STEPS` and ``limit`` (one with a disturbance, whose draws must follow
        the steps taken; a record's due boundary with one waiting, where it drops the plan),
        ending at an event (its ``u`` None: it comes from the new record). A track
        that leaves its block moves to the next one in the plan only (``moved``: the own
        track and the received ones of that step, installed when the step is taken), so a
        plan dropped by a record leaves the core as it was. Valid while no record is applied:
        :meth:`step` drops it then. Planned at once, the arithmetic runs hot. The rule's
        memory is planned along (it is a value: a dropped plan leaves the core's as it was).
        """
        self._keep_history()  # a quiet agent plans at least every PLAN_STEPS steps
        s, own, net, m = self.s, self.own, self.net, self.maths
        if own.ahead is None:
            return []  # a state-only record is iterated step by step (Track.at)
        tracks = {j: self.recv[j] for j in self.weights}
        x, u, plan = self.x, self.u, []
        threshold, degree, scale = self.model.threshold, self.degree, self.noise_scale
        decide, memory, noisy = self.decide, self.memory, self.sigma > 0
        # plans end on a grid of PLAN_STEPS with a phase per agent: planned (and let pass)
        # at the same steps, N agents woke together to plan, a burst every PLAN_STEPS steps
        length = 1 if noisy else min((self.plan_phase - s - 1) % PLAN_STEPS + 1, limit)
        def blocks(own, tracks) -> tuple[list, int]:
            # the weights with their tracks in the weights' order (the sum's order), and the
            # last step of the blocks: looked up once per block, not per planned step
            return ([(a, tracks[j]) for j, a in self.weights.items()],
                    min([own.end, *(tr.end for tr in tracks.values())]))
        weighted, ends = blocks(own, tracks)
        for t in range(s + 1, s + 1 + length):
            moved = None
            if t > ends:
                own = own.following(net) if t > own.end else own
                tracks = {j: tr.following(net) if t > tr.end else tr for j, tr in tracks.items()}
                moved = (own, tracks)
                weighted, ends = blocks(own, tracks)
            x = m.plant(x, u, self._draw() if noisy else None, scale)
            xhat = own.ahead[t - own.base - 1]
            err, thr = m.error(xhat, x), threshold(t)
            if decide is None:
                fire = err >= thr
            else:
                fire, memory = self._decide_ahead(t, err, thr, x, xhat, tracks, memory)
            if fire:
                plan.append((x, err, thr, None, moved, memory))
                break
            u = m.control(degree, xhat, [(a, tr.ahead[t - tr.base - 1]) for a, tr in weighted])
            plan.append((x, err, thr, u, moved, memory))
        plan.reverse()
        return plan

    def _decide_ahead(self, t: int, err: float, thr: float, x, xhat, tracks: dict, memory):
        """The rule's decision at planned step t (its tracks are the plan's, moved ahead)."""
        def neighbours() -> list:
            return [(j, a, tracks[j].ahead[t - tracks[j].base - 1]) for j, a in self.weights.items()]
        b = Boundary(self.id, self.model.N, t, self.h, err, thr, x, xhat, neighbours)
        return self.decide(b, memory)

    def _boundary(self) -> Boundary:
        """What this agent knows at its boundary now, for the rule."""
        s, net, recv = self.s, self.net, self.recv

        def neighbours() -> list:
            return [(j, a, recv[j].at(net, s)) for j, a in self.weights.items()]
        return Boundary(self.id, self.model.N, s, self.h, self.error_norm, self.threshold,
                        self.x, self.xhat(), neighbours)

    def control(self) -> None:
        """Phase 5: with ``delay = 0`` first apply this boundary's records, then ``u_i``."""
        if self.delay == 0:
            self._apply_due(self.s)
        self._control()

    @property
    def theta(self) -> np.ndarray:
        """Current ``thetahat_i``."""
        return self._theta_at(self.s)

    def xhat(self) -> "np.ndarray | list":
        """Own predicted state ``xhat_i`` from the own last record (floats for a small n)."""
        return self.own.at(self.net, self.s)

    def predicted(self, j: int) -> "np.ndarray | list":
        """``xhat_j`` now, from in-neighbour j's last record (0-based j)."""
        return self.recv[j].at(self.net, self.s)

    # ---- crash and rejoin ------------------------------------------------------
    def state(self) -> dict:
        """Everything needed to resume this core (the model is rebuilt from the scenario); the
        generator as its state (a tenth of the pickle as a ``Generator``)."""
        self._sync()
        st = {k: v for k, v in vars(self).items() if k not in _REBUILT}
        st["rng"] = self.rng.bit_generator.state
        return st

    @classmethod
    def restore(cls, model: Model, agent_id: int, state: dict) -> "AgentCore":
        """A core built for ``model`` and then set to a :meth:`state` of the same agent."""
        core = cls(model, agent_id, history=state["H"])
        if state["id"] != agent_id:
            raise ValueError(f"checkpoint: expected agent {agent_id}, found agent {state['id']}")
        st = dict(state)
        core.rng.bit_generator.state = st.pop("rng")
        vars(core).update(st)
        return core

    def coast(self, steps: int) -> None:
        """``steps`` boundaries with the controller down: the plant runs open loop (u = 0),
        the predictors keep running, no record is applied or sent."""
        self.u = self.maths.vector(np.zeros(self.model.m))
        for _ in range(steps):
            self._plant_and_predictors()
        self._measure()

    def fresh_record(self) -> Record:
        """An event now (the trigger fired, or a restarted agent announces itself)."""
        self.plan = []
        self.counters.events += 1
        self.counters.event_steps.append(self.s)
        if self.on_event is not None:
            self.memory = self.on_event(self._boundary(), self.memory)
        if self.model.rebase:
            self._rebase()
        return self._event()

    # ---- internals -------------------------------------------------------------
    def _measure(self) -> None:
        self.error_norm = self.maths.error(self.xhat(), self.x)
        self.threshold = self.model.threshold(self.s)

    def _plant_and_predictors(self) -> None:
        self.plan = []  # advance() and coast(): the planned steps assumed neither
        self._keep_history()
        z = self._draw() if self.sigma > 0 else None
        self.x = x = self.maths.plant(self.x, self.u, z, self.noise_scale)
        self.s += 1
        # the predictors run lazily: records are looked up, thetahat_i advanced when read
        self.hist_x[self.s % self.H] = x

    def _draw(self) -> "np.ndarray | list":
        if not self.noise:
            self.noise = self.maths.rows(self.rng.standard_normal((NOISE_BATCH, self.n)))[::-1]
        return self.noise.pop()

    def _track(self, rec: Record) -> Track:
        j = rec.agent - 1
        X = self.net.from_record(j, rec.x, rec.theta)
        return Track.start(self.net, j, rec.step, X, phase=(self.k + j) % self.net.K)

    def _event(self) -> Record:
        # made ahead from the same step of the same plan (its x) and the same thetahat_i: the
        # same record (an event since would have dropped that plan)
        made, self.prepared = self._made_from(self.x), None
        self.seq += 1
        if made is not None:
            self.own = made[4]
            self.counters.made_ahead += 1
            return made[3]
        rec = Record(self.id, self.seq, self.s, np.array(self.x, dtype=float), self.theta)
        self.own = self._track(rec)
        return rec

    def _theta_at(self, t: int) -> np.ndarray:
        """``thetahat_i`` at step ``t >= Y_step`` (no touch after ``Y_step``)."""
        if not self.model.has_theta:
            return np.zeros(0)
        self._sync()
        return self.net.theta_of(self.k, self.net.advance(self.Y, t - self.Y_step))

    def _made_from(self, x) -> tuple | None:
        """The event made ahead, if made from the plan's step ``x`` and today's ``thetahat_i``."""
        made = self.prepared
        if made is not None:
            self._sync()  # a record applied since: Y is then another array
        if made is not None and made[0] is x and made[1] is self.Y and made[2] == self.Y_step:
            return made
        return None

    def _rebase(self) -> None:
        # thetahat_i still carries i's own noise since its in-neighbours' last records; re-base
        # it on what i predicts of them now, so the record's predicted input is right at once
        if not self.in_blocks:
            return
        n, theta = self.n, self.theta
        delta = np.zeros_like(theta)
        for j, b in self.in_blocks:
            delta[b:b + n] = np.subtract(self.x, self.predicted(j)) - theta[b:b + n]
        mean = np.mean([delta[b:b + n] for _, b in self.in_blocks], axis=0)
        for b in self.other_blocks:
            delta[b:b + n] = mean
        self.rebases[self.s] = delta
        self._replay(self.s)

    def _control(self) -> None:
        self.plan = []
        net, s, recv = self.net, self.s, self.recv
        self.u = self.maths.control(self.degree, self.own.at(net, s),
                                    [(a, recv[j].at(net, s)) for j, a in self.weights.items()])

    def _apply_due(self, due: int) -> None:
        if not self.pending:
            return
        ready = [r for r in self.pending if r.step <= due]
        if not ready:
            return
        self.pending = [r for r in self.pending if r.step > due]
        ready.sort(key=lambda r: (r.step, r.agent))
        for rec in ready:
            if self._apply(rec):
                self._owe_replay(rec.step)

    def _apply(self, rec: Record) -> bool:
        j = rec.agent - 1
        if rec.seq <= self.recv_seq.get(j, -1):
            # a newer record already set the predictor of j; a refetched older one still
            # owes thetahat_i its reset at its own stamp
            self.counters.superseded += 1
            return self._owe_reset(rec)
        self.recv[j], self.recv_seq[j] = self._track(rec), rec.seq
        self.counters.applied += 1
        if self.s > rec.step + self.delay:
            self.counters.late += 1
        if not self.model.has_theta:
            return False
        if self.s - rec.step >= self.H - 1:
            # too old for the history: the block is set now, from the prediction (kept as
            # a reset of this step, so that a later replay keeps it too)
            self.counters.stale += 1
            self.resets.setdefault(self.s, {})[j] = self.predicted(j)
            self._owe_replay(self.s)
            return False
        return self._owe_reset(rec)

    def _owe_reset(self, rec: Record) -> bool:
        if not self.model.has_theta or self.s - rec.step >= self.H - 1:
            return False
        self.resets.setdefault(rec.step, {})[rec.agent - 1] = rec.x
        return True

    def _touch(self, t: int, Y: np.ndarray) -> None:
        # a re-base is additive and precedes the resets of its step (records stamped t
        # are applied after i's own event at t)
        Ym = Y.reshape(self.model.N, self.n)
        if t in self.rebases:
            Ym[self.others] -= \
                self.rebases[t].reshape(-1, self.n)
        for j, xj in sorted(self.resets.get(t, {}).items()):
            Ym[j] = Ym[self.k] - np.subtract(self.hist_x[t % self.H], xj)

    def _owe_replay(self, start: int) -> None:
        """The replay from ``start`` owed, made at the next read of ``thetahat_i`` (docs/design.md
        section 2, "Predictor"): the touches folded in the same order give the same bits, with
        fewer products when several records wait, and not in the burst of the boundaries that
        applied them (docs/performance.md, "Late records come with bursts")."""
        owed = self.replay_owed
        self.replay_owed = start if owed is None else min(owed, start)

    def _sync(self) -> None:
        if self.replay_owed is not None:
            self._replay(self.replay_owed)

    def _keep_history(self) -> None:
        # a touch reads x at its stamp from the ring of H steps: replay before it turns
        if self.replay_owed is not None and self.s - self.replay_owed >= self.H - 2 * PLAN_STEPS:
            self._sync()

    def _replay(self, start: int) -> None:
        # the predictor is linear: re-running it from the oldest new stamp with every
        # touch in stamp order is exact whatever order the records arrived in
        owed, self.replay_owed = self.replay_owed, None
        start = start if owed is None else min(owed, start)
        if start > self.Y_step:
            t0, Y = self.Y_step, self.Y
        else:
            t0 = max(t for t in self.snaps if t <= start)
            Y = self.snaps[t0]
        steps = sorted(t for t in set(self.resets) | set(self.rebases) if t >= start)
        if start <= self.Y_step:
            steps = sorted(set(steps) | {t0} | {t for t in self.snaps if t > t0})
        for t in steps:
            Y = self.net.advance(Y, t - t0)
            self.snaps[t] = Y  # kept as it was before the touch; the touch works on a copy
            Y = Y.copy()
            self._touch(t, Y)
            t0 = t
        self.Y, self.Y_step = Y, t0
        self._forget()

    def _forget(self) -> None:
        # keep the touches a non-stale record can still reach, and Y before the oldest
        cutoff = self.s - self.H + 2
        base = max((t for t in self.snaps if t <= cutoff), default=None)
        if base is None:
            return
        for kept in (self.snaps, self.resets, self.rebases):
            for old in [t for t in kept if t < base]:
                del kept[old]
