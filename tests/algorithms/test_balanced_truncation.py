"""Balanced truncation against an independent dense reference written here."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.io as sio
import scipy.linalg as sla
import scipy.sparse as sp

from aurora_flow.algorithms.balanced_truncation import (
    balanced_truncation,
    hankel_singular_values,
    select_order,
)


def _dense(M):
    return np.asarray(M.toarray() if sp.issparse(M) else M, dtype=float)


def _load_slicot(benchmark_dir, name):
    data = sio.loadmat(benchmark_dir / f"{name}.mat")
    return data["A"], _dense(data["B"]), _dense(data["C"])


def _load_rail(benchmark_dir, n):
    base = benchmark_dir / f"rail_{n}" / f"rail_{n}_c60"
    A, E, B, C = (sio.mmread(f"{base}.{x}") for x in "AEBC")
    return sp.csr_matrix(A), _dense(B), _dense(C), sp.csr_matrix(E)


def _reference_hsv(A, B, C, E=None):
    """Independent dense HSVs: Bartels-Stewart on E^{-1}-scaled equations, eigh roots, SVD."""
    A = _dense(A)
    if E is not None:
        E = _dense(E)
        Ai, Bi = np.linalg.solve(E, A), np.linalg.solve(E, B)
        At, Ct = np.linalg.solve(E.T, A.T), np.linalg.solve(E.T, C.T)
    else:
        Ai, Bi, At, Ct = A, B, A.T, C.T
    P = sla.solve_continuous_lyapunov(Ai, -Bi @ Bi.T)
    Q = sla.solve_continuous_lyapunov(At, -Ct @ Ct.T)  # Q here is E^T Q_desc E ... see below

    def root(X):
        w, U = np.linalg.eigh((X + X.T) / 2)
        return U * np.sqrt(np.clip(w, 0, None))

    # For E != I, Q solves A^T Q E + E^T Q A + C^T C = 0 as the (A^T, C^T, E^T) controllability
    # Gramian, so the HSVs are svd(Lo^T E Lc).
    M = root(Q).T @ (root(P) if E is None else E @ root(P))
    return np.linalg.svd(M, compute_uv=False)


def _tf(A, B, C, s, E=None):
    A = _dense(A)
    E = np.eye(A.shape[0]) if E is None else _dense(E)
    return C @ np.linalg.solve(s * E - A, B)


def _rom_tf(res, s):
    return res.Cr @ np.linalg.solve(s * np.eye(res.order) - res.Ar, res.Br)


def _random_stable(n, m, p, seed):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A -= (np.linalg.eigvals(A).real.max() + rng.uniform(0.1, 1.0)) * np.eye(n)
    return A, rng.standard_normal((n, m)), rng.standard_normal((p, n))


@pytest.mark.parametrize("name", ["cdplayer", "building", "iss1r"])
def test_hsv_match_dense_reference(benchmark_dir, name):
    A, B, C = _load_slicot(benchmark_dir, name)
    ref = _reference_hsv(A, B, C)[:20]
    hsv = hankel_singular_values(A, B, C)[:20]
    np.testing.assert_allclose(hsv, ref, rtol=1e-8)
    res = balanced_truncation(A, B, C, order=10)
    assert not res.lowrank and not res.bound_is_lower_estimate
    np.testing.assert_allclose(res.hsv[:20], ref, rtol=1e-8)
    assert np.linalg.eigvals(res.Ar).real.max() < 0  # BT preserves stability


@pytest.mark.slow
def test_hsv_iss12a_dense(benchmark_dir):
    A, B, C = _load_slicot(benchmark_dir, "iss12a")
    ref = _reference_hsv(A, B, C)[:20]
    np.testing.assert_allclose(hankel_singular_values(A, B, C)[:20], ref, rtol=1e-8)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        auto = balanced_truncation(A, B, C, order=20)  # auto: ADI stalls -> dense fallback
    assert not auto.lowrank
    np.testing.assert_allclose(auto.hsv[:20], ref, rtol=1e-8)


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="LR-ADI stagnates on ISS12A: 706 lightly damped modes, Gramian numerical rank "
    "~1100/1412 at 1e-12; residual ~1e-1 after 500 steps (pyMOR's LRADI alike)",
)
def test_hsv_iss12a_lowrank(benchmark_dir):
    A, B, C = _load_slicot(benchmark_dir, "iss12a")
    ref = _reference_hsv(A, B, C)[:20]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = balanced_truncation(A, B, C, order=20, lowrank=True)
    np.testing.assert_allclose(res.hsv[:20], ref, rtol=1e-8)


@pytest.mark.slow
def test_rail_1357_lowrank_matches_dense(benchmark_dir):
    A, B, C, E = _load_rail(benchmark_dir, 1357)
    lr = balanced_truncation(A, B, C, E, order=20, lowrank=True)
    assert lr.lowrank and lr.bound_is_lower_estimate and max(lr.gramian_residuals) <= 1e-10
    ref = _reference_hsv(A, B, C, E)[:20]
    np.testing.assert_allclose(lr.hsv[:20], ref, rtol=1e-6)
    dn = balanced_truncation(A, B, C, E, order=20, lowrank=False)
    np.testing.assert_allclose(dn.hsv[:20], ref, rtol=1e-8)
    for w in (1e-5, 1e-3, 1e-1, 10.0):
        g_lr, g_dn = _rom_tf(lr, 1j * w), _rom_tf(dn, 1j * w)
        assert np.linalg.norm(g_lr - g_dn) <= 1e-6 * np.linalg.norm(g_dn)
    assert np.linalg.eigvals(lr.Ar).real.max() < 0
    np.testing.assert_allclose(lr.W.T @ (E @ lr.V), np.eye(20), atol=1e-10)


def test_rail_1357_lowrank_rom_accuracy(benchmark_dir):
    """Fast check: low-rank ROM vs the FOM's own transfer function, within the bound."""
    A, B, C, E = _load_rail(benchmark_dir, 1357)
    lr = balanced_truncation(A, B, C, E, order=20)  # auto -> low-rank (sparse, N > 800)
    assert lr.lowrank
    assert lr.hsv[0] == pytest.approx(0.19053322, rel=1e-6)  # reference from the slow test
    from scipy.sparse.linalg import spsolve

    for w in (1e-4, 1e-2, 1.0):
        g = C @ spsolve(sp.csc_matrix(1j * w * E - A), B.astype(complex))
        err = np.linalg.norm(g - _rom_tf(lr, 1j * w), 2)
        assert err <= lr.error_bound * 1.01 + 1e-12


def _sup_error(A, B, C, res, freqs):
    return max(np.linalg.norm(_tf(A, B, C, 1j * w) - _rom_tf(res, 1j * w), 2) for w in freqs)


@pytest.mark.parametrize("seed", range(5))
def test_error_bound_random(seed):
    A, B, C = _random_stable(14, 2, 3, seed)
    res = balanced_truncation(A, B, C, order=5)
    err = _sup_error(A, B, C, res, np.concatenate([[0.0], np.logspace(-3, 3, 400)]))
    assert err <= res.error_bound * (1 + 1e-8) + 1e-12
    assert err >= 0.5 * res.hsv[5]  # ||G - Gr||_inf >= sigma_{r+1}; grid may miss the peak
    assert np.linalg.eigvals(res.Ar).real.max() < 0


def test_error_bound_cdplayer(benchmark_dir):
    A, B, C = _load_slicot(benchmark_dir, "cdplayer")
    res = balanced_truncation(A, B, C, order=12)
    freqs = np.logspace(-1, 6, 700)
    err = _sup_error(A, B, C, res, freqs)
    assert err <= res.error_bound * (1 + 1e-6)


@pytest.mark.parametrize("seed", range(3))
def test_bfsr_equals_sr_and_descriptor(seed):
    A, B, C = _random_stable(16, 2, 2, seed)
    rng = np.random.default_rng(100 + seed)
    E = np.eye(16) + 0.2 * rng.standard_normal((16, 16))
    EA, EB = E @ A, E @ B  # same transfer function as (A, B, C) with E
    sr = balanced_truncation(EA, EB, C, E, order=6, method="sr")
    bf = balanced_truncation(EA, EB, C, E, order=6, method="bfsr")
    plain = balanced_truncation(A, B, C, order=6)
    np.testing.assert_allclose(sr.hsv, plain.hsv, rtol=1e-7, atol=1e-10 * plain.hsv[0])
    for res in (sr, bf):
        np.testing.assert_allclose(res.W.T @ E @ res.V, np.eye(6), atol=1e-9)
    np.testing.assert_allclose(bf.V.T @ bf.V, np.eye(6), atol=1e-12)
    for w in (0.0, 0.1, 1.0, 10.0):
        g = _rom_tf(plain, 1j * w)
        np.testing.assert_allclose(_rom_tf(sr, 1j * w), g, rtol=1e-7, atol=1e-10)
        np.testing.assert_allclose(_rom_tf(bf, 1j * w), g, rtol=1e-7, atol=1e-10)


def test_select_order():
    hsv = np.array([1.0, 0.5, 0.1, 0.01, 0.001])
    assert select_order(hsv, order=3) == 3
    assert select_order(hsv, tol=2 * 0.011 + 1e-12) == 3  # 2 (0.01 + 0.001) <= tol
    assert select_order(hsv, tol=2 * 0.011 - 1e-12) == 4
    assert select_order(hsv, rel_tol=0.25) == 2  # 2 * 0.111 <= 0.25 * sigma_1
    assert select_order(hsv, tol=10.0) == 1
    with pytest.raises(ValueError):
        select_order(hsv, order=3, tol=1e-3)
    with pytest.raises(ValueError):
        select_order(hsv, order=6)
