"""The maths itself: Lemma 3, Pi, (8), the closed form of M_i, the gain design."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm, solve_continuous_are

from protocol.design import design_gain, stabilizable, spanning_tree_roots
from protocol.matrices import (closed_loop_eigs, m_matrix, nonzero_laplacian_eigs, omega, others,
                               pi_matrix, selector, zoh)
from tests.lib.runs import random_graph


def _same_spectrum(a: np.ndarray, b: np.ndarray, tol: float = 1e-7) -> None:
    a, b = np.sort_complex(np.round(a, 9)), np.sort_complex(np.round(b, 9))
    assert a.shape == b.shape
    # match greedily: defective eigenvalues are only accurate to sqrt(eps)
    left = list(b)
    for z in a:
        k = int(np.argmin([abs(z - w) for w in left]))
        assert abs(z - left[k]) < tol * max(1.0, abs(z)), (z, left[k])
        left.pop(k)


def _system(rng):
    A = np.array([[0.0, 1.0], [-1.0, 0.0]])
    B = np.array([[1.0], [1.0]])
    adj = random_graph(7, rng)
    K, _ = design_gain(A, B, adj)
    return A, B @ K, adj


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lemma3_omega_eigs_are_closed_loop_eigs(seed):
    A, BK, adj = _system(np.random.default_rng(seed))
    expected = np.concatenate(closed_loop_eigs(A, BK, nonzero_laplacian_eigs(adj)))
    for i in range(adj.shape[0]):
        _same_spectrum(np.linalg.eigvals(omega(A, BK, adj, i)), expected)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pi_eigs_are_closed_loop_eigs(seed):
    A, BK, adj = _system(np.random.default_rng(seed))
    expected = np.concatenate(closed_loop_eigs(A, BK, nonzero_laplacian_eigs(adj)))
    _same_spectrum(np.linalg.eigvals(pi_matrix(A, BK, adj)), expected)


def test_theta_dynamics_under_protocol_2():
    rng = np.random.default_rng(5)
    A, BK, adj = _system(rng)
    N, n = adj.shape[0], 2
    lap = np.diag(adj.sum(1)) - adj
    F = np.kron(np.eye(N), A) + np.kron(lap, BK)  # x' = F x under (2)
    for i in range(N):
        D = np.zeros(((N - 1) * n, N * n))  # theta_i = D x
        for b, p in enumerate(others(N, i)):
            D[b * n:(b + 1) * n, i * n:(i + 1) * n] = np.eye(n)
            D[b * n:(b + 1) * n, p * n:(p + 1) * n] = -np.eye(n)
        x = rng.standard_normal(N * n)
        np.testing.assert_allclose(D @ F @ x, omega(A, BK, adj, i) @ D @ x, atol=1e-12)


def test_m_closed_form_equals_integration_of_3_10_11():
    rng = np.random.default_rng(9)
    A, BK, adj = _system(rng)
    N, n = adj.shape[0], 2
    j = 3
    om = omega(A, BK, adj, j)
    sel = selector(adj, j, n)

    def rhs(_t, z):
        xhat, th = z[:n], z[n:]
        return np.concatenate([A @ xhat + BK @ sel @ th, om @ th])  # (3) with (11), then (9)

    zeta = rng.standard_normal(N * n)
    sol = solve_ivp(rhs, (0, 2.5), zeta, rtol=1e-12, atol=1e-12, method="DOP853")
    np.testing.assert_allclose(expm(m_matrix(A, BK, adj, j) * 2.5) @ zeta, sol.y[:, -1],
                               rtol=1e-8, atol=1e-9)


def test_zoh_pair_is_exact_for_constant_input():
    A = np.array([[0.0, 1.0], [2.0, -1.0]])
    B = np.array([[0.0], [1.0]])
    Ad, Bd = zoh(A, B, 0.1)
    sol = solve_ivp(lambda t, x: A @ x + B[:, 0] * 0.7, (0, 0.1), [0.3, -0.2], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Ad @ [0.3, -0.2] + Bd[:, 0] * 0.7, sol.y[:, -1], atol=1e-10)


def test_gain_design_satisfies_theorem1_and_riccati():
    rng = np.random.default_rng(11)
    A = np.array([[0.0, 1.0], [2.0, -1.0]])
    B = np.array([[0.0], [1.0]])
    adj = random_graph(6, rng)
    K, c = design_gain(A, B, adj)
    assert c > 1 / np.min(nonzero_laplacian_eigs(adj).real)
    for ev in closed_loop_eigs(A, B @ K, nonzero_laplacian_eigs(adj)):
        assert np.max(ev.real) < 0
    P = solve_continuous_are(A, B, np.eye(2), np.eye(1))
    np.testing.assert_allclose(K, -c * B.T @ P)
    residual = A.T @ P + P @ A - P @ B @ B.T @ P + np.eye(2)
    assert np.abs(residual).max() < 1e-9


def test_stabilizable_and_spanning_tree_detect_failures():
    A = np.array([[1.0, 0.0], [0.0, -1.0]])
    assert not stabilizable(A, np.array([[0.0], [1.0]]))
    assert stabilizable(A, np.array([[1.0], [0.0]]))
    two_islands = np.array([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1], [0, 0, 1, 0]], float)
    assert spanning_tree_roots(two_islands) == []
    chain = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    assert spanning_tree_roots(chain) == [0]


def test_settle_time_is_the_last_crossing_of_the_level():
    from protocol.reference import settle_time

    err = np.array([1.0, 0.5, 0.001, 0.2, 0.005, 0.001])
    assert settle_time(err, 0.1, 0.01) == pytest.approx(0.4)
    assert settle_time(err[:4], 0.1, 0.01) is None
    assert settle_time(err[4:], 0.1, 0.01) == 0.0


def _network_model(rule: str, seed: int = 13):
    import dataclasses

    from protocol.model import Model
    from protocol.scenario import GraphSpec, load
    from tests.lib.runs import SCENARIOS

    rng = np.random.default_rng(seed)
    sc = load(SCENARIOS / "paper.toml").with_rule(rule)
    adj = random_graph(7, rng)
    sc = dataclasses.replace(sc, graph=GraphSpec(adj), x0=rng.standard_normal((7, 2)))
    return Model(sc), rng


@pytest.mark.parametrize("rule", ["predictor", "predictor-zoh"])
def test_one_network_map_is_every_record_map_and_predictor_map(rule):
    """expm(M_j h) zeta_j and expm(Omega_j h) theta_j are F X_j in agent j's coordinates."""
    model, rng = _network_model(rule)
    net, N, n = model.net, model.N, model.n
    for j in range(N):
        x, theta = rng.standard_normal(n), rng.standard_normal((N - 1) * n)
        X1 = net.F @ net.from_record(j, x, theta)
        zeta1 = model.record_step(j) @ np.concatenate([x, theta])
        assert np.abs(zeta1[:n] - X1[net.slot(j)]).max() < 1e-14
        assert np.abs(zeta1[n:] - net.theta_of(j, X1)).max() < 1e-14
        # thetahat_j alone: the lower-right block of the record map, whatever x_j is
        assert np.abs(model.theta_step(j) - model.record_step(j)[n:, n:]).max() < 1e-14
        X1_other = net.F @ net.from_record(j, rng.standard_normal(n), theta)
        assert np.abs(model.theta_step(j) @ theta - net.theta_of(j, X1_other)).max() < 1e-13


@pytest.mark.parametrize("rule", ["predictor", "predictor-rebase"])
def test_look_ahead_rows_and_powers_predict_the_network_vector(rule):
    from protocol.network import Track

    model, rng = _network_model(rule)
    net = model.net
    X = rng.standard_normal(net.size)
    # every block of the rows, up to the reach: E_j F^d X for d = 1 .. R
    assert net.R % net.K == 0 and net.R > net.K
    ahead = np.concatenate([np.asarray(net.ahead(2, X, d)) for d in range(0, net.R, net.K)])
    Xk = X
    for k in range(net.R):
        Xk = net.F @ Xk
        assert np.abs(ahead[k] - Xk[net.slot(2)]).max() < 1e-13 * max(1.0, np.abs(Xk).max())
    np.testing.assert_allclose(net.advance(X, 37), np.linalg.matrix_power(net.F, 37) @ X,
                               rtol=1e-12, atol=1e-13)
    # a record's predictions do not depend on when it is read: stepwise or in one jump
    # ... and past the reach, where X is moved once
    far = 2 * net.R + 3
    for phase in (0, 3, net.K - 1):
        step_by_step, jump = Track.start(net, 2, 5, X, phase), Track.start(net, 2, 5, X, phase)
        seen = [np.copy(step_by_step.at(net, s)) for s in range(5, 5 + far + 1)]
        np.testing.assert_array_equal(jump.at(net, 5 + far), seen[-1])
        strides = Track.start(net, 2, 5, X, phase)
        for s in range(5, 5 + far + 1, 97):
            np.testing.assert_array_equal(strides.at(net, s), seen[s - 5])
        for d in (net.K + 1, net.R, net.R + 1, far):
            np.testing.assert_allclose(seen[d], net.advance(X, d)[net.slot(2)],
                                       rtol=1e-12, atol=1e-13)
        # its blocks end at the steps of its phase, and X is moved only past the reach
        assert (step_by_step.base - phase) % net.K == 0
        assert step_by_step.origin > 5 and step_by_step.origin == jump.origin
        np.testing.assert_array_equal(step_by_step.X, jump.X)
        # a block's first step read again once X is behind it (the last row of the block before)
        later = Track.start(net, 2, 5, X, phase)
        later.at(net, 5 + far)
        later.at(net, later.end + 1)
        assert later.base > later.origin
        np.testing.assert_allclose(later.at(net, later.base),
                                   net.advance(X, later.base - 5)[net.slot(2)], rtol=1e-12, atol=1e-13)


def test_a_move_planned_twice_is_made_once_and_is_the_move_in_place():
    """A plan dropped by a record is planned again over the same block boundaries: the track
    of the next block is the one made the first time, equal to the move ``at`` makes in place;
    once the track has moved in place, the next move is made anew; the cached move is no part
    of a pickled track (a checkpoint)."""
    import pickle

    from protocol.network import Track

    model, rng = _network_model("predictor")
    net = model.net
    X = rng.standard_normal(net.size)
    tr = Track.start(net, 2, 5, X, phase=3)
    first = tr.following(net)
    assert tr.following(net) is first
    in_place = Track.start(net, 2, 5, X, phase=3)
    in_place.at(net, tr.end + 1)
    assert (first.base, first.end) == (in_place.base, in_place.end)
    np.testing.assert_array_equal(first.X, in_place.X)
    np.testing.assert_array_equal(np.asarray(first.ahead), np.asarray(in_place.ahead))
    tr.at(net, tr.end + 1)  # moved in place: its next block is the one after
    second = tr.following(net)
    assert second is not first and second.base == first.base + net.K
    copy = pickle.loads(pickle.dumps(tr))
    assert copy._next is None and (copy.base, copy.end) == (tr.base, tr.end)
    np.testing.assert_array_equal(copy.X, tr.X)
