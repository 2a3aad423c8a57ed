"""The agent core and the reference: handshake, late records, consensus, the rules."""

import copy

import numpy as np
import pytest

from protocol.core import AgentCore, Record
from protocol.handshake import upstream_distances
from protocol.matrices import block_of
from protocol.model import Model
from protocol.reference import consensus_error, run_handshake, simulate
from protocol.scenario import load
from tests.lib.runs import SCENARIOS, random_graph


def _with_graph(sc, adj, x0):
    import dataclasses

    from protocol.scenario import GraphSpec

    return dataclasses.replace(sc, graph=GraphSpec(adj), x0=x0)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_relay_handshake_exact_for_every_upstream_agent(paper, seed):
    rng = np.random.default_rng(seed)
    N = 9
    adj = random_graph(N, rng, p=0.12)
    x0 = rng.standard_normal((N, 2))
    model = Model(_with_graph(paper, adj, x0))
    thetas, msgs = run_handshake(model)
    assert msgs > 0
    for i in range(N):
        up = upstream_distances(adj, i)
        for p in range(N):
            if p == i:
                continue
            block = thetas[i][block_of(i, p) * 2:block_of(i, p) * 2 + 2]
            if p in up:
                np.testing.assert_allclose(block, x0[i] - x0[p], atol=1e-12)
            else:
                assert np.all(block == 0)


def test_neighbors_init_fills_only_in_neighbour_blocks(paper):
    model = Model(paper.replace(init="neighbors"))
    thetas, msgs = run_handshake(model)
    assert msgs == paper.N
    # agent 2 receives only from agent 1
    assert np.allclose(thetas[1][0:2], paper.x0[1] - paper.x0[0])
    assert np.all(thetas[1][2:] == 0)


def _receiver(paper, agent_id=1, **core):
    model = Model(paper)
    thetas, _ = run_handshake(model)
    cores = [AgentCore(model, i + 1, **core) for i in range(model.N)]
    recs = [c.initial_record(t) for c, t in zip(cores, thetas)]
    me = cores[agent_id - 1]
    for r in recs:
        me.receive_initial(r)
    me.begin()
    return me


def _fake(agent, seq, step, rng, theta_size):
    return Record(agent, seq, step, rng.standard_normal(2), rng.standard_normal(theta_size))


def _run(cores, steps):
    for _ in range(steps):
        for c in cores:
            c.advance()
            c.control()


@pytest.mark.parametrize("k", [1, 3, 17])
def test_late_record_leaves_predictor_where_on_time_one_would(paper, k):
    rng = np.random.default_rng(k)
    on_time = _receiver(paper)
    late = copy.deepcopy(on_time)
    tau = 40
    rec = _fake(5, 1, tau, rng, on_time.model.theta_size)
    _run([on_time, late], tau)
    on_time.receive(rec)             # used at tau + 1 (delay 1)
    _run([on_time, late], k)
    late.receive(rec)                # used at tau + 1 + k
    _run([on_time, late], 1)
    assert late.counters.late == 1 and on_time.counters.late == 0
    np.testing.assert_allclose(late.theta, on_time.theta, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(late.predicted(4), on_time.predicted(4), rtol=1e-12, atol=1e-14)


def test_records_out_of_order_replay_in_stamp_order(paper):
    rng = np.random.default_rng(7)
    me = _receiver(paper)
    size, n, tau = me.model.theta_size, 2, 30
    _run([me], tau - 1)
    before = me.theta.copy()             # thetahat(tau - 1), before any record
    _run([me], 1)
    rec_a = _fake(5, 1, tau, rng, size)  # older stamp, arrives last
    rec_b = _fake(4, 1, tau + 3, rng, size)
    _run([me], 3)
    me.receive(rec_b)
    _run([me], 6)
    me.receive(rec_a)
    _run([me], 1)
    phi = np.linalg.matrix_power
    step = me.model.theta_step(0)
    expected = step @ before
    expected[block_of(0, 4) * n:][:n] = me.hist_x[tau] - rec_a.x
    expected = phi(step, 3) @ expected
    expected[block_of(0, 3) * n:][:n] = me.hist_x[tau + 3] - rec_b.x
    expected = phi(step, me.s - tau - 3) @ expected
    np.testing.assert_allclose(me.theta, expected, rtol=1e-10, atol=1e-12)


def test_refetched_older_record_still_resets_its_stamp(paper):
    """A record lost and refetched after a newer one of the same sender: the newer one
    keeps the predictor of that sender, the older one still owes thetahat its reset."""
    rng = np.random.default_rng(3)
    both = _receiver(paper)
    size = both.model.theta_size
    older, newer = _fake(5, 1, 20, rng, size), _fake(5, 2, 25, rng, size)
    refetch, lost = copy.deepcopy(both), copy.deepcopy(both)
    _run([both, refetch, lost], 30)
    both.receive(older)
    for core in (both, refetch, lost):
        core.receive(newer)
    _run([both, refetch, lost], 1)
    refetch.receive(older)                 # arrives one step after the newer one
    _run([both, refetch, lost], 1)
    assert refetch.counters.superseded == 1 and not any(c.counters.events for c in (both, refetch))
    np.testing.assert_allclose(refetch.predicted(4), both.predicted(4), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(refetch.theta, both.theta, rtol=1e-12, atol=1e-14)
    # the older reset matters: without it thetahat differs
    assert np.abs(lost.theta - both.theta).max() > 1e-6


def test_reference_with_late_bus_still_reaches_consensus(paper):
    summary, _ = simulate(paper, latency=3)
    assert sum(summary["late_records"]) > 0
    assert summary["consensus_error_final"] < 1e-2


def test_consensus_and_no_zeno_on_paper_example(paper):
    summary, trace = simulate(paper)
    err = consensus_error(trace.x)
    assert err[-1] < 1e-3 * err[0]
    assert summary["events_total"] > 0
    for m in summary["min_inter_event"]:
        assert m is None or m >= paper.run.h - 1e-12
    # the trigger really is the rule: e never exceeds the threshold after the check resets it
    for i, steps in enumerate(trace.event_steps):
        quiet = np.setdiff1d(np.arange(1, len(trace.t)), steps)
        assert np.all(trace.error_norm[quiet, i] < trace.threshold[quiet])
        assert np.all(trace.error_norm[steps, i] >= trace.threshold[steps])


def test_disturbance_is_seeded_per_agent():
    sc = load(SCENARIOS / "disturbed.toml")
    a, _ = simulate(sc)
    b, _ = simulate(sc)
    c, _ = simulate(sc.replace(run={"seed": sc.run.seed + 1}))
    assert a == b
    assert a["consensus_error_final"] != c["consensus_error_final"]


@pytest.mark.parametrize("name", ["paper", "ring10", "unstable"])
def test_predictor_zoh_needs_no_event_and_equals_periodic_delay0(name):
    sc = load(SCENARIOS / f"{name}.toml")
    zoh, tz = simulate(sc.with_rule("predictor-zoh"))
    per, tp = simulate(sc.with_rule("periodic").replace(run={"delay": 0}))
    assert zoh["events_total"] == 0
    assert per["events_total"] == sc.N * sc.run.steps
    np.testing.assert_allclose(tz.x, tp.x, atol=1e-9, rtol=0)


def test_periodic_sends_every_step(paper):
    summary, _ = simulate(paper.with_rule("periodic"))
    assert summary["events"] == [paper.run.steps] * paper.N
    assert summary["messages"] == paper.N * (paper.run.steps + 1)


def test_zero_input_needs_no_handshake(paper):
    summary, _ = simulate(paper.with_rule("zero-input"))
    assert summary["handshake_messages"] == 0
    assert summary["consensus_error_final"] < 1e-2


# the disturbed example draws noise: the generator is checkpointed as its state
@pytest.mark.parametrize("name", ["paper", "disturbed"])
def test_restored_core_continues_exactly_and_coasts_open_loop(name):
    import pickle

    paper = load(SCENARIOS / f"{name}.toml")
    me = _receiver(paper)
    _run([me], 150)
    back = AgentCore.restore(me.model, me.id, pickle.loads(pickle.dumps(me.state())))
    _run([me, back], 100)
    np.testing.assert_array_equal(back.x, me.x)
    np.testing.assert_array_equal(back.theta, me.theta)
    np.testing.assert_array_equal(np.array(back.hist_x), np.array(me.hist_x))
    assert back.rng.standard_normal() == me.rng.standard_normal()
    assert back.counters.event_steps == me.counters.event_steps
    x, s, seq = back.x.copy(), back.s, back.seq
    back.coast(40)
    if back.sigma == 0:  # open loop, and no disturbance
        np.testing.assert_allclose(back.x, np.linalg.matrix_power(back.model.Ad, 40) @ x, rtol=1e-12)
    assert back.s == s + 40 and back.seq == seq
    rec = back.fresh_record()
    assert (rec.seq, rec.step) == (seq + 1, s + 40) and back.error_norm >= 0
    with pytest.raises(ValueError, match="expected agent 2"):
        AgentCore.restore(me.model, 2, me.state())


@pytest.mark.parametrize("name", ["paper", "ring10", "unstable", "disturbed"])
@pytest.mark.parametrize("rule", ["predictor", "predictor-zoh", "predictor-rebase",
                                  # rules of their own trigger (protocol/rules.py), planned ahead
                                  "periodic(period=7,prediction=sampled)",
                                  "examples.rules.dynamic:DynamicThreshold(prediction=predictor)",
                                  "examples.rules.relative:RelativeThreshold(prediction=predictor)"])
def test_one_piece_step_equals_advance_then_control_bit_for_bit(name, rule):
    # an agent's boundary is core.step(): its quiet step in one piece must be the very same
    # arithmetic as advance() then control(), events and arriving records included
    sc = load(SCENARIOS / f"{name}.toml").with_rule(rule)
    model = Model(sc)
    runs = []
    for one_piece in (False, True):
        cores = [AgentCore(model, i + 1) for i in range(model.N)]
        thetas, _ = run_handshake(model)
        for rec in [c.initial_record(th) for c, th in zip(cores, thetas)]:
            for i in sc.graph.out_neighbours(rec.agent - 1):
                cores[i].receive_initial(rec)
        for c in cores:
            c.begin()
        xs = []
        for _ in range(sc.run.steps):
            made = []
            for c in cores:
                if one_piece:
                    rec = c.step()
                else:
                    rec = c.advance()
                    c.control()
                if rec is not None:
                    made.append(rec)
            for rec in made:  # due at the next boundary (delay 1)
                for i in sc.graph.out_neighbours(rec.agent - 1):
                    cores[i].receive(rec)
            xs.append([[*c.x, c.error_norm, *c.u] for c in cores])
        runs.append((np.array(xs), [c.counters.event_steps for c in cores]))
    assert sc.run.delay == 1
    (x0, ev0), (x1, ev1) = runs
    if rule.partition(":")[0] in ("predictor", "examples.rules.dynamic") or name == "disturbed":
        # the exact predictors have no event else
        assert sum(map(len, ev0)) >= 20  # the event path ran
    assert ev0 == ev1
    assert np.array_equal(x0, x1)


def _quiet_receiver(paper, history: int) -> AgentCore:
    """Agent 1 of the paper that never fires (its own events would read thetahat_i)."""
    import dataclasses

    sc = dataclasses.replace(paper, trigger=dataclasses.replace(paper.trigger, c1=1e9))
    return _receiver(sc, history=history)


def _lazy_and_eager(lazy: AgentCore, eager: AgentCore, steps: int, one_piece: bool) -> None:
    """``steps`` boundaries of both; ``eager`` makes each replay at the boundary it is owed."""
    for _ in range(steps):
        for c in (lazy, eager):
            if one_piece:
                c.step()
            else:
                c.advance()
                c.control()
        eager._sync()


@pytest.mark.parametrize("one_piece", [False, True])
def test_replay_waits_for_a_read_and_equals_one_made_at_once(paper, one_piece):
    # a record applied owes the replay of thetahat_i to its next read; made then, it is the same
    # bits as made at the boundary, out-of-order and late records included
    rng = np.random.default_rng(11)
    lazy = _quiet_receiver(paper, history=1024)
    eager = copy.deepcopy(lazy)
    size = lazy.model.theta_size

    def run(steps):
        _lazy_and_eager(lazy, eager, steps, one_piece)

    run(20)
    for c in (lazy, eager):
        c.receive(_fake(5, 1, 20, np.random.default_rng(1), size))
    run(1)
    Y = lazy.Y
    assert lazy.replay_owed == 20 and eager.replay_owed is None
    run(5)
    assert lazy.Y is Y  # nothing read it: not replayed yet
    late, newer = _fake(4, 1, 22, rng, size), _fake(3, 1, 25, rng, size)
    for c in (lazy, eager):
        c.receive(newer)
    run(1)
    for c in (lazy, eager):
        c.receive(late)  # stamped before the newer one, applied after it
    run(2)
    assert lazy.replay_owed == 20 and lazy.counters.late == 1
    assert np.array_equal(lazy.theta, eager.theta) and lazy.replay_owed is None
    assert np.array_equal(lazy.Y, eager.Y) and lazy.Y_step == eager.Y_step


@pytest.mark.parametrize("one_piece", [False, True])
def test_a_replay_owed_is_made_before_its_stamp_leaves_the_history(paper, one_piece):
    # a touch reads x at its stamp from a ring of H steps: an agent that reads nothing for
    # longer replays before the ring overwrites it
    lazy = _quiet_receiver(paper, history=100)
    eager = copy.deepcopy(lazy)
    rec = _fake(5, 1, 10, np.random.default_rng(5), lazy.model.theta_size)
    _lazy_and_eager(lazy, eager, 10, one_piece)
    lazy.receive(rec)
    eager.receive(rec)
    _lazy_and_eager(lazy, eager, 290, one_piece)
    assert lazy.counters.events == 0 and lazy.counters.applied == 1
    assert np.array_equal(lazy.theta, eager.theta)
