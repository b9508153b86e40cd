"""SINDy: recovery of known sparse dynamics (continuous with input, Lorenz, discrete), thresholding."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from aurora_flow.algorithms.sindy import (
    centered_difference,
    polynomial_library,
    sindy_fit,
    stlsq,
)


def _u(t):
    return np.sin(1.3 * t) + 0.5 * np.cos(3.7 * t)


def _forced_rhs(t, x):
    """ṙ0 = −0.5 r0 + r1;  ṙ1 = −r0 − 0.2 r1 − 0.8 r0² + u."""
    return [-0.5 * x[0] + x[1], -x[0] - 0.2 * x[1] - 0.8 * x[0] ** 2 + _u(t)]


def _true_xi(names: list[str]) -> np.ndarray:
    Xi = np.zeros((len(names), 2))
    for name, j, c in [
        ("r0", 0, -0.5),
        ("r1", 0, 1.0),
        ("r0", 1, -1.0),
        ("r1", 1, -0.2),
        ("r0^2", 1, -0.8),
        ("u0", 1, 1.0),
    ]:
        Xi[names.index(name), j] = c
    return Xi


def _forced_data(Ts: float = 0.01, T: float = 20.0):
    t = np.arange(0.0, T, Ts)
    sol = solve_ivp(_forced_rhs, (0.0, t[-1]), [0.5, -0.3], t_eval=t, method="DOP853", rtol=1e-11, atol=1e-12)
    return t, sol.y.T, _u(t)[:, None]


def test_polynomial_library_columns_and_names() -> None:
    r = np.array([[2.0, 3.0], [1.0, -1.0]])
    u = np.array([[5.0], [0.5]])
    Theta, names = polynomial_library(r, u, degree=2)
    assert names == ["1", "r0", "r1", "u0", "r0^2", "r0 r1", "r0 u0", "r1^2", "r1 u0", "u0^2"]
    np.testing.assert_array_equal(Theta[0], [1, 2, 3, 5, 4, 6, 10, 9, 15, 25])
    Theta1, names1 = polynomial_library(r[0], None, degree=3, include_bias=False)
    assert Theta1.shape == (1, 9) and names1[-1] == "r1^3" and names1[6] == "r0^2 r1"


def test_recovers_forced_quadratic_system() -> None:
    _, R, U = _forced_data()
    model = sindy_fit(R, U, 0.01, degree=2, threshold=0.05)
    Xi_true = _true_xi(model.feature_names)
    np.testing.assert_array_equal(model.coefficients != 0, Xi_true != 0)  # exact support
    np.testing.assert_allclose(model.coefficients, Xi_true, atol=2e-3)
    A, B = model.linearize()
    np.testing.assert_allclose(A, [[-0.5, 1.0], [-1.0, -0.2]], atol=2e-3)
    np.testing.assert_allclose(B, [[0.0], [1.0]], atol=2e-3)
    # RK4 rollout of the identified ODE (ZOH input) against RK4 of the true ODE, same steps
    k, h = 300, 0.01
    sim = model.simulate(R[0], U[:k])
    ref = np.empty_like(sim)
    ref[0] = R[0]
    for i in range(k):

        def f(x: np.ndarray, ui: float = U[i, 0]) -> np.ndarray:
            return np.array([-0.5 * x[0] + x[1], -x[0] - 0.2 * x[1] - 0.8 * x[0] ** 2 + ui])

        k1 = f(ref[i])
        k2 = f(ref[i] + h / 2 * k1)
        k3 = f(ref[i] + h / 2 * k2)
        ref[i + 1] = ref[i] + h / 6 * (k1 + 2 * k2 + 2 * k3 + f(ref[i] + h * k3))
    assert np.max(np.abs(sim - ref)) < 1e-3


def test_threshold_zeroes_spurious_terms_under_noise() -> None:
    _, R, U = _forced_data()
    Rn = R + 1e-3 * np.random.default_rng(0).standard_normal(R.shape)
    dense = sindy_fit(Rn, U, 0.01, degree=2, threshold=0.0)
    sparse = sindy_fit(Rn, U, 0.01, degree=2, threshold=0.1)
    Xi_true = _true_xi(sparse.feature_names)
    spurious = Xi_true == 0
    assert np.min(np.abs(dense.coefficients[spurious])) > 0  # least squares spreads noise everywhere
    assert np.max(np.abs(dense.coefficients[spurious])) > 1e-3
    assert np.all(sparse.coefficients[spurious] == 0)
    np.testing.assert_allclose(sparse.coefficients, Xi_true, atol=0.05)


def test_recovers_lorenz() -> None:
    def lorenz(_, x):
        return [10 * (x[1] - x[0]), x[0] * (28 - x[2]) - x[1], x[0] * x[1] - 8 / 3 * x[2]]

    Ts = 0.002
    t = np.arange(0, 10, Ts)
    R = solve_ivp(lorenz, (0, t[-1]), [-8, 8, 27], t_eval=t, method="DOP853", rtol=1e-11, atol=1e-11).y.T
    model = sindy_fit(R, None, Ts, degree=2, threshold=0.1)
    names = model.feature_names
    Xi_true = np.zeros((len(names), 3))
    for name, j, c in [
        ("r0", 0, -10),
        ("r1", 0, 10),
        ("r0", 1, 28),
        ("r1", 1, -1),
        ("r0 r2", 1, -1),
        ("r2", 2, -8 / 3),
        ("r0 r1", 2, 1),
    ]:
        Xi_true[names.index(name), j] = c
    np.testing.assert_array_equal(model.coefficients != 0, Xi_true != 0)
    np.testing.assert_allclose(model.coefficients, Xi_true, rtol=2e-3, atol=1e-12)
    np.testing.assert_allclose(model.predict_derivative(R[100]), lorenz(0, R[100]), rtol=5e-3)


def test_discrete_fit_recovers_sparse_map_exactly() -> None:
    rng = np.random.default_rng(3)
    Ad = np.array([[0.9, 0.2, 0.0], [0.0, 0.8, -0.3], [0.0, 0.0, 0.7]])  # feed-forward chain
    Bd = np.array([[0.0], [0.5], [1.0]])
    K = 200
    U = rng.standard_normal((K, 1))
    R = np.zeros((K, 3))
    for k in range(K - 1):
        R[k + 1] = Ad @ R[k] + Bd @ U[k] - 0.3 * np.array([R[k, 2] ** 2, 0.0, 0.0])
    model = sindy_fit(R, U, 0.1, degree=2, threshold=0.05, derivative="discrete", alpha=0.0)
    A_id, B_id = model.linearize()
    np.testing.assert_allclose(A_id, Ad, atol=1e-10)
    np.testing.assert_allclose(B_id, Bd, atol=1e-10)
    assert model.coefficients[model.feature_names.index("r2^2"), 0] == pytest.approx(-0.3, abs=1e-10)
    assert np.count_nonzero(model.coefficients) == 8  # 5 in Ad, 2 in Bd, 1 quadratic
    np.testing.assert_allclose(model.step(R[5], U[5]), R[6], atol=1e-10)
    with pytest.raises(ValueError):
        model.predict_derivative(R[5], U[5])


def test_stlsq_against_exact_sparse_solution_and_centered_difference_order() -> None:
    rng = np.random.default_rng(4)
    Theta = rng.standard_normal((100, 8))
    Xi = np.zeros((8, 2))
    Xi[[1, 4], 0] = [2.0, -0.5]
    Xi[[0, 7], 1] = [1.0, 0.3]
    np.testing.assert_allclose(stlsq(Theta, Theta @ Xi, threshold=0.1, alpha=0.0), Xi, atol=1e-12)
    # second-order accuracy: error ratio ≈ 4 when Ts halves
    errs = []
    for Ts in (0.02, 0.01):
        t = np.arange(0, 1, Ts)
        # phase 0.7 so that f'' ≠ 0 at both ends (a first-order end formula would show)
        errs.append(np.max(np.abs(centered_difference(np.sin(t + 0.7)[:, None], Ts)[:, 0] - np.cos(t + 0.7))))
    assert 3.5 < errs[0] / errs[1] < 4.5


def test_bad_arguments_raise() -> None:
    R = np.zeros((10, 2))
    with pytest.raises(ValueError):
        sindy_fit(R, None, 0.0)
    with pytest.raises(ValueError):
        sindy_fit(R, np.zeros((9, 1)), 0.1)
    with pytest.raises(ValueError):
        sindy_fit(R, None, 0.1, derivative="spline")
    with pytest.raises(ValueError):
        polynomial_library(R, None, degree=0)
