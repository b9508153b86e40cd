"""Principal angles against analytic rotations; noise-aware numerical rank."""

from __future__ import annotations

import numpy as np
import pytest

from aurora_flow.algorithms.subspace import (
    directions_outside,
    largest_principal_angle,
    numerical_rank,
    principal_angles,
)


def _rotated_pair(N: int, angles: np.ndarray, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Bases Φ = Q[:, :k] and Ψ whose i-th column is cos θᵢ qᵢ + sin θᵢ q_{k+i} (analytic angles θ)."""
    k = angles.size
    Q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((N, 2 * k)))
    Phi = Q[:, :k]
    Psi = Q[:, :k] * np.cos(angles) + Q[:, k:] * np.sin(angles)
    return Phi, Psi


def test_angles_match_analytic_rotation() -> None:
    theta = np.deg2rad([60.0, 30.0, 5.0, 1e-4])
    Phi, Psi = _rotated_pair(40, theta)
    # the snapshots are a non-orthonormal mixture of Ψ's columns: same span, same angles
    X = Psi @ np.random.default_rng(1).standard_normal((4, 9))
    np.testing.assert_allclose(principal_angles(Phi, X), theta, rtol=1e-8, atol=1e-9)
    assert largest_principal_angle(Phi, X) == pytest.approx(np.deg2rad(60.0), rel=1e-10)


def test_snapshots_inside_span_have_zero_angle() -> None:
    Phi, _ = _rotated_pair(30, np.zeros(3))
    X = Phi @ np.random.default_rng(2).standard_normal((3, 20))
    assert largest_principal_angle(Phi, X) < 1e-7


def test_noise_level_restricts_snapshot_span_to_signal() -> None:
    rng = np.random.default_rng(5)
    N, K, sigma = 200, 100, 1e-3
    theta = np.deg2rad([20.0, 10.0])
    Phi, Psi = _rotated_pair(N, theta, seed=5)
    X = Psi @ (10 * rng.standard_normal((2, K))) + sigma * rng.standard_normal((N, K))
    # without the noise floor the span of X is 100-dimensional (98 noise directions), which
    # swallows part of Φ's out-of-span component and biases the angles low
    assert largest_principal_angle(Phi, X) < theta[0] - np.deg2rad(2.0)
    noisy = principal_angles(Phi, X, noise_level=sigma)
    np.testing.assert_allclose(noisy, theta, atol=np.deg2rad(0.1))


def test_numerical_rank_noise_free() -> None:
    rng = np.random.default_rng(0)
    X = rng.standard_normal((60, 4)) @ rng.standard_normal((4, 30))
    assert numerical_rank(X) == 4
    assert numerical_rank(np.zeros((5, 5))) == 0
    assert numerical_rank(X, rtol=2.0) == 0


@pytest.mark.parametrize("seed", range(5))
def test_numerical_rank_with_gaussian_noise(seed: int) -> None:
    rng = np.random.default_rng(seed)
    N, K, sigma = 300, 80, 1e-2
    U, _ = np.linalg.qr(rng.standard_normal((N, 5)))
    V, _ = np.linalg.qr(rng.standard_normal((K, 5)))
    s = np.array([50.0, 20.0, 5.0, 2.0, 1e-3])  # last one is far below the noise edge σ(√N+√K) ≈ 0.26
    X = (U * s) @ V.T + sigma * rng.standard_normal((N, K))
    assert numerical_rank(X) == min(N, K)  # relative tolerance alone counts the noise
    assert numerical_rank(X, noise_level=sigma) == 4
    assert numerical_rank(sigma * rng.standard_normal((N, K)), noise_level=sigma) == 0


def test_shape_errors() -> None:
    with pytest.raises(ValueError):
        principal_angles(np.eye(5)[:, :2], np.ones((4, 3)))
    with pytest.raises(ValueError):
        numerical_rank(np.array([[np.inf]]))


def test_angles_are_min_dim_many_and_blind_to_extra_dimensions() -> None:
    """Documented limitation: with span Φ ⊂ span X (dim X > r) every angle is zero, so the
    paper's Case 2 needs the rank test beside the angle; the extra direction shows in the rank."""
    Q, _ = np.linalg.qr(np.random.default_rng(7).standard_normal((30, 4)))
    Phi = Q[:, :2]
    X = Q @ np.random.default_rng(8).standard_normal((4, 10))
    angles = principal_angles(Phi, X)
    assert angles.shape == (2,)
    assert np.max(angles) < 1e-7
    assert numerical_rank(X) == 4


def test_relative_tolerance_drops_negligible_snapshot_directions() -> None:
    """A direction carrying 1e-4 of the snapshots' energy is a 90° angle without a tolerance and
    none with ``rtol`` = 1e-2 (the monitor's ``rank_rtol``)."""
    Q, _ = np.linalg.qr(np.random.default_rng(9).standard_normal((20, 3)))
    Phi = Q[:, :2]
    X = np.column_stack([Q[:, 0], 1e-4 * Q[:, 2], 2.0 * Q[:, 0]])
    assert np.degrees(largest_principal_angle(Phi, X)) == pytest.approx(90.0)
    assert np.max(principal_angles(Phi, X, rtol=1e-2)) < 1e-7
    assert np.degrees(np.max(principal_angles(Phi, X, rtol=1e-5))) == pytest.approx(90.0)


def test_directions_outside_keeps_only_the_signal_beyond_the_basis() -> None:
    rng = np.random.default_rng(7)
    N, sigma = 60, 1e-4
    Q = np.linalg.qr(rng.standard_normal((N, 8)))[0]
    out = np.linalg.qr(rng.standard_normal((N, 3)))[0]
    out = np.linalg.qr(out - Q @ (Q.T @ out))[0]  # three directions ⟂ span Q
    X = Q @ rng.standard_normal((8, 200)) + out @ (0.5 * rng.standard_normal((3, 200)))
    X += sigma * rng.standard_normal(X.shape)
    H = directions_outside(X, Q, noise_level=sigma, rtol=1e-2)
    assert H.shape == (N, 3)
    np.testing.assert_allclose(H.T @ H, np.eye(3), atol=1e-10)
    np.testing.assert_allclose(Q.T @ H, 0.0, atol=1e-10)
    # span H is the span of the out-of-basis signal (angles ≈ 0, noise aside)
    assert largest_principal_angle(H, out) < 1e-2
    # snapshots inside span Q add nothing
    assert directions_outside(Q @ rng.standard_normal((8, 50)), Q, noise_level=0.0, rtol=1e-2).shape == (N, 0)
    with pytest.raises(ValueError, match="rows"):
        directions_outside(X[:-1], Q, noise_level=0.0, rtol=1e-2)
