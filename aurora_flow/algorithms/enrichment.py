"""Basis enrichment for the C1 response (paper, "Condition 1 Response (Subspace Enrichment)").

``Φ_new = orth([Φ, Φ_Δ])`` with ``Φ_Δ`` the POD of the part of the new snapshots orthogonal to
span(Φ). Hand-written because the old basis must stay untouched as the leading columns (the
ROM operators and controller built on it remain meaningful), which a generic incremental SVD
does not promise; the numerics are projections, :func:`aurora_flow.algorithms.pod.pod` and QR.
"""

from __future__ import annotations

import numpy as np

from aurora_flow.algorithms.pod import pod

#: Tolerated deviation of ΦᵀΦ from I for an input basis.
_ORTHONORMALITY_TOL = 1e-8


def _project_out(Phi: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """``(I − ΦΦᵀ) Y`` by classical Gram–Schmidt applied twice ("twice is enough", Giraud et
    al. 2005), so the result is orthogonal to span(Φ) to working precision. Cost: O(N r K)."""
    for _ in range(2):
        Y = Y - Phi @ (Phi.T @ Y)
    return Y


def enrich_basis(
    basis: np.ndarray,
    new_snapshots: np.ndarray,
    *,
    energy: float = 0.995,
    max_new: int | None = None,
    tol: float = 1e-10,
) -> tuple[np.ndarray, int]:
    """Enrich an orthonormal basis with the new snapshots' directions outside its span.

    Equations (paper, Condition 1 Response):
        ``X⊥ = (I − ΦΦᵀ) X_new`` (two Gram–Schmidt passes),
        ``Φ_Δ = POD(X⊥)`` with the energy criterion on the energy of ``X⊥``,
        ``Φ_new = [Φ, orth((I − ΦΦᵀ) Φ_Δ)]`` (re-orthogonalized, then QR).

    Directions whose singular value in ``X⊥`` is ≤ ``tol · ‖X_new‖_F`` are rounding residue
    and never added; if ``‖X⊥‖_F ≤ tol · ‖X_new‖_F`` the basis is returned unchanged.

    Args:
        basis: (N, r) orthonormal columns (r may be 0).
        new_snapshots: (N, K) recent snapshots (a 1-D array is one snapshot).
        energy: energy fraction of ``X⊥`` to capture, in (0, 1].
        max_new: optional cap on the number of added modes (≥ 1).
        tol: relative tolerance for "already in the span", ≥ 0.

    Returns:
        ``(Φ_new, n_added)``: Φ_new is (N, r + n_added) with orthonormal columns and
        ``Φ_new[:, :r] == basis``.

    Raises:
        ValueError: shape mismatch, non-orthonormal basis, bad energy/max_new/tol.

    Cost: O(N r K) for the projections plus O(N K²) for the POD of X⊥.
    """
    Phi = np.asarray(basis, dtype=float)
    X = np.asarray(new_snapshots, dtype=float)
    if X.ndim == 1:
        X = X[:, None]
    if Phi.ndim != 2 or X.ndim != 2 or X.size == 0:
        raise ValueError(f"basis must be N×r and new_snapshots N×K, got {Phi.shape} and {X.shape}")
    N, r = Phi.shape
    if X.shape[0] != N:
        raise ValueError(f"basis has {N} rows but new_snapshots have {X.shape[0]}")
    if not np.all(np.isfinite(X)):
        raise ValueError("new_snapshots contain NaN or Inf")
    if r and np.max(np.abs(Phi.T @ Phi - np.eye(r))) > _ORTHONORMALITY_TOL:
        raise ValueError("basis must have orthonormal columns (ΦᵀΦ = I)")
    if not 0.0 < energy <= 1.0:
        raise ValueError(f"energy must lie in (0, 1], got {energy!r}")
    if max_new is not None and max_new < 1:
        raise ValueError(f"max_new must be ≥ 1, got {max_new!r}")
    if tol < 0:
        raise ValueError(f"tol must be non-negative, got {tol!r}")
    if r >= N:
        return Phi.copy(), 0

    residual = _project_out(Phi, X)
    norm_x = np.linalg.norm(X)
    if not norm_x > 0 or np.linalg.norm(residual) <= tol * norm_x:
        return Phi.copy(), 0

    cap = N - r if max_new is None else min(int(max_new), N - r)
    delta = pod(residual, energy=energy, method="svd", max_rank=min(cap, min(residual.shape)))
    keep = int(np.sum(delta.singular_values[: delta.order] > tol * norm_x))
    if keep == 0:
        return Phi.copy(), 0
    Q, _ = np.linalg.qr(_project_out(Phi, delta.basis[:, :keep]))
    return np.hstack([Phi, Q]), keep
