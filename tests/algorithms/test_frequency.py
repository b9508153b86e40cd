"""Discrete frequency sweeps: the one-reduction paths (eigenvectors, Schur) equal the per-frequency LU solve.

What is checked: on a non-normal, lightly damped discrete system (a rotated chain of 2×2
oscillators at damping 0.5 % plus a strictly upper-triangular coupling) of order above
``SCHUR_ORDER``, with frequencies placed on its resonances, the eigenvector sweep and the Schur
sweep each agree with the dense LU solve of every (zI − A) to 1e-10 relative; a basis whose
condition number passes ``MODAL_CONDITION_MAX`` (a near-Jordan chain) takes the Schur path and
still agrees; a single frequency takes the LU path.
"""

from __future__ import annotations

import numpy as np
import pytest

from aurora_flow.algorithms import frequency


def _lightly_damped(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    Ts, omegas = 0.01, np.sort(rng.uniform(1.0, 100.0, n // 2))
    blocks = np.zeros((n, n))
    for i, w in enumerate(omegas):
        sigma = 0.005 * w
        blocks[2 * i:2 * i + 2, 2 * i:2 * i + 2] = np.exp(-sigma * Ts) * np.array(
            [[np.cos(w * Ts), np.sin(w * Ts)], [-np.sin(w * Ts), np.cos(w * Ts)]])
    coupling = 0.01 * np.triu(rng.standard_normal((n, n)), k=2)
    T = np.linalg.qr(rng.standard_normal((n, n)))[0]
    A = T @ (blocks + coupling) @ T.T
    return A, rng.standard_normal((n, 3)), rng.standard_normal((2, n)), np.zeros((2, 3)), omegas


def _lu_sweep(monkeypatch, *system, grid):
    with monkeypatch.context() as patch:
        patch.setattr(frequency, "SCHUR_ORDER", 10**9)
        return frequency.discrete_frequency_response(*system, 0.01, grid)


@pytest.mark.parametrize("path", ["eigenvectors", "schur"])
def test_the_one_reduction_sweeps_equal_the_lu_solves_on_a_lightly_damped_non_normal_system(monkeypatch, path):
    n = frequency.SCHUR_ORDER + 22
    A, B, C, D, resonances = _lightly_damped(n, seed=3)
    grid = np.concatenate([np.logspace(-2, 2.5, 300), resonances])
    if path == "schur":
        monkeypatch.setattr(frequency, "_modal_sweep", lambda *args: None)
    else:
        monkeypatch.setattr(frequency, "_schur_sweep", None)  # would raise if it were called
    swept = frequency.discrete_frequency_response(A, B, C, D, 0.01, grid)
    lu = _lu_sweep(monkeypatch, A, B, C, D, grid=grid)
    assert np.max(np.abs(swept - lu)) <= 1e-10 * np.max(np.abs(lu))
    assert np.max(np.abs(lu)) > 100 * np.median(np.abs(lu))  # the resonances are on the grid


def test_an_ill_conditioned_eigenvector_basis_takes_the_schur_path(monkeypatch):
    n = frequency.SCHUR_ORDER + 8  # a chain of nearly equal poles coupled along the superdiagonal
    rng = np.random.default_rng(5)
    A = np.diag(0.9 + 1e-3 * rng.random(n)) + 0.05 * np.eye(n, k=1)
    B, C, D = rng.standard_normal((n, 2)), rng.standard_normal((2, n)), np.zeros((2, 2))
    assert np.linalg.cond(np.linalg.eig(A)[1]) > 1e3 * frequency.MODAL_CONDITION_MAX
    calls = []
    schur_sweep = frequency._schur_sweep
    monkeypatch.setattr(frequency, "_schur_sweep", lambda *args: calls.append(1) or schur_sweep(*args))
    grid = np.logspace(-1, 2, 50)
    swept = frequency.discrete_frequency_response(A, B, C, D, 0.01, grid)
    assert calls == [1]
    lu = _lu_sweep(monkeypatch, A, B, C, D, grid=grid)
    assert np.max(np.abs(swept - lu)) <= 1e-10 * np.max(np.abs(lu))


def test_a_single_frequency_is_solved_directly(monkeypatch):
    A, B, C, D, _ = _lightly_damped(frequency.SCHUR_ORDER + 2, seed=4)
    monkeypatch.setattr(frequency, "_schur_sweep", None)  # would raise if it were called
    G = frequency.discrete_frequency_response(A, B, C, D, 0.01, [3.0])
    z = np.exp(3j * 0.01)
    np.testing.assert_allclose(G[0], C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) + D, rtol=1e-12)
