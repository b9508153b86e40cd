"""The doubling DARE solver against scipy's QZ solver, its convergence near the unit circle, and
its fallback."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from aurora_flow.algorithms import riccati
from aurora_flow.algorithms.riccati import dare_residual, solve_dare


def _modal(n: int, rng: np.random.Generator, damping: tuple[float, float]) -> np.ndarray:
    """Block-diagonal rotations e^{−ζω}R(ω): lightly damped oscillators, as modal ROMs are."""
    blocks = []
    for _ in range(n // 2):
        w, z = rng.uniform(1e-3, 0.5), rng.uniform(*damping)
        c, s = np.cos(w), np.sin(w)
        blocks.append(np.exp(-z * w) * np.array([[c, -s], [s, c]]))
    return sla.block_diag(*blocks)


def _no_qz(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args, **kwargs):
        raise AssertionError("the QZ fallback ran")

    monkeypatch.setattr(sla, "solve_discrete_are", refuse)


@pytest.mark.parametrize("cross", [False, True])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_doubling_equals_qz_on_random_systems(cross: bool, seed: int, monkeypatch) -> None:
    rng = np.random.default_rng(seed)
    n, m = 12, 3
    A = rng.standard_normal((n, n))
    A *= 1.3 / np.abs(np.linalg.eigvals(A)).max()  # open-loop unstable
    B = rng.standard_normal((n, m))
    F = rng.standard_normal((n + m, n + m))
    W = F @ F.T + 0.1 * np.eye(n + m)  # joint weight [[Q, S], [Sᵀ, R]] ≻ 0
    Q, R, S = W[:n, :n], W[n:, n:], (W[:n, n:] if cross else None)
    X_qz = sla.solve_discrete_are(A, B, Q, R, s=S)
    _no_qz(monkeypatch)
    X = solve_dare(A, B, Q, R, S)
    np.testing.assert_allclose(X, X_qz, rtol=1e-8, atol=1e-10 * np.abs(X_qz).max())
    assert dare_residual(A, B, Q, R, X, S) <= 1e-11
    K = np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A + (0 if S is None else S.T))
    assert np.abs(np.linalg.eigvals(A - B @ K)).max() < 1.0


def test_doubling_converges_on_a_lightly_damped_modal_system(monkeypatch) -> None:
    rng = np.random.default_rng(3)
    n = 80
    A = _modal(n, rng, (1e-5, 1e-3))
    B = rng.standard_normal((n, 2))
    Q, R = np.eye(n), np.eye(2)
    X_qz = sla.solve_discrete_are(A, B, Q, R)
    _no_qz(monkeypatch)
    X = solve_dare(A, B, Q, R)
    assert np.linalg.norm(X - X_qz, 1) <= 1e-8 * np.linalg.norm(X_qz, 1)
    assert dare_residual(A, B, Q, R, X) <= riccati.RESIDUAL_TOL


def test_falls_back_to_qz_when_the_doubling_does_not_converge(monkeypatch) -> None:
    rng = np.random.default_rng(4)
    n = 10
    A = _modal(n, rng, (1e-4, 1e-3))
    B, Q, R = rng.standard_normal((n, 1)), np.eye(n), np.eye(1)
    calls = []
    qz = sla.solve_discrete_are
    monkeypatch.setattr(sla, "solve_discrete_are", lambda *a, **k: (calls.append(1), qz(*a, **k))[1])
    monkeypatch.setattr(riccati, "MAX_DOUBLINGS", 2)  # far too few near the unit circle
    X = solve_dare(A, B, Q, R)
    assert calls == [1]
    np.testing.assert_array_equal(X, 0.5 * (qz(A, B, Q, R) + qz(A, B, Q, R).T))


def test_no_stabilizing_solution_raises_from_the_fallback() -> None:
    A = np.diag([1.5, 0.5])  # the unstable mode is not reachable from B
    B = np.array([[0.0], [1.0]])
    with pytest.raises((np.linalg.LinAlgError, ValueError)):
        solve_dare(A, B, np.eye(2), np.eye(1))


def test_an_unstable_mode_invisible_to_q_gets_the_stabilizing_solution() -> None:
    # (A, Q) not detectable: the doubling converges to X = 0 on the unstable mode, which is not
    # stabilizing; the stabilizing solution p = a² − 1 exists and comes from the QZ solve.
    X = solve_dare(np.diag([1.5, 0.5]), np.eye(2), np.diag([0.0, 1.0]), np.eye(2))
    assert X[0, 0] == pytest.approx(1.5**2 - 1.0)
