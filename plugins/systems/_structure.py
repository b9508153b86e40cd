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
- *Dominant modes*: those whose own two-state realization has a Hankel singular value ≥
  ``DOMINANT_FRACTION`` = ½ of the largest. For lightly damped, well separated modes these
  are close to the full system's leading Hankel singular values (each mode a near-equal pair;
  Gawronski), so a balanced ROM keeps them; their stiffness and damping are the parameters
  whose drift stays in its span.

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


# --------------------------------------------------------------------------- dominant modes

DOMINANT_FRACTION = 0.5


def _mode_hsv(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> float:
    """The largest Hankel singular value of one mode's own two-state realization."""
    import scipy.linalg as sla

    P = sla.solve_continuous_lyapunov(A, -B @ B.T)
    Q = sla.solve_continuous_lyapunov(A.T, -C.T @ C)
    return float(np.sqrt(np.abs(np.linalg.eigvals(P @ Q)).max()))


def dominant(hsv: np.ndarray, fraction: float = DOMINANT_FRACTION) -> np.ndarray:
    """Indices of the modes whose own Hankel singular value is ≥ ``fraction`` of the largest."""
    return np.flatnonzero(hsv >= fraction * hsv.max())


def first_order_modal_terms(A: Matrix, B: Matrix, C: Matrix,
                            fraction: float = DOMINANT_FRACTION) -> dict[str, tuple[AffineTerm, ...]]:
    """Exact affine terms of the dominant modes' stiffness k_i → s·k_i and damping d_i → s·d_i
    for A = [[0, I], [L, R]] with modal damping: L = V Λ V⁻¹ (Λ = −diag ω_i²), R = V Δ V⁻¹, and
    L → L + (s − 1) V_S Λ_S (V⁻¹)_S, R → R + (s − 1) V_S Δ_S (V⁻¹)_S over the dominant set S
    (:func:`dominant` on each mode's realization on (q_i, q̇_i)). Mode shapes, masses and every
    other mode are unchanged, so a trajectory's change stays in the dominant modes' invariant
    subspace. Raises unless −M⁻¹K has a real negative spectrum and R is diagonal in its modes."""
    import scipy.sparse as sp

    L, R, Bl = (dense(M) for M in first_order_blocks(A, B))
    n = L.shape[0] // 2
    lam, V = np.linalg.eig(L[n:, :n])
    if np.abs(lam.imag).max() > 1e-9 * np.abs(lam).max() or lam.real.max() >= 0.0:
        raise ValueError("−M⁻¹K has no real negative spectrum: not a structural stiffness")
    lam, V = lam.real, V.real
    W = np.linalg.inv(V)
    R_modal = W @ R[n:, n:] @ V
    delta = np.diag(R_modal)
    if np.abs(R_modal - np.diag(delta)).max() > 1e-6 * np.abs(delta).max():
        raise ValueError("the damping is not modal (V⁻¹ M⁻¹D V not diagonal)")
    Cd, b_modal = dense(C), W @ Bl[n:]
    hsv = np.array([_mode_hsv(np.array([[0.0, 1.0], [lam[i], delta[i]]]), np.vstack([np.zeros_like(b_modal[i]), b_modal[i]]),
                              np.column_stack([Cd[:, :n] @ V[:, i], Cd[:, n:] @ V[:, i]])) for i in range(n)])
    S = dominant(hsv, fraction)

    def lower_block(rows: slice, cols: slice, modal: np.ndarray) -> sp.csr_matrix:
        op = sp.lil_matrix(L.shape)
        op[rows, cols] = (V[:, S] * modal[S]) @ W[S]
        return op.tocsr()

    return {"modal_stiffness": (AffineTerm("A", "linear", lower_block(slice(n, None), slice(None, n), lam)),),
            "modal_damping": (AffineTerm("A", "linear", lower_block(slice(n, None), slice(n, None), delta)),)}


def modal_form_terms(A: Matrix, B: Matrix, C: Matrix, form: str,
                     fraction: float = DOMINANT_FRACTION) -> dict[str, tuple[AffineTerm, ...]]:
    """Affine terms of the dominant modes' stiffness k_i → s·k_i and damping d_i → s·d_i for a
    real modal form of 2×2 blocks (:func:`modal_split`). ``modal_scaled`` [[0, ω], [−ω, −c]] on
    (ω₀q, q̇): the entry −ω² q = −ω x₁ scales by s under stiffness, −c = −d/m under damping
    (both exact). ``modal_complex`` [[σ, −ω_d], [ω_d, σ]]: stiffness takes ω_d → √s ω_d and the
    mode's B rows by 1/√s (residue ∝ 1/(m ω_d)), damping σ → s σ; exact in Re λ, O(ζ²) in ω_d,
    as the mass and damping terms of that form."""
    import scipy.sparse as sp

    Bd, Cd = dense(B), dense(C)
    diag, off = modal_split(A)
    coo = off.tocoo()  # A's entries from its diagonal and its pairs: no dense copy of A
    a = {(i, j): v for i, j, v in zip(coo.row, coo.col, coo.data)} | {(i, i): v for i, v in enumerate(diag.diagonal())}
    pairs = sorted({(min(i, j), max(i, j)) for i, j in zip(coo.row, coo.col)})
    hsv = np.array([_mode_hsv(np.array([[a[i, i], a[i, j]], [a[j, i], a[j, j]]]), Bd[[i, j]], Cd[:, [i, j]])
                    for i, j in pairs])
    S = [pairs[k] for k in dominant(hsv, fraction)]
    stiff, damp, b_op = sp.lil_matrix(A.shape), sp.lil_matrix(A.shape), np.zeros_like(Bd)
    for i, j in S:
        if form == "modal_scaled":
            lower, upper = (i, j) if a[i, j] < 0.0 else (j, i)  # the q̇ row holds −ω
            stiff[lower, upper] = a[lower, upper]
            damp[lower, lower] = a[lower, lower]
        elif form == "modal_complex":
            stiff[i, j], stiff[j, i] = a[i, j], a[j, i]
            damp[i, i], damp[j, j] = a[i, i], a[j, j]
            b_op[[i, j]] = Bd[[i, j]]
        else:
            raise ValueError(f"unknown modal form {form!r}")
    if form == "modal_scaled":
        stiffness: tuple[AffineTerm, ...] = (AffineTerm("A", "linear", stiff.tocsr()),)
    else:
        stiffness = (AffineTerm("A", "sqrt", stiff.tocsr()), AffineTerm("B", "inv_sqrt", b_op))
    return {"modal_stiffness": stiffness, "modal_damping": (AffineTerm("A", "linear", damp.tocsr()),)}
