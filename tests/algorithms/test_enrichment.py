"""Basis enrichment (C1 response): new trajectories captured, old basis preserved."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from aurora_flow.algorithms.enrichment import enrich_basis
from aurora_flow.algorithms.pod import pod
from aurora_flow.algorithms.subspace import largest_principal_angle


def _linear_trajectories(A: np.ndarray, B: np.ndarray, U: np.ndarray, x0: np.ndarray) -> np.ndarray:
    X = np.empty((A.shape[0], U.shape[1]))
    x = x0
    for k in range(U.shape[1]):
        X[:, k] = x
        x = A @ x + B @ U[:, k]
    return X


def test_trajectories_out_of_span_are_captured_after_enrichment() -> None:
    rng = np.random.default_rng(0)
    N, r = 200, 4
    Q, _ = np.linalg.qr(rng.standard_normal((N, 2 * r)))
    Vn, Vperp = Q[:, :r], Q[:, r:]
    # nominal dynamics on span(Vn)
    An = Vn @ np.diag([0.95, 0.9, 0.85, 0.8]) @ Vn.T
    Bn = Vn @ rng.standard_normal((r, 2))
    X_nominal = _linear_trajectories(An, Bn, rng.standard_normal((2, 300)), np.zeros(N))
    Phi = pod(X_nominal, energy=0.99999).basis
    assert Phi.shape[1] == r

    # after the "fault" the dynamics live on a subspace rotated away by 70°, 50°, 20°, 5°
    theta = np.deg2rad([70.0, 50.0, 20.0, 5.0])
    W = Vn * np.cos(theta) + Vperp * np.sin(theta)
    Af = W @ (0.9 * np.linalg.qr(rng.standard_normal((r, r)))[0]) @ W.T
    Bf = W @ rng.standard_normal((r, 2))
    X_new = _linear_trajectories(Af, Bf, rng.standard_normal((2, 150)), np.zeros(N))

    before = largest_principal_angle(Phi, X_new)
    Phi_new, added = enrich_basis(Phi, X_new, energy=0.99999)
    after = largest_principal_angle(Phi_new, X_new)

    assert np.rad2deg(before) == pytest.approx(70.0, abs=1e-6)
    assert np.rad2deg(after) < 1.0
    assert added == r
    np.testing.assert_allclose(Phi_new.T @ Phi_new, np.eye(2 * r), atol=1e-12)
    np.testing.assert_array_equal(Phi_new[:, :r], Phi)  # old basis kept as leading columns
    assert np.max(sla.subspace_angles(Phi_new[:, :r], Vn)) < 1e-8  # old span preserved
    assert np.max(sla.subspace_angles(Phi_new, Q)) < 1e-8  # exactly the new directions added


def test_trajectories_extending_the_span_are_captured() -> None:
    """New trajectories spanning span(Φ) plus 3 new directions: residual vanishes after enrichment."""
    rng = np.random.default_rng(5)
    N = 150
    Q, _ = np.linalg.qr(rng.standard_normal((N, 7)))
    Phi = Q[:, :4]
    A = Q @ (0.9 * np.linalg.qr(rng.standard_normal((7, 7)))[0]) @ Q.T
    X_new = _linear_trajectories(
        A, Q[:, 4:] @ rng.standard_normal((3, 2)), rng.standard_normal((2, 100)), np.zeros(N)
    )
    residual_before = np.linalg.norm(X_new - Phi @ (Phi.T @ X_new)) / np.linalg.norm(X_new)
    Phi_new, added = enrich_basis(Phi, X_new, energy=1.0)
    residual_after = np.linalg.norm(X_new - Phi_new @ (Phi_new.T @ X_new)) / np.linalg.norm(X_new)
    assert residual_before > 0.3
    assert residual_after < 1e-12
    assert added == 3
    assert np.max(sla.subspace_angles(Phi_new, Q)) < 1e-8


def test_energy_criterion_and_max_new_limit_added_modes() -> None:
    rng = np.random.default_rng(1)
    N = 80
    Q, _ = np.linalg.qr(rng.standard_normal((N, 8)))
    Phi = Q[:, :2]
    # out-of-span part with singular values 10, 1, 0.01 on Q[:, 2:5]
    X_new = Q[:, 2:5] @ np.diag([10.0, 1.0, 0.01]) @ np.linalg.qr(rng.standard_normal((30, 3)))[0].T
    X_new += Phi @ rng.standard_normal((2, 30))
    assert enrich_basis(Phi, X_new, energy=0.98)[1] == 1  # 100/101.0001 ≥ 0.98
    assert enrich_basis(Phi, X_new, energy=0.9999)[1] == 2
    assert enrich_basis(Phi, X_new, energy=1.0)[1] == 3
    assert enrich_basis(Phi, X_new, energy=1.0, max_new=2)[1] == 2


def test_snapshots_already_in_span_add_nothing() -> None:
    rng = np.random.default_rng(2)
    Phi, _ = np.linalg.qr(rng.standard_normal((50, 3)))
    X_new = Phi @ rng.standard_normal((3, 12))
    Phi_new, added = enrich_basis(Phi, X_new)
    assert added == 0
    np.testing.assert_array_equal(Phi_new, Phi)


def test_reorthogonalization_against_nearly_dependent_snapshots() -> None:
    rng = np.random.default_rng(3)
    Phi, _ = np.linalg.qr(rng.standard_normal((100, 5)))
    direction = np.linalg.qr(np.hstack([Phi, rng.standard_normal((100, 1))]))[0][:, 5]
    # huge in-span part, tiny (1e-7 relative) new direction: one GS pass would leave ~1e-9 overlap
    X_new = 1e7 * Phi @ rng.standard_normal((5, 10)) + np.outer(direction, rng.standard_normal(10))
    Phi_new, added = enrich_basis(Phi, X_new, energy=1.0)
    assert added == 1
    assert np.max(np.abs(Phi_new.T @ Phi_new - np.eye(6))) < 1e-14
    assert abs(abs(Phi_new[:, 5] @ direction) - 1.0) < 1e-8


def test_empty_initial_basis_is_plain_pod() -> None:
    rng = np.random.default_rng(4)
    X = rng.standard_normal((40, 3)) @ rng.standard_normal((3, 20))
    Phi_new, added = enrich_basis(np.zeros((40, 0)), X, energy=1.0)
    assert added == 3
    assert np.max(sla.subspace_angles(Phi_new, X)) < 1e-10


def test_bad_arguments_raise() -> None:
    Phi = np.linalg.qr(np.random.default_rng(0).standard_normal((10, 2)))[0]
    with pytest.raises(ValueError):
        enrich_basis(2 * Phi, np.ones((10, 3)))  # not orthonormal
    with pytest.raises(ValueError):
        enrich_basis(Phi, np.ones((9, 3)))
    with pytest.raises(ValueError):
        enrich_basis(Phi, np.ones((10, 3)), energy=0.0)
    with pytest.raises(ValueError):
        enrich_basis(Phi, np.ones((10, 3)), max_new=0)
