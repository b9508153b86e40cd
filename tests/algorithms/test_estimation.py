"""Tests of aurora_flow.algorithms.estimation against python-control and Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest

from aurora_flow.algorithms.estimation import LinearObserver, steady_state_kalman


def _system(rng, n=4, m=1, p=2):
    A = rng.standard_normal((n, n))
    A *= 0.97 / max(abs(np.linalg.eigvals(A)))
    return A, rng.standard_normal((n, m)), rng.standard_normal((p, n))


def test_kalman_matches_python_control_dlqe():
    control = pytest.importorskip("control")
    rng = np.random.default_rng(10)
    A, _, C = _system(rng)
    W = rng.standard_normal((4, 4))
    Qw = W @ W.T * 0.1
    Rv = np.diag([0.2, 0.5])
    kf = steady_state_kalman(A, C, Qw, Rv)
    L_ref, P_ref, E_ref = control.dlqe(A, np.eye(4), C, Qw, Rv)
    np.testing.assert_allclose(kf.L, L_ref, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(kf.P, P_ref, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(kf.L, A @ kf.M, atol=1e-12)
    np.testing.assert_allclose(
        np.sort_complex(kf.error_eigenvalues), np.sort_complex(E_ref), atol=1e-9
    )
    # P is the fixed point of the prior covariance recursion
    S = C @ kf.P @ C.T + Rv
    P_next = A @ kf.P @ A.T - A @ kf.P @ C.T @ np.linalg.solve(S, C @ kf.P @ A.T) + Qw
    np.testing.assert_allclose(P_next, kf.P, rtol=1e-9, atol=1e-12)


def test_undetectable_pair_raises():
    A = np.diag([1.2, 0.5])
    C = np.array([[0.0, 1.0]])
    with pytest.raises(ValueError, match="not detectable"):
        steady_state_kalman(A, C, np.eye(2), np.eye(1))


def test_observer_error_converges_noise_free():
    rng = np.random.default_rng(11)
    A, B, C = _system(rng)
    kf = steady_state_kalman(A, C, np.eye(4), 0.1 * np.eye(2))
    obs = LinearObserver(A, B, C, kf.L)
    obs.reset(np.zeros(4))
    x = rng.standard_normal(4) * 5
    errors = []
    for k in range(200):
        u = np.array([np.sin(0.1 * k)])
        y = C @ x
        errors.append(np.linalg.norm(x - obs.estimate))
        obs.update(y, u)
        x = A @ x + B @ u
    assert errors[0] > 1.0
    assert errors[-1] < 1e-8 * errors[0]
    # the error follows e_{k+1} = (A − L C) e_k exactly
    e0 = x - obs.estimate
    obs_x = obs.estimate
    y = C @ x
    obs.update(y, np.zeros(1))
    np.testing.assert_allclose(A @ x - obs.estimate, (A - kf.L @ C) @ e0, atol=1e-12)
    assert obs_x.shape == (4,)


def test_prediction_error_covariance_matches_P():
    rng = np.random.default_rng(12)
    A = np.array([[0.9, 0.2], [0.0, 0.7]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    Qw = np.diag([0.05, 0.1])
    Rv = np.array([[0.2]])
    kf = steady_state_kalman(A, C, Qw, Rv)
    obs = LinearObserver(A, B, C, kf.L)
    x = np.zeros(2)
    obs.reset(x)
    Lw = np.linalg.cholesky(Qw)
    errs = []
    for k in range(40000):
        u = np.zeros(1)
        y = C @ x + np.sqrt(Rv[0, 0]) * rng.standard_normal(1)
        if k > 100:
            errs.append(x - obs.estimate)
        obs.update(y, u)
        x = A @ x + B @ u + Lw @ rng.standard_normal(2)
    emp = np.cov(np.array(errs).T)
    np.testing.assert_allclose(emp, kf.P, rtol=0.08, atol=0.01 * np.abs(kf.P).max())
