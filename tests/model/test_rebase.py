"""The rule predictor-rebase: its trigger, its re-based records and their exact replay."""

import numpy as np
import pytest

from protocol.core import AgentCore
from protocol.matrices import block_of
from protocol.model import Model
from protocol.reference import simulate
from protocol.scenario import load
from tests.lib.runs import SCENARIOS
from tests.model.test_core import _fake, _receiver, _run

REBASE = "predictor-rebase"


@pytest.mark.parametrize("name", ["paper", "ring10", "unstable"])
def test_noiseless_no_event_after_t0_and_final_error_of_predictor_zoh(name):
    sc = load(SCENARIOS / f"{name}.toml")
    rebase, tr = simulate(sc.with_rule(REBASE))
    zoh, tz = simulate(sc.with_rule("predictor-zoh"))
    assert rebase["events_total"] == 0
    assert rebase["consensus_error_final"] == zoh["consensus_error_final"]
    np.testing.assert_array_equal(tr.x, tz.x)


def test_trigger_measures_the_input_error():
    sc = load(SCENARIOS / "disturbed.toml").with_rule(REBASE)
    model = Model(sc)
    e = np.array([0.3, -0.7])
    K = model.K
    assert model.trigger_error(e) == pytest.approx(abs((K @ e)[0]) / np.linalg.norm(K))
    # one input: the spectral norm of K is its Euclidean norm
    assert np.linalg.norm(K, 2) == pytest.approx(np.linalg.norm(K))
    # a direction in the kernel of K never triggers
    assert model.trigger_error(np.array([K[0, 1], -K[0, 0]])) == pytest.approx(0, abs=1e-15)


def _noisy_receiver(agent_id: int = 1, c0: float = 0.001):
    sc = load(SCENARIOS / "disturbed.toml").with_rule(REBASE).replace(trigger={"c0": c0, "c1": 1e-3})
    return _receiver(sc, agent_id)


def _step_until_event(me: AgentCore, limit: int = 500):
    for _ in range(limit):
        theta_before = me.model.theta_step(me.k) @ me.theta
        rec = me.advance()
        if rec is not None:
            return rec, theta_before
        me.control()
    raise AssertionError("no own event")


def test_event_rebases_in_neighbour_blocks_and_shifts_the_others_by_the_mean():
    me = _noisy_receiver()           # agent 1 receives from 4, 5, 6; not from 2, 3
    rec, before = _step_until_event(me)
    n = me.n
    blk = lambda v, p: v[block_of(me.k, p) * n:][:n]  # noqa: E731
    shifts = []
    for j in (3, 4, 5):
        np.testing.assert_allclose(blk(rec.theta, j), np.subtract(me.x, me.predicted(j)), rtol=0, atol=1e-15)
        shifts.append(blk(rec.theta, j) - blk(before, j))
    assert np.abs(shifts).max() > 0
    for p in (1, 2):
        np.testing.assert_allclose(blk(rec.theta, p) - blk(before, p), np.mean(shifts, axis=0),
                                   rtol=0, atol=1e-15)
    np.testing.assert_array_equal(rec.x, me.x)


def _from_scratch(me: AgentCore, theta0: np.ndarray) -> np.ndarray:
    """thetahat_i from t = 0 with every re-base and every reset in step order."""
    theta, n = theta0.copy(), me.n
    for t in range(1, me.s + 1):
        theta = me.model.theta_step(me.k) @ theta
        theta = theta + me.rebases.get(t, 0)
        for j, xj in sorted(me.resets.get(t, {}).items()):
            b = block_of(me.k, j) * n
            theta[b:b + n] = me.hist_x[t] - xj
    return theta


@pytest.mark.parametrize("lateness", [5, 60])
def test_late_record_replayed_exactly_with_rebases_in_between(lateness):
    rng = np.random.default_rng(lateness)
    me = _noisy_receiver()
    theta0 = me.theta.copy()
    tau = 40
    _run([me], tau)
    rec = _fake(5, 1, tau, rng, me.model.theta_size)
    _run([me], lateness)
    assert any(t > tau for t in me.rebases), "no re-base between the stamp and the arrival"
    me.receive(rec)
    _run([me], 1)
    assert me.counters.late == 1 and me.counters.applied == 1
    assert me.s - tau < me.H
    np.testing.assert_allclose(me.theta, _from_scratch(me, theta0), rtol=1e-12, atol=1e-13)
    # the re-bases are really in it: dropped, the replay lands elsewhere
    kept = dict(me.rebases)
    me.rebases.clear()
    assert np.abs(_from_scratch(me, theta0) - me.theta).max() > 1e-6
    me.rebases.update(kept)


def test_check_says_the_rebase_is_outside_theorem_1():
    from protocol.design import check, format_report

    sc = load(SCENARIOS / "paper.toml")
    assert "outside Theorem 1" in format_report(sc.with_rule(REBASE), check(sc.with_rule(REBASE)))
    assert "outside Theorem 1" not in format_report(sc, check(sc))


def test_trigger_with_several_inputs_uses_the_spectral_norm():
    import dataclasses

    sc = load(SCENARIOS / "paper.toml").with_rule(REBASE)
    K = np.array([[-2.0, -1.0], [0.5, -3.0]])
    sc = dataclasses.replace(sc, system=dataclasses.replace(sc.system, B=np.eye(2), K=K))
    model = Model(sc)
    _, svals, vt = np.linalg.svd(K)
    # the direction K amplifies most is measured at its full length, the other one shrunk
    assert model.trigger_error(vt[0]) == pytest.approx(1.0)
    assert model.trigger_error(vt[1]) == pytest.approx(svals[1] / svals[0])
    rng = np.random.default_rng(0)
    for e in rng.standard_normal((50, 2)):
        assert model.trigger_error(e) <= np.linalg.norm(e) * (1 + 1e-12)
