"""POD: energy criterion against known singular values, randomized vs full SVD, orthonormality."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from aurora_flow.algorithms.pod import energy_order, pod, randomized_svd


def _matrix_with_singular_values(N: int, K: int, s: np.ndarray, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    U, _ = np.linalg.qr(rng.standard_normal((N, s.size)))
    V, _ = np.linalg.qr(rng.standard_normal((K, s.size)))
    return (U * s) @ V.T


def test_energy_criterion_exact_on_known_singular_values() -> None:
    s = np.array([10.0, 5.0, 2.0, 1.0, 0.5, 0.1])
    X = _matrix_with_singular_values(80, 30, s)
    frac = np.cumsum(s**2) / np.sum(s**2)  # 0.7677, 0.9596, 0.99032, 0.99808, 0.999923, 1
    for energy, expected in [
        (0.5, 1),
        (0.95, 2),
        (0.96, 3),
        (0.99, 3),
        (0.995, 4),
        (0.999, 5),
        (0.9999, 5),
        (0.99995, 6),
        (1.0, 6),
    ]:
        res = pod(X, energy=energy, method="svd")
        assert res.order == expected, (energy, res.order)
        assert res.energy_captured == pytest.approx(frac[expected - 1], rel=1e-12)
        assert res.energy_captured >= energy - 1e-12
        if expected > 1:
            assert frac[expected - 2] < energy  # smallest such r
    np.testing.assert_allclose(pod(X, order=2).singular_values[:6], s, rtol=1e-12)
    assert energy_order(s, frac[2]) == 3  # boundary value reached exactly counts


def test_fixed_order_and_max_rank() -> None:
    X = _matrix_with_singular_values(50, 20, np.array([3.0, 2.0, 1.0, 0.5]))
    assert pod(X, order=2).order == 2
    assert pod(X, energy=1.0, max_rank=3).order == 3
    assert pod(X, energy=None, order=4).basis.shape == (50, 4)


def test_basis_is_orthonormal_and_spans_leading_left_singular_vectors() -> None:
    rng = np.random.default_rng(3)
    X = rng.standard_normal((120, 40)) @ np.diag(0.8 ** np.arange(40))
    res = pod(X, order=6, method="svd")
    np.testing.assert_allclose(res.basis.T @ res.basis, np.eye(6), atol=1e-13)
    U = sla.svd(X, full_matrices=False)[0][:, :6]
    assert np.max(sla.subspace_angles(res.basis, U)) < 1e-10


def test_randomized_agrees_with_full_svd_on_leading_modes() -> None:
    s = np.concatenate([np.logspace(2, -1, 15), 1e-3 * np.ones(60)])
    X = _matrix_with_singular_values(800, 300, s, seed=7)
    full = pod(X, order=10, method="svd")
    rand = pod(X, order=10, method="randomized", seed=1)
    np.testing.assert_allclose(rand.singular_values, full.singular_values[:10], rtol=1e-10)
    np.testing.assert_allclose(rand.basis.T @ rand.basis, np.eye(10), atol=1e-12)
    # mode by mode, up to sign
    np.testing.assert_allclose(np.abs(np.sum(rand.basis * full.basis, axis=0)), 1.0, atol=1e-10)
    # energy criterion with the randomized path (adaptive sketch rank) picks the same order
    e_full = pod(X, energy=0.9999, method="svd")
    e_rand = pod(X, energy=0.9999, method="randomized")
    assert e_rand.order == e_full.order
    assert e_rand.energy_captured == pytest.approx(e_full.energy_captured, rel=1e-12)


def test_auto_uses_randomized_path_on_large_sets() -> None:
    s = np.logspace(1, -3, 12)
    X = _matrix_with_singular_values(2000, 1100, s, seed=2)
    res = pod(X, order=5)  # auto → randomized: only the sketch's values are returned
    assert res.singular_values.size == 5
    np.testing.assert_allclose(res.singular_values, s[:5], rtol=1e-10)


def test_randomized_svd_low_rank_exact() -> None:
    X = _matrix_with_singular_values(300, 200, np.array([5.0, 4.0, 3.0]), seed=4)
    U, s, Vt = randomized_svd(X, 3, power_iterations=0)
    np.testing.assert_allclose((U * s) @ Vt, X, atol=1e-12)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"energy": 0.0},
        {"energy": 1.5},
        {"energy": None},
        {"order": 0},
        {"order": 11},
        {"max_rank": 0},
        {"method": "qr"},
    ],
)
def test_bad_arguments_raise(kwargs: dict) -> None:
    X = np.random.default_rng(0).standard_normal((20, 10))
    with pytest.raises(ValueError):
        pod(X, **kwargs)


def test_bad_snapshots_raise() -> None:
    with pytest.raises(ValueError):
        pod(np.zeros((5, 3)))
    with pytest.raises(ValueError):
        pod(np.ones(5))
    with pytest.raises(ValueError):
        pod(np.array([[1.0, np.nan], [0.0, 1.0]]))
