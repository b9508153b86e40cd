"""DMDc recovers A, B of a linear system from noise-free data (in reduced coordinates)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from aurora_flow.algorithms.dmd import dmdc


def _simulate(A: np.ndarray, B: np.ndarray, U: np.ndarray, x0: np.ndarray) -> np.ndarray:
    X = np.empty((A.shape[0], U.shape[1] + 1))
    X[:, 0] = x0
    for k in range(U.shape[1]):
        X[:, k + 1] = A @ X[:, k] + B @ U[:, k]
    return X


def _sorted(ev: np.ndarray) -> np.ndarray:
    return ev[np.lexsort((ev.imag, ev.real))]


def test_full_state_recovers_A_and_B_exactly() -> None:
    rng = np.random.default_rng(0)
    N, m, K = 8, 2, 60
    A = rng.standard_normal((N, N))
    A *= 0.95 / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.standard_normal((N, m))
    U = rng.standard_normal((m, K))
    X = _simulate(A, B, U, rng.standard_normal(N))
    res = dmdc(X, U, energy=1.0)
    assert (res.order, res.output_order) == (N + m, N)
    Uh = res.basis
    np.testing.assert_allclose(Uh @ res.Ar_d @ Uh.T, A, atol=1e-9)
    np.testing.assert_allclose(Uh @ res.Br_d, B, atol=1e-9)
    np.testing.assert_allclose(_sorted(res.eigenvalues), _sorted(np.linalg.eigvals(A)), atol=1e-9)


def test_low_rank_system_recovered_in_reduced_coordinates() -> None:
    """N = 100 states confined to an invariant 5-dimensional subspace: Ã = ÛᵀAÛ, B̃ = ÛᵀB."""
    rng = np.random.default_rng(1)
    N, r, m, K = 100, 5, 2, 80
    T, _ = np.linalg.qr(rng.standard_normal((N, r)))
    Ar = rng.standard_normal((r, r))
    Ar *= 0.9 / np.max(np.abs(np.linalg.eigvals(Ar)))
    A = T @ Ar @ T.T + 0.3 * (np.eye(N) - T @ T.T)  # dynamics off span(T) never excited
    B = T @ rng.standard_normal((r, m))
    U = rng.standard_normal((m, K))
    X = _simulate(A, B, U, T @ rng.standard_normal(r))
    res = dmdc(X[:, :-1], U, X[:, 1:], energy=1.0)  # explicit Xnext
    assert (res.order, res.output_order) == (r + m, r)
    assert np.max(sla.subspace_angles(res.basis, T)) < 1e-10
    Uh = res.basis
    np.testing.assert_allclose(res.Ar_d, Uh.T @ A @ Uh, atol=1e-10)
    np.testing.assert_allclose(res.Br_d, Uh.T @ B, atol=1e-10)
    np.testing.assert_allclose(_sorted(res.eigenvalues), _sorted(np.linalg.eigvals(Ar)), atol=1e-10)
    # exact DMD modes are eigenvectors of A: A φ = λ φ
    np.testing.assert_allclose(A @ res.modes, res.modes * res.eigenvalues, atol=1e-9)
    # the reduced model reproduces the trajectory
    z = Uh.T @ X[:, 0]
    for k in range(K):
        z = res.Ar_d @ z + res.Br_d @ U[:, k]
    np.testing.assert_allclose(Uh @ z, X[:, -1], atol=1e-9)


def test_energy_truncation_and_fixed_orders() -> None:
    rng = np.random.default_rng(2)
    N, m, K = 30, 1, 200
    A = np.diag(np.linspace(0.5, 0.95, N))
    B = rng.standard_normal((N, m))
    U = rng.standard_normal((m, K))
    X = _simulate(A, B, U, np.zeros(N))
    full = dmdc(X, U, energy=1.0)
    trunc = dmdc(X, U, energy=0.99)
    assert trunc.output_order < full.output_order and trunc.order < full.order
    fixed = dmdc(X, U, order=12, output_order=6)
    assert (fixed.order, fixed.output_order) == (12, 6)
    assert fixed.Ar_d.shape == (6, 6) and fixed.Br_d.shape == (6, 1) and fixed.modes.shape == (N, 6)
    # U with K + 1 columns: the last one is ignored
    same = dmdc(X, np.hstack([U, [[123.0]]]), energy=1.0)
    np.testing.assert_allclose(same.Ar_d, full.Ar_d)


def test_bad_arguments_raise() -> None:
    X = np.random.default_rng(0).standard_normal((4, 10))
    with pytest.raises(ValueError):
        dmdc(X, np.ones((1, 5)))
    with pytest.raises(ValueError):
        dmdc(X, np.ones((1, 9)), energy=0.0)
    with pytest.raises(ValueError):
        dmdc(X, np.ones((1, 9)), order=50)
    with pytest.raises(ValueError):
        dmdc(X, np.ones((1, 10)), Xnext=np.ones((4, 9)))
