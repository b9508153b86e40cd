"""Lyapunov balanced truncation of ``E x' = A x + B u, y = C x`` (D = 0), dense or low-rank.

Square-root method (Laub, Heath, Paige, Ward 1987; Tombs, Postlethwaite 1987) and the
balancing-free square-root method (Varga 1991), applied to Gramian factors from
:mod:`aurora_flow.algorithms.lyapunov` -- dense Bartels--Stewart for small N, low-rank ADI for
large sparse N (Benner, Li, Penzl 2008; Antoulas 2005, Sec. 7.3 and 7.6), and the decoupled
block-pair solver for (A, E) block diagonal with 1 x 1 / 2 x 2 blocks (modal form), whose
Gramians need not be low rank (lightly damped structures such as ISS 12A).

Why hand-written: python-control / slycot offer dense BT only (no descriptor E, no sparse
low-rank path); pyMOR has both but is a whole framework and an optional dependency here.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from aurora_flow.algorithms.lyapunov import (
    block_diagonal_structure,
    dense_gramian_factor,
    lradi,
    modal_gramian_factor,
)
from aurora_flow.algorithms.projection import petrov_galerkin

if TYPE_CHECKING:
    from aurora_flow.algorithms.lyapunov import Matrix

#: Auto mode uses the dense solver up to this order (or for dense input of any size).
DENSE_MAX_ORDER = 800
#: Auto mode falls back to the dense solver when low-rank ADI does not converge, up to this order.
DENSE_FALLBACK_ORDER = 3000


@dataclass(frozen=True)
class BTResult:
    """Reduced model ``Er xr' = Ar xr + Br u, y = Cr xr`` from the oblique projection (V, W).

    V, W: N x r with W^T E V = I, so ``Er`` is the identity and is returned as None.
    Ar = W^T A V (r x r), Br = W^T B (r x m), Cr = C V (p x r).
    hsv: all computed Hankel singular values, descending (with low-rank factors only
    min(rank Lc, rank Lo) of them, approximating the leading ones).
    error_bound: 2 sum_{i>r} hsv_i (H-infinity bound of Glover / Enns) from the computed hsv.
    bound_is_lower_estimate: True when the factors are truncated-rank (low-rank ADI), so the
    tail of uncomputed HSVs is missing and the bound is only an estimate from below.
    gramian_residuals: final relative ADI residuals (controllability, observability) for the
    low-rank path, None for the dense path.
    gramian_solver: ``"dense"`` (Bartels--Stewart), ``"lowrank_adi"`` or ``"modal"``
    (:func:`~aurora_flow.algorithms.lyapunov.modal_gramian_factor`, exact dense Gramians).
    """

    V: np.ndarray
    W: np.ndarray
    Ar: np.ndarray
    Br: np.ndarray
    Cr: np.ndarray
    Er: np.ndarray | None
    hsv: np.ndarray
    order: int
    error_bound: float
    method: str
    lowrank: bool
    bound_is_lower_estimate: bool
    gramian_residuals: tuple[float, float] | None
    gramian_solver: str = "dense"


def _dense_io(B: Matrix, C: Matrix) -> tuple[np.ndarray, np.ndarray]:
    import scipy.sparse as sp

    Bd = B.toarray() if sp.issparse(B) else np.asarray(B)
    Cd = C.toarray() if sp.issparse(C) else np.asarray(C)
    Bd = np.asarray(Bd, dtype=float).reshape(Bd.shape[0], -1)
    Cd = np.asarray(Cd, dtype=float).reshape(-1, Bd.shape[0])
    return Bd, Cd


def _hankel_svd(Lc: np.ndarray, Lo: np.ndarray, E: Matrix | None):
    """SVD of Lo^T E Lc = U diag(s) Vh: s are the Hankel singular values sqrt(eig(P E^T Q E))."""
    import scipy.linalg as sla

    M = Lo.T @ (Lc if E is None else E @ Lc)
    return sla.svd(M, full_matrices=False, lapack_driver="gesvd")


def hankel_singular_values(A: Matrix, B: Matrix, C: Matrix, E: Matrix | None = None) -> np.ndarray:
    """Dense reference HSVs sigma_i = sqrt(lambda_i(P E^T Q E)), descending.

    P, Q: controllability / observability Gramians, ``A P E^T + E P A^T + B B^T = 0``,
    ``A^T Q E + E^T Q A + C^T C = 0`` (dense Bartels--Stewart, :func:`dense_gramian_factor`),
    sigma = svd(Lo^T E Lc). A, E: N x N; B: N x m; C: p x N. Cost O(N^3) time, O(N^2) memory.
    """
    Bd, Cd = _dense_io(B, C)
    Lc = dense_gramian_factor(A, Bd, E)
    Lo = dense_gramian_factor(A, Cd, E, trans=True)
    return _hankel_svd(Lc, Lo, E)[1]


def select_order(
    hsv: np.ndarray,
    *,
    order: int | None = None,
    tol: float | None = None,
    rel_tol: float | None = None,
    pair_rtol: float = 0.0,
) -> int:
    """Reduced order r from descending Hankel singular values; give exactly one criterion.

    order: r itself (checked 1 <= r <= number of positive hsv).
    tol: smallest r with ``2 sum_{i>r} sigma_i <= tol`` (absolute H-infinity error bound).
    rel_tol: smallest r with ``2 sum_{i>r} sigma_i <= rel_tol * sigma_1``; since
    ``||G||_inf >= sigma_1`` this bounds the relative error ||G - Gr||_inf / ||G||_inf.
    pair_rtol (tolerance criteria only): while sigma_{r+1} >= (1 - pair_rtol) sigma_r, r grows by
    one, so a near-degenerate pair (the two HSVs of one lightly damped mode) is not split --
    splitting one leaves a stable but spuriously slow real pole. Cost O(len(hsv)).
    """
    if sum(x is not None for x in (order, tol, rel_tol)) != 1:
        raise ValueError("give exactly one of order, tol, rel_tol")
    s = np.asarray(hsv, dtype=float)
    positive = int(np.count_nonzero(s > 0))
    if order is not None:
        if not 1 <= order <= positive:
            raise ValueError(f"order must be in [1, {positive}] (positive HSVs), got {order}")
        return int(order)
    bound = tol if tol is not None else rel_tol * s[0]
    tails = 2.0 * np.concatenate([np.cumsum(s[::-1])[::-1], [0.0]])  # tails[r] = 2 sum_{i>=r}
    r = min(max(int(np.argmax(tails <= bound)), 1), positive)
    while r < positive and s[r] >= (1.0 - pair_rtol) * s[r - 1]:
        r += 1
    return r


def balanced_truncation(
    A: Matrix,
    B: Matrix,
    C: Matrix,
    E: Matrix | None = None,
    *,
    order: int | None = None,
    tol: float | None = None,
    rel_tol: float | None = None,
    method: str = "sr",
    lowrank: bool | None = None,
    adi_tol: float = 1e-10,
    adi_maxiter: int = 500,
    pair_rtol: float = 0.0,
) -> BTResult:
    """Balanced truncation: Gramian factors P = Lc Lc^T, Q = Lo Lo^T, SVD Lo^T E Lc = U S V^T.

    method ``"sr"`` (square root): V = Lc V1 S1^{-1/2}, W = Lo U1 S1^{-1/2} (balanced ROM).
    method ``"bfsr"`` (balancing-free square root, Varga): X = orth(Lc V1), Y = orth(Lo U1),
    V = X, W = Y (X^T E^T Y)^{-1}; same transfer function, better-conditioned bases.
    In both W^T E V = I and the ROM is (W^T A V, W^T B, C V), stable when the FOM is.

    lowrank: None = auto: the modal block-pair solver when (A, E) is block diagonal with blocks
    <= 2 under a permutation (:func:`~aurora_flow.algorithms.lyapunov.block_diagonal_structure`,
    O(N^2) Lyapunov solves instead of O(N^3)), else low-rank ADI for sparse A with
    N > DENSE_MAX_ORDER, else dense;
    in auto mode a non-converged ADI with N <= DENSE_FALLBACK_ORDER falls back to dense (with a
    RuntimeWarning; ``BTResult.lowrank`` tells which path produced the result);
    True = :func:`lradi` factors (tolerance ``adi_tol``, at most ``adi_maxiter`` steps; a
    RuntimeWarning when ADI does not converge); False = dense Bartels--Stewart.
    Order: one of order / tol / rel_tol (with ``pair_rtol``), see :func:`select_order`.

    Shapes: A, E N x N (dense or scipy.sparse), B N x m, C p x N; D is taken as 0.
    Cost: dense O(N^3); modal O(N^2) solves + two eigh and one SVD of N x N (O(N^3), small
    constants); low-rank O(ADI) + O(N k^2) for the SVD/projection, k = factor rank.
    """
    import scipy.linalg as sla
    import scipy.sparse as sp

    if method not in ("sr", "bfsr"):
        raise ValueError(f"method must be 'sr' or 'bfsr', got {method!r}")
    Bd, Cd = _dense_io(B, C)
    n = Bd.shape[0]
    auto = lowrank is None
    structure = block_diagonal_structure(A, E) if auto else None
    if auto:
        lowrank = structure is None and sp.issparse(A) and n > DENSE_MAX_ORDER
    residuals = None
    if lowrank:
        rc = lradi(A, Bd, E, tol=adi_tol, maxiter=adi_maxiter)
        ro = lradi(A, Cd, E, trans=True, tol=adi_tol, maxiter=adi_maxiter)
        failed = [(name, res) for name, res in (("controllability", rc), ("observability", ro))
                  if not res.converged]
        fallback = auto and bool(failed) and n <= DENSE_FALLBACK_ORDER
        for name, res in failed:
            warnings.warn(
                f"low-rank ADI ({name}) stopped at relative residual "
                f"{res.residual_norms[-1]:.2e} > {adi_tol:.1e} after {res.iterations} steps; "
                + ("falling back to the dense solver" if fallback
                   else "HSVs and ROM are approximate"),
                RuntimeWarning,
                stacklevel=2,
            )
        lowrank = not fallback
    if lowrank:
        Lc, Lo = rc.Z, ro.Z
        residuals = (float(rc.residual_norms[-1]), float(ro.residual_norms[-1]))
        solver = "lowrank_adi"
    elif structure is not None:
        Lc = modal_gramian_factor(A, Bd, E, structure=structure)
        Lo = modal_gramian_factor(A, Cd, E, trans=True, structure=structure)
        solver = "modal"
    else:
        Lc = dense_gramian_factor(A, Bd, E)
        Lo = dense_gramian_factor(A, Cd, E, trans=True)
        solver = "dense"

    U, s, Vh = _hankel_svd(Lc, Lo, E)
    r = select_order(s, order=order, tol=tol, rel_tol=rel_tol, pair_rtol=pair_rtol)
    Vr = Lc @ Vh[:r].T
    Wr = Lo @ U[:, :r]
    if method == "sr":
        scale = 1.0 / np.sqrt(s[:r])
        Vr *= scale
        Wr *= scale
    else:
        Vr = sla.qr(Vr, mode="economic")[0]
        Wr = sla.qr(Wr, mode="economic")[0]
        EV = Vr if E is None else E @ Vr
        Wr = sla.solve(Wr.T @ EV, Wr.T).T  # W <- Y (Y^T E X)^{-T}, so W^T E V = I
    Ar, Br, Cr, _ = petrov_galerkin(A, Bd, Cd, Vr, Wr)  # Wᵀ E V = I: E_r = I
    return BTResult(
        V=Vr,
        W=Wr,
        Ar=Ar,
        Br=Br,
        Cr=Cr,
        Er=None,
        hsv=s,
        order=r,
        error_bound=float(2.0 * s[r:].sum()),
        method=method,
        lowrank=bool(lowrank),
        bound_is_lower_estimate=bool(lowrank),
        gramian_residuals=residuals,
        gramian_solver=solver,
    )
