"""Frequency responses on a grid and the grid H∞ error used by the ROM Agent.

G(jω) = C (jωE − A)⁻¹ B + D for dense or sparse (E, A): one (sparse) LU of jωE − A per
frequency, O(nnz·fill) each for sparse input, O(N³) dense. The grid error is
sup_ω σ̄(G(jω) − G_r(jω)), reported absolute and relative to sup_ω σ̄(G(jω)) (an estimate of
‖G‖∞ on the same grid) — docs/readings.md §2.
"""

from __future__ import annotations

import numpy as np


def log_grid(w_min: float, w_max: float, n: int = 200) -> np.ndarray:
    """n log-spaced angular frequencies in [w_min, w_max] (rad/s)."""
    if not (0 < w_min < w_max):
        raise ValueError("need 0 < w_min < w_max")
    return np.logspace(np.log10(w_min), np.log10(w_max), n)


def frequency_response(A, B, C, D=None, E=None, omegas: np.ndarray = np.array([1.0])) -> np.ndarray:
    """G(jω) for each ω: array of shape (len(omegas), p, m)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    n = A.shape[0]
    sparse = sp.issparse(A)
    Bd = B.toarray() if sp.issparse(B) else np.asarray(B, dtype=float)
    Cd = C.toarray() if sp.issparse(C) else np.asarray(C, dtype=float)
    p, m = Cd.shape[0], Bd.shape[1]
    out = np.empty((len(omegas), p, m), dtype=complex)
    if sparse:
        Es = sp.identity(n, format="csc") if E is None else sp.csc_matrix(E)
        As = sp.csc_matrix(A)
        for i, w in enumerate(omegas):
            lu = spla.splu((1j * w * Es - As).tocsc())
            out[i] = Cd @ lu.solve(Bd.astype(complex))
    else:
        Ad = np.asarray(A.toarray() if sp.issparse(A) else A, dtype=float)
        Ed = np.eye(n) if E is None else np.asarray(E.toarray() if sp.issparse(E) else E, dtype=float)
        for i, w in enumerate(omegas):
            out[i] = Cd @ np.linalg.solve(1j * w * Ed - Ad, Bd)
    if D is not None:
        out += np.asarray(D.toarray() if sp.issparse(D) else D, dtype=float)[None]
    return out


#: from this order on, a sweep of several frequencies reduces A_d once (eigenvectors or Schur form)
SCHUR_ORDER = 128
#: the largest 1-norm condition number (LAPACK's estimate) of A_d's eigenvector basis a sweep uses
MODAL_CONDITION_MAX = 1e6


def discrete_frequency_response(Ad, Bd, Cd, Dd, sample_time: float, omegas: np.ndarray, chunk: int = 256) -> np.ndarray:
    """G_d(e^{jωTs}) = C_d (e^{jωTs} I − A_d)⁻¹ B_d + D_d for each ω: shape (len(omegas), p, m).

    Small n: batched LU solves, ``chunk`` frequencies at a time (memory chunk·n² complex
    numbers), O(F n³). n ≥ :data:`SCHUR_ORDER` with F > 1, one reduction of A_d for all
    frequencies: its eigenvectors A_d = V Λ V⁻¹ when κ₁(V) ≤ :data:`MODAL_CONDITION_MAX`, then
    G = (C V)(zI − Λ)⁻¹(V⁻¹ B) + D at O(n (p + m)) per frequency (the rounding error grows
    with κ(V)·ε, so a well-conditioned basis keeps about 10 digits); otherwise the complex Schur
    form A_d = U T Uᴴ (unitary, so backward stable like the LU) and one triangular solve per
    frequency, O(n³ + F n² m) (Laub 1981's one-reduction sweep).
    """
    w = np.asarray(omegas, dtype=float).ravel()
    A = np.atleast_2d(np.asarray(Ad, dtype=float))
    B = np.asarray(Bd, dtype=float).reshape(A.shape[0], -1)
    C = np.atleast_2d(np.asarray(Cd, dtype=float))
    D = np.asarray(Dd, dtype=float).reshape(C.shape[0], B.shape[1])
    if A.shape[0] >= SCHUR_ORDER and w.size > 1:
        z = np.exp(1j * w * sample_time)
        modal = _modal_sweep(A, B, C, D, z, chunk)
        return modal if modal is not None else _schur_sweep(A, B, C, D, z)
    out = np.empty((w.size, C.shape[0], B.shape[1]), dtype=complex)
    eye = np.eye(A.shape[0])
    for start in range(0, w.size, chunk):
        z = np.exp(1j * w[start : start + chunk] * sample_time)
        X = np.linalg.solve(z[:, None, None] * eye - A, np.broadcast_to(B, (z.size,) + B.shape))
        out[start : start + chunk] = C @ X + D
    return out


def _modal_sweep(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, z: np.ndarray,
                 chunk: int) -> np.ndarray | None:
    """C V (zᵢ I − Λ)⁻¹ V⁻¹ B + D for every zᵢ, or None when κ₁(V) > :data:`MODAL_CONDITION_MAX`."""
    from scipy.linalg import lapack

    eigenvalues, V = np.linalg.eig(A)
    V = V.astype(complex, copy=False)
    lu, pivots, info = lapack.zgetrf(V)
    if info != 0:
        return None
    rcond, _ = lapack.zgecon(lu, np.abs(V).sum(axis=0).max(), norm="1")
    if not rcond * MODAL_CONDITION_MAX >= 1.0:
        return None
    VinvB, _ = lapack.zgetrs(lu, pivots, B.astype(complex))
    CV = C @ V
    out = np.empty((z.size, C.shape[0], B.shape[1]), dtype=complex)
    with np.errstate(divide="ignore", invalid="ignore"):  # z on an eigenvalue: inf, as a singular solve
        for start in range(0, z.size, chunk):
            resolvent = 1.0 / (z[start:start + chunk, None] - eigenvalues[None, :])
            out[start:start + chunk] = (CV[None] * resolvent[:, None, :]) @ VinvB + D
    return out


def _schur_sweep(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, z: np.ndarray) -> np.ndarray:
    """C (zᵢ I − A)⁻¹ B + D for every zᵢ, through A = U T Uᴴ (complex Schur)."""
    from scipy.linalg import schur, solve_triangular

    T, U = schur(A, output="complex")
    UB, CU = U.conj().T @ B, C @ U
    out = np.empty((z.size, C.shape[0], B.shape[1]), dtype=complex)
    shifted = np.empty_like(T)
    diagonal = np.diag_indices_from(T)
    for i, zi in enumerate(z):
        np.negative(T, out=shifted)
        shifted[diagonal] += zi
        out[i] = CU @ solve_triangular(shifted, UB, check_finite=False) + D
    return out


def max_singular_values(G: np.ndarray) -> np.ndarray:
    """σ̄(G(jωᵢ)) for a stack of matrices (k, p, m)."""
    return np.linalg.svd(G, compute_uv=False)[:, 0]


def grid_hinf_error(G: np.ndarray, Gr: np.ndarray) -> tuple[float, float]:
    """(sup σ̄(G − G_r), that divided by sup σ̄(G)) over the common grid."""
    err = float(np.max(max_singular_values(G - Gr)))
    norm = float(np.max(max_singular_values(G)))
    return err, err / norm if norm > 0 else np.inf
