"""DEIM: greedy indices by hand, exactness on span U, the Lemma 3.2 bound on the paper's example,
the ROM matrix Φᵀ U (PᵀU)⁻¹, the evaluation stencil, and argument errors."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from aurora_flow.algorithms.deim import deim, deim_error_bound, deim_indices, sample_stencil

# Chaturantabut & Sorensen 2010, Sec. 3.3.1: f(x; μ) on x ∈ [−1, 1], μ ∈ [1, π].
_X = np.linspace(-1.0, 1.0, 100)


def _paper_family(mu: np.ndarray) -> np.ndarray:
    x = _X[:, None]
    return (1 - x) * np.cos(3 * np.pi * mu[None, :] * (x + 1)) * np.exp(-(1 + x) * mu[None, :])


def _train_and_test() -> tuple[np.ndarray, np.ndarray]:
    train = _paper_family(np.linspace(1.0, np.pi, 51))
    held_out = _paper_family(np.random.default_rng(0).uniform(1.0, np.pi, 40))
    return train, held_out


def _low_rank(N: int, K: int, rank: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.standard_normal((N, rank)) @ (2.0 ** -np.arange(rank) * rng.standard_normal((K, rank))).T


def test_greedy_indices_match_hand_computation() -> None:
    # u1 = [1,2,2,4]/5 → p1 = 3. u2 = [2,2,1,-2]/√13 (ties |u2| at 0, 1, 3): c = u2[3]/u1[3],
    # r = u2 − c u1 = [2.5, 3, 2, 0]/√13 → p2 = 1. u3 = [2,-3,2,0]/√17 (argmax |u3| = 1, taken):
    # solving on rows {3, 1} gives r = [4.5, 0, 4, 0]/√17 → p3 = 0.
    U = np.column_stack(
        [
            np.array([1.0, 2.0, 2.0, 4.0]) / 5.0,
            np.array([2.0, 2.0, 1.0, -2.0]) / np.sqrt(13.0),
            np.array([2.0, -3.0, 2.0, 0.0]) / np.sqrt(17.0),
        ]
    )
    np.testing.assert_allclose(U.T @ U, np.eye(3), atol=1e-15)
    idx = deim_indices(U)
    assert idx.tolist() == [3, 1, 0]
    assert np.issubdtype(idx.dtype, np.integer)
    assert deim_indices(U[:, :2]).tolist() == [3, 1]


def test_indices_distinct_and_sampled_matrix_nonsingular() -> None:
    rng = np.random.default_rng(1)
    U, _ = np.linalg.qr(rng.standard_normal((200, 30)))
    idx = deim_indices(U)
    assert idx.shape == (30,)
    assert np.unique(idx).size == 30
    assert idx.min() >= 0 and idx.max() < 200
    # each pick is the argmax of the residual of column l against the first l picks
    for j in range(1, 30):
        p = idx[:j]
        r = U[:, j] - U[:, :j] @ np.linalg.solve(U[p, :j], U[p, j])
        assert idx[j] == np.argmax(np.abs(r))
    # a square orthonormal basis is sampled everywhere
    Q, _ = np.linalg.qr(rng.standard_normal((12, 12)))
    assert sorted(deim_indices(Q).tolist()) == list(range(12))


def test_interpolation_exact_on_span() -> None:
    F = _low_rank(150, 40, 8)
    interp = deim(F, order=8)
    U = interp.basis
    assert U.shape == (150, 8) and interp.indices.shape == (8,) and interp.order == 8
    np.testing.assert_allclose(U.T @ U, np.eye(8), atol=1e-12)
    rng = np.random.default_rng(2)
    C = rng.standard_normal((8, 5))
    G = U @ C
    np.testing.assert_allclose(interp.coefficients(G[interp.indices]), C, atol=1e-10)
    np.testing.assert_allclose(interp.interpolate(G[interp.indices]), G, atol=1e-10)
    f = F[:, 7]  # a snapshot itself, 1-D
    np.testing.assert_allclose(interp.interpolate(f[interp.indices]), f, atol=1e-10 * np.abs(f).max())
    # outside span U the interpolant differs from f (the test above is not vacuous)
    g = rng.standard_normal(150)
    assert np.linalg.norm(interp.interpolate(g[interp.indices]) - g) > 0.1 * np.linalg.norm(g)


def test_paper_example_error_decreases_and_obeys_bound() -> None:
    train, held_out = _train_and_test()
    errors = []
    for m in (2, 4, 6, 8, 10, 12, 14, 16, 18, 20):
        interp = deim(train, order=m)
        U, idx = interp.basis, interp.indices
        bound = deim_error_bound(interp)
        np.testing.assert_allclose(bound, np.linalg.norm(np.linalg.inv(U[idx]), 2), rtol=1e-10)
        assert bound >= 1.0 - 1e-12
        approx = interp.interpolate(held_out[idx])
        deim_err = np.linalg.norm(held_out - approx, axis=0)
        pod_err = np.linalg.norm(held_out - U @ (U.T @ held_out), axis=0)
        # UUᵀf is the best approximation from span U, and Lemma 3.2 caps DEIM's loss against it
        assert np.all(pod_err <= deim_err * (1 + 1e-10) + 1e-14)
        assert np.all(deim_err <= bound * pod_err * (1 + 1e-10) + 1e-14)
        errors.append(np.max(deim_err / np.linalg.norm(held_out, axis=0)))
    assert np.all(np.diff(errors) < 0), errors
    assert errors[0] > 0.1 and errors[-1] < 1e-4, errors


def test_bound_is_attained() -> None:
    train, _ = _train_and_test()
    interp = deim(train, order=10)
    U, idx = interp.basis, interp.indices
    N = U.shape[0]
    P = np.eye(N)[:, idx]
    oblique = np.eye(N) - U @ np.linalg.solve(P.T @ U, P.T)  # f ↦ f − f̂, dense
    w = np.linalg.svd(oblique)[2][0]  # worst-case direction
    lhs = np.linalg.norm(w - interp.interpolate(w[idx]))
    rhs = np.linalg.norm(w - U @ (U.T @ w))
    np.testing.assert_allclose(lhs / rhs, deim_error_bound(interp), rtol=1e-8)


def test_projected_matrix_and_its_bound() -> None:
    train, held_out = _train_and_test()
    interp = deim(train, order=12)
    U, idx = interp.basis, interp.indices
    rng = np.random.default_rng(3)
    Phi, _ = np.linalg.qr(rng.standard_normal((100, 5)))
    M = interp.projected(Phi)
    assert M.shape == (5, 12)
    np.testing.assert_allclose(M, Phi.T @ U @ np.linalg.inv(U[idx]), rtol=1e-10, atol=1e-12)
    # on span U the ROM term is exact: Φᵀ f = M f[indices]
    f = U @ rng.standard_normal(12)
    np.testing.assert_allclose(M @ f[idx], Phi.T @ f, atol=1e-10)
    # projected-error constant: dense ‖Φᵀ(I − U(PᵀU)⁻¹Pᵀ)‖₂, bounded by ‖(PᵀU)⁻¹‖₂, and valid
    P = np.eye(100)[:, idx]
    dense = np.linalg.norm(Phi.T @ (np.eye(100) - U @ np.linalg.solve(P.T @ U, P.T)), 2)
    c_phi = deim_error_bound(interp, Phi)
    np.testing.assert_allclose(c_phi, dense, rtol=1e-10)
    assert c_phi <= deim_error_bound(interp) * (1 + 1e-12)
    lhs = np.linalg.norm(Phi.T @ held_out - M @ held_out[idx], axis=0)
    rhs = np.linalg.norm(held_out - U @ (U.T @ held_out), axis=0)
    assert np.all(lhs <= c_phi * rhs * (1 + 1e-10) + 1e-14)


def test_energy_truncation_and_singular_values() -> None:
    train, _ = _train_and_test()
    s = np.linalg.svd(train, compute_uv=False)
    frac = np.cumsum(s**2) / np.sum(s**2)
    interp = deim(train, energy=0.999)
    m = int(np.searchsorted(frac, 0.999)) + 1  # smallest m with frac[m-1] ≥ 0.999
    assert interp.order == m and frac[m - 2] < 0.999 <= frac[m - 1]
    assert interp.energy_captured == pytest.approx(frac[m - 1], rel=1e-12)
    np.testing.assert_allclose(interp.singular_values, s, rtol=1e-10, atol=1e-12 * s[0])
    assert deim(_low_rank(60, 30, 4), energy=1.0).order == 4


def test_sample_stencil_tridiagonal() -> None:
    N = 10
    pattern = sp.diags_array([np.ones(N - 1), np.ones(N), np.ones(N - 1)], offsets=[-1, 0, 1], format="csr")
    idx = np.array([4, 0, 9, 5])
    expected = [0, 1, 3, 4, 5, 6, 8, 9]
    assert sample_stencil(idx, pattern).tolist() == expected
    assert sample_stencil(idx, pattern.tocoo()).tolist() == expected
    assert sample_stencil(idx, lambda i: range(max(i - 1, 0), min(i + 2, N))).tolist() == expected
    # explicit zeros in the pattern still mark a dependence
    zeros = sp.csr_array((np.zeros(pattern.nnz), pattern.indices, pattern.indptr), shape=(N, N))
    assert sample_stencil(idx, zeros).tolist() == expected
    # periodic first-difference pattern: wraps instead of clipping
    periodic = sp.lil_array((N, N))
    for i in range(N):
        periodic[i, i] = periodic[i, (i - 1) % N] = 1.0
    assert sample_stencil(np.array([0, 6]), periodic).tolist() == [0, 5, 6, 9]


def test_stencil_suffices_to_evaluate_burgers_term() -> None:
    # F(x) = −D (x∘x/2), D central differences: F at the DEIM indices needs x on the stencil only.
    N, h = 60, 1.0 / 61
    D = sp.diags_array([-np.ones(N - 1), np.ones(N - 1)], offsets=[-1, 1], format="csr") / (2 * h)

    def F(x: np.ndarray) -> np.ndarray:
        return -(D @ (x * x / 2))

    grid = np.linspace(h, 1 - h, N)
    states = [a * np.sin(np.pi * grid) + 0.3 * np.sin(3 * np.pi * a * grid) for a in np.linspace(0.5, 2, 30)]
    snaps = np.column_stack([F(x) for x in states])
    interp = deim(snaps, order=6)
    stencil = sample_stencil(interp.indices, D)
    x = np.random.default_rng(4).standard_normal(N)
    x_s = np.zeros(N)
    x_s[stencil] = x[stencil]
    np.testing.assert_allclose(F(x_s)[interp.indices], F(x)[interp.indices], rtol=1e-13)
    # and every stencil entry is needed (D has a zero diagonal, so the index itself may not be)
    for j in stencil:
        x_drop = x_s.copy()
        x_drop[j] = 0.0
        assert not np.allclose(F(x_drop)[interp.indices], F(x)[interp.indices])


def test_errors() -> None:
    F = _low_rank(50, 20, 3)
    with pytest.raises(ValueError, match="numerical rank 3"):
        deim(F, order=5)
    with pytest.raises(ValueError, match="2-D"):
        deim(np.ones(5), order=1)
    with pytest.raises(ValueError, match="2-D"):
        deim(np.ones((2, 3, 4)), order=1)
    for bad in (0.0, -0.1, 1.5):
        with pytest.raises(ValueError, match="energy"):
            deim(F, energy=bad)
    with pytest.raises(ValueError, match="energy"):
        deim(F)
    with pytest.raises(ValueError, match="2-D"):
        deim_indices(np.ones(4))
    U = np.linalg.qr(np.random.default_rng(5).standard_normal((20, 3)))[0]
    with pytest.raises(ValueError, match="span of columns 0..2"):
        deim_indices(np.column_stack([U, U[:, 0] - 2 * U[:, 2]]))
    with pytest.raises(ValueError, match="rank"):
        deim_indices(np.ones((2, 3)))
    interp = deim(_low_rank(50, 20, 4), order=4)
    with pytest.raises(ValueError, match="m = 4"):
        interp.coefficients(np.ones(3))
    with pytest.raises(ValueError, match="N = 50"):
        interp.projected(np.ones((49, 2)))
    pattern = sp.eye_array(10, format="csr")
    with pytest.raises(ValueError, match="rows"):
        sample_stencil(np.array([10]), pattern)
    with pytest.raises(ValueError, match="integer"):
        sample_stencil(np.array([1.5]), pattern)
    with pytest.raises(ValueError, match="non-negative"):
        sample_stencil(np.array([0]), lambda i: [i - 1, i])
    with pytest.raises(TypeError, match="sparse"):
        sample_stencil(np.array([0]), np.eye(10))
