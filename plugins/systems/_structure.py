"""Shared helpers of the data-backed system plugins: time scales, sample time, input limits
and the affine parameter terms of mechanical state-space forms.

Rules (documented once here, used by every benchmark plugin):

- *Relevant poles.* Modal decomposition x = V z; pole i contributes the residue matrix
  Rᵢ = (C vᵢ)(wᵢᴴ B) (wᵢᴴ the left eigenvectors, WᴴV = I; for E ẋ = A x + B u the E-scaled
  ones). Its weight is ‖Rᵢ‖₂ / |Re λᵢ| (the peak of |Rᵢ/(jω − λᵢ)|). A pole is *relevant*
  when its weight is ≥ ``REL_TOL`` = 1e-3 of the largest weight.
- τ_dom = 1 / min |Re λ| and τ_fast = 1 / max |λ| over the relevant poles (a pole that does
  not show in the input-output behaviour does not set a time scale; e.g. the CD player's
  slowest pole, Re λ = −0.024, has weight 1e-7 of the largest).
- Default sample time: the largest 1-2-5 value ≤ 2π τ_fast / 20 (f_s ≥ 20 f_max).
- Input limits: ``LIMIT_MARGIN`` × the largest input a least-squares steady state needs to
  hold unit outputs at the benchmark's reference frequency ω_ref (``G(jω_ref) u = 1``),
  rounded up to a 1-2-5 value.

Computing poles of N = 1412 densely takes ~10 s, so the benchmark plugins store the time
constants (computed with :func:`time_scales` from the published files; the tests recompute
them) instead of computing them on every build.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from aurora_flow.contracts import AffineTerm

if TYPE_CHECKING:
    import scipy.sparse as sp

    from aurora_flow.contracts import Matrix

REL_TOL = 1e-3
LIMIT_MARGIN = 3.0


def dense(M: Matrix) -> np.ndarray:
    import scipy.sparse as sp

    return M.toarray() if sp.issparse(M) else np.asarray(M, dtype=float)


def time_scales(A: Matrix, B: Matrix, C: Matrix, E: Matrix | None = None, rel_tol: float = REL_TOL) -> tuple[float, float]:
    """(τ_dom, τ_fast) over the relevant poles (module docstring). Dense eig: O(N³)."""
    import scipy.linalg as sla

    Ad, Bd, Cd = dense(A), dense(B), dense(C)
    if E is None:
        lam, V = np.linalg.eig(Ad)
        W_B = np.linalg.solve(V, Bd)  # rows wᵢᴴ B
    else:
        Ed = dense(E)
        lam, V = sla.eig(Ad, Ed)
        W_B = np.linalg.solve(Ed @ V, Bd)
    CV = Cd @ V
    weight = np.array([np.linalg.norm(np.outer(CV[:, i], W_B[i]), 2) for i in range(lam.size)]) / np.abs(lam.real)
    keep = weight >= rel_tol * weight.max()
    return float(1.0 / np.abs(lam.real[keep]).min()), float(1.0 / np.abs(lam[keep]).max())


def nice_floor(x: float) -> float:
    """Largest value 1, 2 or 5 × 10^k not above ``x``."""
    k = math.floor(math.log10(x))
    for mant in (5.0, 2.0, 1.0):
        if mant * 10.0**k <= x * (1 + 1e-12):
            return mant * 10.0**k
    return 10.0**k


def nice_ceil(x: float) -> float:
    """Smallest value 1, 2 or 5 × 10^k not below ``x``."""
    k = math.floor(math.log10(x))
    for mant in (1.0, 2.0, 5.0, 10.0):
        if mant * 10.0**k >= x * (1 - 1e-12):
            return mant * 10.0**k
    return 10.0 ** (k + 1)


def default_sample_time(tau_fast: float, factor: float = 20.0) -> float:
    """Largest 1-2-5 sample time with f_s ≥ ``factor`` · f_max, f_max = 1/(2π τ_fast)."""
    return nice_floor(2.0 * math.pi * tau_fast / factor)


def input_limit(A: Matrix, B: Matrix, C: Matrix, E: Matrix | None, omega: float) -> float:
    """``LIMIT_MARGIN`` · max|u| with G(jω) u = 1 (least squares), rounded up; one sparse LU."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    n = A.shape[0]
    Es = sp.identity(n, format="csc") if E is None else sp.csc_matrix(E)
    M = (1j * omega * Es - sp.csc_matrix(A)).tocsc()
    X = spla.splu(M).solve(dense(B).astype(complex))
    G = np.asarray(sp.csr_matrix(C) @ X)
    u = np.linalg.lstsq(G, np.ones(G.shape[0], dtype=complex), rcond=None)[0]
    return nice_ceil(LIMIT_MARGIN * float(np.abs(u).max()))


# --------------------------------------------------------------------------- parameter terms


def first_order_blocks(A: Matrix, B: Matrix) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
    """For A = [[0, I], [L, R]] (x = [q; q̇], L = −M⁻¹K, R = −M⁻¹D) and B = [0; M⁻¹F]:
    the N×N embeddings of L and R and the lower part of B. Raises if A is not of that form."""
    import scipy.sparse as sp

    A = sp.csr_matrix(A)
    n = A.shape[0] // 2
    upper = A[:n]
    if A.shape[0] != 2 * n or abs(upper - sp.hstack([sp.csr_matrix((n, n)), sp.identity(n)])).max() > 0:
        raise ValueError("A is not of the first-order form [[0, I], [L, R]]")
    lower = sp.lil_matrix(A.shape)
    lower[n:, :n] = A[n:, :n]
    right = sp.lil_matrix(A.shape)
    right[n:, n:] = A[n:, n:]
    Bd = sp.csr_matrix(B)
    if Bd[:n].nnz:
        raise ValueError("B acts on the position states; expected B = [0; M⁻¹F]")
    return lower.tocsr(), right.tocsr(), Bd


def first_order_terms(A: Matrix, B: Matrix) -> dict[str, tuple[AffineTerm, ...]]:
    """Exact affine terms of a uniform mass, damping and stiffness scaling (M → sM, …) for the
    form of :func:`first_order_blocks`: mass scales L, R and B's lower part by 1/s
    (``inverse``), damping scales R by s, stiffness scales L by s (``linear``)."""
    import scipy.sparse as sp

    L, R, Bl = first_order_blocks(A, B)
    Bop = Bl.toarray() if not sp.issparse(B) else Bl
    return {
        "mass": (AffineTerm("A", "inverse", L), AffineTerm("A", "inverse", R), AffineTerm("B", "inverse", Bop)),
        "damping": (AffineTerm("A", "linear", R),),
        "stiffness": (AffineTerm("A", "linear", L),),
    }


def modal_split(A: Matrix) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """A = Σ + Ω for a real modal form: Σ the diagonal (damping part), Ω the rest, which must
    pair states (each row and column at most one off-diagonal entry, Ω antisymmetric)."""
    import scipy.sparse as sp

    A = sp.csr_matrix(A)
    diag = sp.diags(A.diagonal()).tocsr()
    off = (A - diag).tocsr()
    off.eliminate_zeros()
    if off.nnz and (np.diff(off.indptr).max() > 1 or abs(off + off.T).max() > 1e-12 * abs(off).max()):
        raise ValueError("A is not a real modal form of 2×2 blocks")
    return diag, off
