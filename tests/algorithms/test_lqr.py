"""Tests of aurora_flow.algorithms.lqr against python-control, closed forms and simulation."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sps

from aurora_flow.algorithms.lqr import (
    dlqr,
    integral_augment,
    internal_model,
    internal_model_augment,
    is_stabilizable,
    lyapunov_matrix,
    state_variance_weights,
    state_weight_from_snapshots,
    tracking_feedforward,
)


def _random_system(rng, n, m, p, rho=1.05):
    A = rng.standard_normal((n, n))
    A *= rho / max(abs(np.linalg.eigvals(A)))  # slightly unstable: LQR must stabilize
    return A, rng.standard_normal((n, m)), rng.standard_normal((p, n))


def test_dlqr_matches_python_control_with_cross_term():
    control = pytest.importorskip("control")
    rng = np.random.default_rng(1)
    A, B, _ = _random_system(rng, 6, 2, 1)
    M = rng.standard_normal((6, 6))
    Q = M @ M.T + np.eye(6)
    R = np.diag([0.5, 2.0])
    N = 0.1 * rng.standard_normal((6, 2))
    gain = dlqr(A, B, Q, R, N)
    K_ref, P_ref, E_ref = control.dlqr(A, B, Q, R, N)
    np.testing.assert_allclose(gain.K, K_ref, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(gain.P, P_ref, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(
        np.sort_complex(gain.closed_loop_eigenvalues), np.sort_complex(E_ref), atol=1e-9
    )
    assert max(abs(gain.closed_loop_eigenvalues)) < 1.0
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(A - B @ gain.K)),
        np.sort_complex(gain.closed_loop_eigenvalues),
        atol=1e-10,
    )


def test_dlqr_scalar_closed_form():
    a, b, q, r = 1.2, 0.5, 2.0, 0.3
    # DARE for scalars: b² p² + (r − a² r − q b²) p − q r = 0, positive root.
    c1 = r - a**2 * r - q * b**2
    p = (-c1 + np.sqrt(c1**2 + 4 * b**2 * q * r)) / (2 * b**2)
    k = a * b * p / (r + b**2 * p)
    gain = dlqr([[a]], [[b]], [[q]], [[r]])
    assert gain.P[0, 0] == pytest.approx(p, rel=1e-12)
    assert gain.K[0, 0] == pytest.approx(k, rel=1e-12)
    assert abs(a - b * k) < 1.0


def test_dlqr_unstabilizable_raises_clearly():
    A = np.diag([1.5, 0.5])
    B = np.array([[0.0], [1.0]])  # the unstable mode is not actuated
    assert not is_stabilizable(A, B)
    with pytest.raises(ValueError, match="not stabilizable"):
        dlqr(A, B, np.eye(2), np.eye(1))
    # uncontrollable but stable mode: still stabilizable
    assert is_stabilizable(np.diag([0.9, 1.5]), np.array([[0.0], [1.0]]))


def test_dlqr_unit_circle_mode_invisible_to_Q_raises():
    # A mode on the unit circle that Q does not see has no stabilizing DARE solution;
    # an unstable one (|λ| > 1) still does (the scalar DARE gives p = a² − 1 > 0).
    B = np.eye(2)
    Q = np.diag([0.0, 1.0])
    with pytest.raises(ValueError, match="stabilizing"):
        dlqr(np.diag([1.0, 0.5]), B, Q, np.eye(2))
    gain = dlqr(np.diag([1.5, 0.5]), B, Q, np.eye(2))
    assert gain.P[0, 0] == pytest.approx(1.5**2 - 1.0)
    assert max(abs(gain.closed_loop_eigenvalues)) < 1.0


def _simulate_tracking(A, B, C, K, Nx, Nu, y_ref, steps=400, d=None):
    x = np.zeros(A.shape[0])
    for _ in range(steps):
        u = Nu @ y_ref - K @ (x - Nx @ y_ref)
        x = A @ x + B @ (u + (0 if d is None else d))
    return C @ x


def test_tracking_feedforward_zero_steady_state_error_square():
    rng = np.random.default_rng(2)
    A, B, C = _random_system(rng, 5, 2, 2, rho=0.9)
    K = dlqr(A, B, np.eye(5), np.eye(2)).K
    Nx, Nu = tracking_feedforward(A, B, C)
    assert Nx.shape == (5, 2) and Nu.shape == (2, 2)
    y_ref = np.array([1.0, -2.0])
    np.testing.assert_allclose(_simulate_tracking(A, B, C, K, Nx, Nu, y_ref), y_ref, atol=1e-9)


def test_tracking_feedforward_nonsquare_cases():
    rng = np.random.default_rng(3)
    # m > p: exact and minimum-norm
    A, B, C = _random_system(rng, 4, 3, 1, rho=0.8)
    Nx, Nu = tracking_feedforward(A, B, C)
    M = np.block([[A - np.eye(4), B], [C, np.zeros((1, 3))]])
    rhs = np.vstack([np.zeros((4, 1)), np.eye(1)])
    np.testing.assert_allclose(M @ np.vstack([Nx, Nu]), rhs, atol=1e-12)
    np.testing.assert_allclose(np.vstack([Nx, Nu]), np.linalg.pinv(M) @ rhs, atol=1e-10)
    # m < p: least squares (the pseudo-inverse solution), exact tracking impossible
    A, B, C = _random_system(rng, 4, 1, 2, rho=0.8)
    Nx, Nu = tracking_feedforward(A, B, C)
    M = np.block([[A - np.eye(4), B], [C, np.zeros((2, 1))]])
    rhs = np.vstack([np.zeros((4, 2)), np.eye(2)])
    np.testing.assert_allclose(np.vstack([Nx, Nu]), np.linalg.pinv(M) @ rhs, atol=1e-10)
    assert np.linalg.norm(M @ np.vstack([Nx, Nu]) - rhs) > 1e-3


def test_integral_action_rejects_constant_input_disturbance():
    rng = np.random.default_rng(4)
    n, m, p, Ts = 4, 2, 2, 0.1
    A, B, C = _random_system(rng, n, m, p, rho=0.95)
    Aa, Ba = integral_augment(A, B, C, Ts)
    assert Aa.shape == (n + p, n + p) and Ba.shape == (n + p, m)
    Ka = dlqr(Aa, Ba, np.eye(n + p), 0.1 * np.eye(m)).K
    Kx, Kz = Ka[:, :n], Ka[:, n:]
    d = np.array([0.5, -0.3])
    y_ref = np.array([1.0, 0.5])
    x, z = np.zeros(n), np.zeros(p)
    for _ in range(3000):
        u = -Kx @ x - Kz @ z
        z = z + Ts * (y_ref - C @ x)
        x = A @ x + B @ (u + d)
    np.testing.assert_allclose(C @ x, y_ref, atol=1e-8)
    # without the integrator the same disturbance leaves an offset (the test can fail)
    K = dlqr(A, B, np.eye(n), 0.1 * np.eye(m)).K
    Nx, Nu = tracking_feedforward(A, B, C)
    y_ff = _simulate_tracking(A, B, C, K, Nx, Nu, y_ref, steps=3000, d=d)
    assert np.linalg.norm(y_ff - y_ref) > 1e-2


def test_state_weight_equals_dense_formula():
    rng = np.random.default_rng(5)
    N, K, r = 30, 50, 4
    X = rng.standard_normal((N, K)) * rng.uniform(0.1, 10, size=(N, 1))
    Phi, _ = np.linalg.qr(rng.standard_normal((N, r)))
    Qr = state_weight_from_snapshots(X, Phi)
    dense = Phi.T @ np.diag(1.0 / X.var(axis=1)) @ Phi
    np.testing.assert_allclose(Qr, dense, rtol=1e-12)
    np.testing.assert_allclose(Qr, Qr.T)
    # sparse snapshots give the same weights
    np.testing.assert_allclose(
        state_weight_from_snapshots(sps.csr_matrix(X), Phi), dense, rtol=1e-10
    )
    # basis None: Qx itself, sparse diagonal
    Qx = state_weight_from_snapshots(X, None)
    assert sps.issparse(Qx)
    np.testing.assert_allclose(Qx.toarray(), np.diag(1.0 / X.var(axis=1)), rtol=1e-12)


def test_state_weight_zero_variance_floor():
    X = np.vstack([np.ones(10), np.arange(10.0), 2 * np.arange(10.0)])
    var = X.var(axis=1)
    q = state_variance_weights(X, eps=1e-3)
    assert q[0] == pytest.approx(1.0 / (1e-3 * var.mean()))
    np.testing.assert_allclose(q[1:], 1.0 / var[1:])
    with pytest.raises(ValueError, match="zero variance"):
        state_variance_weights(np.ones((3, 5)))


def test_lyapunov_matrix_solves_equation():
    rng = np.random.default_rng(6)
    A = rng.standard_normal((5, 5))
    A *= 0.9 / max(abs(np.linalg.eigvals(A)))
    P = lyapunov_matrix(A)
    np.testing.assert_allclose(A.T @ P @ A - P, -np.eye(5), atol=1e-9)
    assert np.linalg.eigvalsh(P).min() > 0
    # series P = Σ (Aᵀ)^k A^k
    S, Ak = np.zeros((5, 5)), np.eye(5)
    for _ in range(2000):
        S += Ak.T @ Ak
        Ak = A @ Ak
    np.testing.assert_allclose(P, S, rtol=1e-8)
    with pytest.raises(ValueError, match="not Schur stable"):
        lyapunov_matrix(np.diag([1.1, 0.5]))


def test_internal_model_integrator_matches_integral_augment():
    rng = np.random.default_rng(5)
    A, B, C = _random_system(rng, 4, 2, 3)
    Aw, Bw = internal_model(3, 0.1, integral=True, omega=None)
    for got, ref in zip(internal_model_augment(A, B, C, Aw, Bw), integral_augment(A, B, C, 0.1)):
        np.testing.assert_allclose(got, ref)
    Aw, Bw = internal_model(3, 0.1, integral=True, omega=2.0)
    assert Aw.shape == (9, 9) and Bw.shape == (9, 3)
    lam = np.linalg.eigvals(Aw[3:, 3:])
    np.testing.assert_allclose(np.abs(lam), 1.0)
    np.testing.assert_allclose(np.sort(np.angle(lam)), np.repeat([-0.2, 0.2], 3), atol=1e-12)


def test_resonator_tracks_sine_under_model_error():
    """LQR on plant + resonator tracks y_ref = sin(ωt) with zero steady-state error on a
    perturbed plant; feedback without the resonator keeps an error (the test can fail)."""
    rng = np.random.default_rng(6)
    n, m, p, Ts, omega = 4, 2, 2, 0.1, 0.7
    A, B, C = _random_system(rng, n, m, p, rho=0.95)
    Aw, Bw = internal_model(p, Ts, integral=False, omega=omega)
    Aa, Ba = internal_model_augment(A, B, C, Aw, Bw)
    Ka = dlqr(Aa, Ba, np.eye(n + 2 * p), 0.1 * np.eye(m)).K
    Kx, Kz = Ka[:, :n], Ka[:, n:]
    amp = np.array([1.0, -0.5])
    Ap = 1.1 * A  # model error: the loop is designed on A, runs on 1.1 A
    assert max(abs(np.linalg.eigvals(np.block([[Ap - B @ Kx, -B @ Kz], [-Bw @ C, Aw]])))) < 1.0
    x, z, err = np.zeros(n), np.zeros(2 * p), []
    x0 = np.zeros(n)
    K0 = dlqr(A, B, np.eye(n), 0.1 * np.eye(m)).K
    err0 = []
    for k in range(6000):
        y_ref = amp * np.sin(omega * Ts * k)
        e = y_ref - C @ x
        u = -Kx @ x - Kz @ z
        z = Aw @ z + Bw @ e
        x = Ap @ x + B @ u
        err0.append(y_ref - C @ x0)
        x0 = Ap @ x0 - B @ (K0 @ x0)
        err.append(e)
    assert np.max(np.abs(np.array(err[-500:]))) < 1e-6
    assert np.max(np.abs(np.array(err0[-500:]))) > 0.1


def test_equilibrium_targets_are_equilibria_that_meet_the_weighted_outputs():
    from aurora_flow.algorithms.lqr import equilibrium_targets

    rng = np.random.default_rng(7)
    A = 0.5 * rng.standard_normal((5, 5)) / np.sqrt(5)
    B, C = rng.standard_normal((5, 2)), rng.standard_normal((4, 5))
    weight = np.array([1.0, 1.0, 0.0, 0.0])  # two outputs to meet, two free
    Nx, Nu = equilibrium_targets(A, B, C, weight)
    y = rng.standard_normal(4)
    x, u = Nx @ y, Nu @ y
    assert np.allclose(A @ x + B @ u, x)  # an equilibrium
    assert np.allclose((C @ x)[:2], y[:2])  # two inputs meet the two weighted outputs exactly
    assert not np.allclose((C @ x)[2:], y[2:])


def test_without_frozen_modes_is_the_exact_quotient_by_the_slow_modes():
    from aurora_flow.algorithms.lqr import without_frozen_modes

    Ts = 1e-3
    rng = np.random.default_rng(8)
    rates = np.array([0.0, -1e-6, -2.0, -5.0, 3.0])  # an integrator, a frozen decay, two decays, a growth
    T = np.linalg.qr(rng.standard_normal((5, 5)))[0]
    A = T @ np.diag(np.exp(rates * Ts)) @ T.T
    Z = without_frozen_modes(A, Ts, rate=1e-3)
    assert Z.shape == (5, 3) and np.allclose(Z.T @ Z, np.eye(3))
    A_z = Z.T @ A @ Z
    assert np.allclose(sorted(np.log(np.linalg.eigvals(A_z).real) / Ts), [-5.0, -2.0, 3.0])
    assert np.allclose(Z.T @ A, A_z @ Z.T)  # z = Zᵀx obeys z⁺ = A_z z exactly


def test_input_cost_share_is_the_input_terms_share_of_the_stage_cost():
    A, B, Q = np.array([[0.9, 0.2], [0.0, 0.95]]), np.array([[0.0], [1.0]]), np.diag([1.0, 3.0])
    for rho in (1e-8, 1.0, 1e4):
        gain = dlqr(A, B, Q, np.array([[rho]]))
        input_term = rho * float((gain.K @ gain.K.T)[0, 0])
        assert gain.input_cost_share == pytest.approx(input_term / (4.0 + input_term), rel=1e-12)
    cheap, dear = dlqr(A, B, Q, np.array([[1e-8]])), dlqr(A, B, Q, np.array([[1e4]]))
    assert cheap.input_cost_share < 1e-3 < dear.input_cost_share  # cheap control: the weight is inactive
