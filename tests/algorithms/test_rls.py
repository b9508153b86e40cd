"""RLS for [Ad Bd]: convergence, drift tracking, batch equivalence, Kronecker equivalence, SPD."""

from __future__ import annotations

import numpy as np
import pytest

from aurora_flow.algorithms.rls import RLSOperatorEstimator, RLSParameterEstimator, kronecker_rls_step


def _stable_system(r: int, m: int, rho: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((r, r))
    A *= rho / np.max(np.abs(np.linalg.eigvals(A)))
    return A, rng.standard_normal((r, m))


def _data(A, B, K, noise, seed, drift=None):
    """Trajectory r_0..r_K under Gaussian input u_k, process noise; drift(k) adds to A."""
    rng = np.random.default_rng(seed)
    r, m = B.shape
    R = np.zeros((K + 1, r))
    U = rng.standard_normal((K, m))
    for k in range(K):
        Ak = A if drift is None else A + drift(k)
        R[k + 1] = Ak @ R[k] + B @ U[k] + noise * rng.standard_normal(r)
    return R, U


def test_converges_to_true_operators_from_noisy_data() -> None:
    A, B = _stable_system(6, 3, 0.9, seed=0)
    R, U = _data(A, B, 3000, noise=1e-2, seed=1)
    est = RLSOperatorEstimator(np.zeros((6, 6)), np.zeros((6, 3)), forgetting=0.999)
    for k in range(3000):
        est.update(R[k], U[k], R[k + 1])
    err_A = np.linalg.norm(est.Ad - A) / np.linalg.norm(A)
    err_B = np.linalg.norm(est.Bd - B) / np.linalg.norm(B)
    assert err_A < 2e-3 and err_B < 2e-3, (err_A, err_B)
    assert est.n_updates == 3000 and est.n_resets == 0
    # the wrong initial guess is forgotten: a start at 2A ends at the same place
    est2 = RLSOperatorEstimator(2 * A, -B, forgetting=0.999)
    for k in range(3000):
        est2.update(R[k], U[k], R[k + 1])
    assert np.linalg.norm(est2.Ad - est.Ad) < 1e-3


def test_tracks_a_ramp_in_Ad_with_forgetting() -> None:
    A, B = _stable_system(4, 2, 0.8, seed=2)
    dA = 0.15 * np.random.default_rng(3).standard_normal((4, 4)) / 2000
    K = 2000
    R, U = _data(A, B, K, noise=1e-3, seed=4, drift=lambda k: k * dA)
    A_end = A + (K - 1) * dA
    errors = {}
    for lam in (0.97, 1.0):
        est = RLSOperatorEstimator(A, B, forgetting=lam)
        for k in range(K):
            est.update(R[k], U[k], R[k + 1])
        errors[lam] = np.linalg.norm(est.Ad - A_end) / np.linalg.norm(A_end - A)
    # with forgetting the estimate follows the drift (lag ≈ 1/(1−λ) steps ≈ 2 % of the ramp);
    # without it the estimate is the average over the whole ramp (≈ half way)
    assert errors[0.97] < 0.05, errors
    assert errors[1.0] > 0.3, errors


def test_equals_batch_weighted_least_squares() -> None:
    rng = np.random.default_rng(5)
    r, m, K, lam = 3, 1, 30, 0.95
    Z = rng.standard_normal((K, r + m))
    Y = rng.standard_normal((K, r))
    w = lam ** np.arange(K - 1, -1, -1)  # weight λ^{K−1−i} of sample i
    Theta_wls = np.linalg.lstsq(np.sqrt(w)[:, None] * Z, np.sqrt(w)[:, None] * Y, rcond=None)[0].T

    # p0 = 1e8: prior bias ~ λ^K/p0 ≈ 2e-9, rounding ~ eps·p0 ≈ 1e-8 · O(1e-1); both below 1e-8
    est = RLSOperatorEstimator(np.zeros((r, r)), np.zeros((r, m)), forgetting=lam, p0=1e8, p_max=np.inf)
    for k in range(K):
        est.update(Z[k, :r], Z[k, r:], Y[k])
    np.testing.assert_allclose(np.hstack([est.Ad, est.Bd]), Theta_wls, atol=1e-8)

    # exact for any p0: regularized WLS with prior Θ₀ and weight λ^K/p0
    p0 = 0.5
    Theta0 = rng.standard_normal((r, r + m))
    est = RLSOperatorEstimator(Theta0[:, :r], Theta0[:, r:], forgetting=lam, p0=p0)
    for k in range(K):
        est.update(Z[k, :r], Z[k, r:], Y[k])
    reg = lam**K / p0
    info = reg * np.eye(r + m) + (Z * w[:, None]).T @ Z
    Theta_reg = np.linalg.solve(info, reg * Theta0.T + (Z * w[:, None]).T @ Y).T
    np.testing.assert_allclose(np.hstack([est.Ad, est.Bd]), Theta_reg, atol=1e-12)
    np.testing.assert_allclose(est.covariance, np.linalg.inv(info), rtol=1e-9)


def test_shared_covariance_equals_literal_kronecker_form() -> None:
    """Paper Eq. (RLS) with ψ = zᵀ⊗I and an (r(r+m))² covariance gives the same estimates."""
    A, B = _stable_system(3, 2, 0.9, seed=6)
    R, U = _data(A, B, 60, noise=1e-2, seed=7)
    r, m, lam, p0 = 3, 2, 0.99, 1e2
    n = r + m
    A0, B0 = 0.5 * A, np.zeros((r, m))
    est = RLSOperatorEstimator(A0, B0, forgetting=lam, p0=p0)
    theta = np.hstack([A0, B0]).reshape(-1, order="F")  # vec, column-major
    P_full = p0 * np.eye(r * n)
    for k in range(60):
        est.update(R[k], U[k], R[k + 1])
        theta, P_full = kronecker_rls_step(theta, P_full, R[k], U[k], R[k + 1], lam)
        np.testing.assert_allclose(np.hstack([est.Ad, est.Bd]), theta.reshape(r, n, order="F"), atol=1e-10)
    np.testing.assert_allclose(P_full, np.kron(est.covariance, np.eye(r)), atol=1e-10)


@pytest.mark.parametrize("excitation", ["none", "rank_one"])
def test_covariance_stays_spd_and_bounded_under_poor_excitation(excitation: str) -> None:
    A, B = _stable_system(5, 2, 0.9, seed=8)
    p_max = 1e6
    est = RLSOperatorEstimator(A, B, forgetting=0.99, p0=1e2, p_max=p_max)
    rng = np.random.default_rng(9)
    x = rng.standard_normal(5)
    direction = rng.standard_normal(7)
    max_trace = 0.0
    for k in range(10_000):
        if excitation == "none":  # the state decays to 0 and the input is 0: z → 0
            u = np.zeros(2)
            x_next = A @ x
            rk = x
        else:  # z always along one fixed direction
            z = direction * (1.0 + 0.1 * np.sin(0.01 * k))
            rk, u = z[:5], z[5:]
            x_next = A @ rk + B @ u + 1e-3 * rng.standard_normal(5)
        est.update(rk, u, x_next)
        x = x_next
        P = est.covariance
        max_trace = max(max_trace, np.trace(P))
        if k % 250 == 0 or k == 9_999:
            assert np.array_equal(P, P.T)
            assert np.min(np.linalg.eigvalsh(P)) > 0
    assert max_trace <= p_max * (1 + 1e-12)
    assert max_trace > 0.5 * p_max  # the bound was reached, i.e. it was needed
    assert est.n_resets == 0
    # the estimate stays sane: still predicts along the excited direction
    assert np.all(np.isfinite(est.Ad)) and np.linalg.norm(est.Ad - A) < 10 * np.linalg.norm(A)


def test_bad_arguments_raise() -> None:
    with pytest.raises(ValueError):
        RLSOperatorEstimator(np.eye(2), np.ones((3, 1)))
    with pytest.raises(ValueError):
        RLSOperatorEstimator(np.eye(2), np.ones((2, 1)), forgetting=0.0)
    with pytest.raises(ValueError):
        RLSOperatorEstimator(np.eye(2), np.ones((2, 1)), p0=1e6, p_max=1e6)
    est = RLSOperatorEstimator(np.eye(2), np.ones((2, 1)))
    with pytest.raises(ValueError):
        est.update(np.ones(2), np.ones(2), np.ones(2))
    with pytest.raises(ValueError):
        est.update(np.ones(2), np.ones(1), np.array([1.0, np.nan]))


def test_excited_estimate_keeps_the_prior_where_closed_loop_data_carry_no_information() -> None:
    """u = −K r + small dither: z = [r; u] nearly lies in the graph of −K, so [Ad Bd] is not
    identifiable along it (closed-loop identifiability). The raw estimate wanders there, the
    gated one stays at the prior; in the excited directions both follow the data."""
    r, m = 4, 2
    A, B = _stable_system(r, m, 0.9, seed=7)
    K = 0.05 * np.random.default_rng(12).standard_normal((m, r))
    assert np.max(np.abs(np.linalg.eigvals(A - B @ K))) < 0.97
    rng = np.random.default_rng(9)
    A0, B0 = A + 0.05 * rng.standard_normal((r, r)), B + 0.05 * rng.standard_normal((r, m))
    est = RLSOperatorEstimator(A0, B0, forgetting=0.995)
    x = np.zeros(r)
    for _ in range(4000):
        u = -K @ x + 1e-4 * rng.standard_normal(m)
        x_next = A @ x + B @ u + 1e-2 * rng.standard_normal(r)
        est.update(x, u, x_next)
        x = x_next
    raw = np.hstack([est.Ad, est.Bd])
    Ad, Bd = est.excited_estimate(1e-2)
    gated, theta0 = np.hstack([Ad, Bd]), np.hstack([A0, B0])
    # the unidentifiable directions: z = [x; −K x] is orthogonal to the columns of [Kᵀ; I] up to the dither
    N = np.vstack([K.T, np.eye(m)])
    N /= np.linalg.norm(N, axis=0)
    assert np.linalg.norm((gated - theta0) @ N) < 0.2 * np.linalg.norm((raw - theta0) @ N)
    # the closed-loop map A − B K is what the data determine: both estimates get it right
    Acl_true = A - B @ K
    for th in (raw, gated):
        assert np.linalg.norm(th[:, :r] - th[:, r:] @ K - Acl_true) < 0.05 * np.linalg.norm(Acl_true)
    assert np.array_equal(np.hstack(est.excited_estimate(0.0)), raw)
    with pytest.raises(ValueError, match="rcond"):
        est.excited_estimate(1.5)


def test_a_model_linear_in_its_operators_on_a_dictionary_is_recovered() -> None:
    """r_{k+1} = A φ(r_k) + B u_k with φ(r) = [r; r₀r₁; r₁²] (q = 5 > r = 3): regressing on
    (φ(r_k), u_k) recovers [A B] from noise-free data, and the shapes are checked against q."""
    rng = np.random.default_rng(7)
    A = np.hstack([0.5 * np.eye(3), 0.1 * rng.standard_normal((3, 2))])
    B = rng.standard_normal((3, 2))

    def phi(r: np.ndarray) -> np.ndarray:
        return np.concatenate([r, [r[0] * r[1], r[1] ** 2]])

    est = RLSOperatorEstimator(np.zeros((3, 5)), np.zeros((3, 2)), forgetting=1.0, p0=1e6, p_max=np.inf)
    r = np.zeros(3)
    for _ in range(400):
        u = rng.standard_normal(2)
        r_next = A @ phi(r) + B @ u
        est.update(phi(r), u, r_next)
        r = r_next
    np.testing.assert_allclose(est.Ad, A, atol=1e-6)
    np.testing.assert_allclose(est.Bd, B, atol=1e-6)
    assert est.Ad.shape == (3, 5) and est.covariance.shape == (7, 7)
    with pytest.raises(ValueError, match="regressor of length 5"):
        est.update(r, np.zeros(2), r)
    with pytest.raises(ValueError, match="q ≥ r"):
        RLSOperatorEstimator(np.zeros((3, 2)), np.zeros((3, 1)))


def test_a_few_physical_parameters_are_recovered_from_vector_observations() -> None:
    """y_k = Φ_k θ (k = 6 observations, p = 2 parameters per sample): θ from noisy samples, the
    wrong prior forgotten, and a direction never excited keeps the prior in excited_estimate."""
    rng = np.random.default_rng(11)
    theta = np.array([1.2, 0.8])
    est = RLSParameterEstimator(np.ones(2), forgetting=0.999)
    for _ in range(500):
        Phi = rng.standard_normal((6, 2))
        est.update(Phi, Phi @ theta + 1e-3 * rng.standard_normal(6))
    np.testing.assert_allclose(est.theta, theta, atol=2e-4)
    assert est.n_updates == 500
    # a parameter whose effect is 100 times smaller is still determined: kept (scale-free test)
    small = RLSParameterEstimator(np.ones(2), forgetting=0.999, p0=1e6, p_max=np.inf)
    for _ in range(300):
        Phi = rng.standard_normal((6, 2)) * [1.0, 0.01]
        small.update(Phi, Phi @ theta)
    np.testing.assert_allclose(small.excited_estimate(1e-2)[0], theta, rtol=1e-5)
    # collinear regressors determine θ₀ + θ₁ only: the difference keeps the prior
    collinear = RLSParameterEstimator(np.ones(2), forgetting=0.999)
    for _ in range(300):
        a = rng.standard_normal(6)
        Phi = np.column_stack([a, a + 1e-6 * rng.standard_normal(6)])
        collinear.update(Phi, Phi @ theta)
    (gated,) = collinear.excited_estimate(1e-2)
    assert gated.sum() == pytest.approx(2.0, abs=1e-4) and gated[0] == pytest.approx(gated[1], abs=1e-4)
    with pytest.raises(ValueError, match="shape"):
        est.update(np.ones((6, 3)), np.ones(6))
