"""Dense Gramian factors and low-rank ADI against scipy's dense Lyapunov solver."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp

from aurora_flow.algorithms.lyapunov import dense_gramian_factor, lradi, penzl_select


def _stable_pencil(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A -= (np.abs(np.linalg.eigvals(A).real).max() + 1.0) * np.eye(n)
    E = np.eye(n) + 0.1 * rng.standard_normal((n, n))
    return E @ A, E  # E^{-1} (E A) = A stable


def _reference_x(A, B, E=None):
    """Dense X of A X E^T + E X A^T + B B^T = 0 via the E^{-1} transformation (independent)."""
    A = A.toarray() if sp.issparse(A) else A
    if E is None:
        return sla.solve_continuous_lyapunov(A, -B @ B.T)
    E = E.toarray() if sp.issparse(E) else E
    F = np.linalg.solve(E, A)
    G = np.linalg.solve(E, B)
    return sla.solve_continuous_lyapunov(F, -G @ G.T)


def test_dense_factor_solves_both_equations():
    A, E = _stable_pencil(25, 0)
    rng = np.random.default_rng(1)
    B = rng.standard_normal((25, 2))
    C = rng.standard_normal((3, 25))
    L = dense_gramian_factor(A, B, E)
    P = L @ L.T
    res = A @ P @ E.T + E @ P @ A.T + B @ B.T
    assert np.linalg.norm(res) <= 1e-10 * np.linalg.norm(B @ B.T)
    K = dense_gramian_factor(A, C, E, trans=True)
    Q = K @ K.T
    res = A.T @ Q @ E + E.T @ Q @ A + C.T @ C
    assert np.linalg.norm(res) <= 1e-10 * np.linalg.norm(C.T @ C)
    assert np.linalg.eigvalsh(P).min() > -1e-12 * np.linalg.norm(P)


def _heat_1d(n: int):
    """FEM 1D heat: symmetric negative definite stiffness A, SPD mass E (real spectrum)."""
    h = 1.0 / (n + 1)
    A = sp.diags([np.ones(n - 1), -2 * np.ones(n), np.ones(n - 1)], [-1, 0, 1]) / h
    E = sp.diags([np.ones(n - 1), 4 * np.ones(n), np.ones(n - 1)], [-1, 0, 1]) * (h / 6)
    B = np.zeros((n, 2))
    B[0, 0] = 1.0
    B[n // 3 : n // 2, 1] = 1.0
    return sp.csr_matrix(A), sp.csr_matrix(E), B


def _lightly_damped_modal(n_modes: int, seed: int):
    """Sparse 2x2-block modal A (complex poles, damping 2-10 %) plus weak coupling."""
    rng = np.random.default_rng(seed)
    w = np.sort(rng.uniform(0.5, 20.0, n_modes))
    z = rng.uniform(0.02, 0.1, n_modes)
    blocks = [np.array([[0.0, wi], [-wi, -2 * zi * wi]]) for wi, zi in zip(w, z)]
    A = sp.block_diag(blocks, format="csr")
    B = rng.standard_normal((2 * n_modes, 2))
    return A, B


def test_lradi_real_shifts_matches_dense_solution():
    A, E, B = _heat_1d(300)
    res = lradi(A, B, E, tol=1e-12)
    assert res.converged and np.all(res.shifts.imag == 0)
    X = _reference_x(A, B, E)
    Xlr = res.Z @ res.Z.T
    assert np.linalg.norm(Xlr - X, 2) <= 1e-9 * np.linalg.norm(X, 2)
    assert res.Z.shape[1] < 300 // 2  # genuinely low rank
    # the reported residual is the true one
    Ad, Ed = A.toarray(), E.toarray()
    R = Ad @ Xlr @ Ed.T + Ed @ Xlr @ Ad.T + B @ B.T
    true_rel = np.linalg.norm(R, 2) / np.linalg.norm(B.T @ B, 2)
    assert true_rel == pytest.approx(res.residual_norms[-1], rel=1e-3, abs=1e-14)


def test_lradi_complex_shifts_real_factor():
    A, B = _lightly_damped_modal(40, 3)
    for strategy in ("auto", "projection"):
        res = lradi(A, B, tol=1e-11, maxiter=2000, shifts=strategy)
        assert res.converged, strategy
        assert np.any(res.shifts.imag != 0)
        assert res.Z.dtype == np.float64
        X = _reference_x(A, B)
        assert np.linalg.norm(res.Z @ res.Z.T - X, 2) <= 1e-8 * np.linalg.norm(X, 2)


def test_lradi_observability_transpose_convention():
    A, B = _lightly_damped_modal(20, 4)
    A = A + sp.random(40, 40, density=0.05, random_state=5) * 0.01
    C = np.random.default_rng(6).standard_normal((3, 40))
    res = lradi(A, C, trans=True, tol=1e-12, maxiter=2000)
    Q = sla.solve_continuous_lyapunov(A.toarray().T, -C.T @ C)
    assert np.linalg.norm(res.Z @ res.Z.T - Q, 2) <= 1e-9 * np.linalg.norm(Q, 2)


def test_lradi_given_shift_pair_and_validation():
    A, B = _lightly_damped_modal(10, 7)
    eig = np.linalg.eigvals(A.toarray())
    # the exact poles as shifts annihilate every mode in one sweep (a complex double step
    # with p kills the mode at conj(p)), so this checks the real-arithmetic pair step exactly
    res = lradi(A, B, shifts=eig, tol=1e-13, maxiter=400)
    assert res.converged and res.iterations == 10 and res.factorizations == 10
    assert np.all(res.shifts.imag > 0) and res.Z.shape[1] == 10 * 2 * B.shape[1]
    part = lradi(A, B, shifts=eig[np.argsort(np.abs(eig))][:6], tol=1e-13, maxiter=60)
    assert not part.converged and part.factorizations == 3  # 3 pairs, LUs reused cyclically
    with pytest.raises(ValueError):
        lradi(A, B, shifts=np.array([-1.0 + 1.0j]))  # conjugate missing
    with pytest.raises(ValueError):
        lradi(A, B, shifts=np.array([0.5]))  # unstable


def test_penzl_select_prefers_spread_shifts():
    ritz = -np.logspace(-3, 3, 200)
    chosen = penzl_select(ritz + 0j, 8)
    assert 8 <= len(chosen) <= 9
    assert chosen.real.min() < -1e2 and chosen.real.max() > -1e-1  # covers the whole range


# --------------------------------------------------------------------------- block-diagonal (modal)


def _permuted_blocks(seed: int):
    """Random stable 1x1 / 2x2 blocks (lightly damped pairs), block-diagonal E, random permutation."""
    from scipy.linalg import block_diag

    rng = np.random.default_rng(seed)
    blocks, eblocks = [], []
    for k in range(14):
        if k % 3 == 0:
            blocks.append(np.array([[-rng.uniform(0.1, 2.0)]]))
        else:
            w = rng.uniform(1.0, 20.0)
            blocks.append(np.array([[-0.01 * w, w], [-1.3 * w, -0.02 * w]]))
        eblocks.append(np.eye(blocks[-1].shape[0]) + 0.1 * rng.standard_normal(blocks[-1].shape))
    A, E = block_diag(*blocks), block_diag(*eblocks)
    perm = rng.permutation(A.shape[0])
    return A[np.ix_(perm, perm)], E[np.ix_(perm, perm)], rng


@pytest.mark.parametrize("seed", range(3))
def test_block_diagonal_lyapunov_matches_dense(seed):
    from aurora_flow.algorithms.lyapunov import block_diagonal_lyapunov, block_diagonal_structure, modal_gramian_factor

    A, E, rng = _permuted_blocks(seed)
    n = A.shape[0]
    B, C = rng.standard_normal((n, 2)), rng.standard_normal((3, n))
    structure = block_diagonal_structure(sp.csr_matrix(A), E)
    assert structure is not None and set(structure.sizes) == {1, 2}
    X = block_diagonal_lyapunov(sp.csr_matrix(A), B, sp.csr_matrix(E))
    ref = _reference_x(A, B, E)
    np.testing.assert_allclose(X, ref, rtol=0, atol=1e-10 * np.abs(ref).max())
    Q = block_diagonal_lyapunov(A, C, E, trans=True)
    refq = _reference_x(A.T, C.T, E.T)
    np.testing.assert_allclose(Q, refq, rtol=0, atol=1e-10 * np.abs(refq).max())
    L = modal_gramian_factor(A, B)
    ref0 = sla.solve_continuous_lyapunov(A, -B @ B.T)
    np.testing.assert_allclose(L @ L.T, ref0, rtol=0, atol=1e-10 * np.abs(ref0).max())


def test_block_structure_detection():
    from aurora_flow.algorithms.lyapunov import block_diagonal_lyapunov, block_diagonal_structure

    A, _, _ = _modal_or_coupled()
    assert block_diagonal_structure(A) is not None
    coupled = A + sp.eye(A.shape[0], k=2)  # couples neighbouring blocks
    assert block_diagonal_structure(coupled) is None
    with pytest.raises(ValueError):
        block_diagonal_lyapunov(coupled, np.ones((A.shape[0], 1)))


def _modal_or_coupled():
    A, B = _lightly_damped_modal(10, 0)
    return A, B, None


@pytest.mark.parametrize("name", ["cdplayer", "iss1r"])
def test_modal_gramians_of_benchmarks(benchmark_dir, name):
    import scipy.io as sio

    from aurora_flow.algorithms.lyapunov import block_diagonal_lyapunov, block_diagonal_structure

    mats = sio.loadmat(benchmark_dir / f"{name}.mat")
    A = sp.csr_matrix(mats["A"])
    B = np.asarray(sp.csr_matrix(mats["B"]).toarray())
    assert block_diagonal_structure(A) is not None  # permuted 2x2 modal / [q; q'] form
    X = block_diagonal_lyapunov(A, B)
    ref = sla.solve_continuous_lyapunov(A.toarray(), -B @ B.T)
    assert np.linalg.norm(X - ref) <= 1e-10 * np.linalg.norm(ref)
