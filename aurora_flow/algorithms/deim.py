"""Discrete empirical interpolation method (DEIM; Chaturantabut & Sorensen 2010, "Nonlinear
model reduction via discrete empirical interpolation", SIAM J. Sci. Comput. 32(5), Alg. 1,
Lemma 3.2).

Rule: approximate a nonlinear term f ∈ ℝᴺ from m of its entries, ``f ≈ U (PᵀU)⁻¹ Pᵀ f``, where
U (N×m, orthonormal columns) is the POD basis of snapshots of f and ``P = [e_{p₁} … e_{p_m}]``
selects the interpolation indices. The indices are chosen greedily: ``p₁ = argmax |u₁|``, and
for l = 2…m, with ``c = (PᵀU_{l−1})⁻¹ Pᵀu_l`` and residual ``r = u_l − U_{l−1} c``,
``p_l = argmax |r|`` (the entry where the current interpolant of u_l is worst; r vanishes at
p₁…p_{l−1}, so the indices are distinct). The error bound (Lemma 3.2) is
``‖f − f̂‖₂ ≤ ‖(PᵀU)⁻¹‖₂ ‖(I − UUᵀ) f‖₂``: DEIM loses at most the factor ‖(PᵀU)⁻¹‖₂ against
the best approximation from span U.

Why: in a POD-Galerkin ROM of ``ẋ = A x + B u + F(x)`` the term ``Φᵀ F(Φ x̃)`` still costs
O(N) per evaluation. When F is evaluated componentwise (F_i reads a few neighbouring entries of
x), DEIM replaces it by ``Φᵀ U (PᵀU)⁻¹ · F_p(x̃)``: an r×m matrix computed once, times F at the
m indices, which needs only the rows of Φ on the stencil of those indices (the nonzero columns
of the Jacobian pattern in rows p), so a step costs O(r·m) times the stencil width, not O(N).

pyMOR's ``pymor.algorithms.ei.deim`` implements the same algorithm but is not a dependency
(aurora-flow's algorithms are numpy/scipy only); the greedy loop is a dozen lines. The POD of
the snapshots is :func:`aurora_flow.algorithms.pod.pod` (full SVD, same energy criterion).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from aurora_flow.algorithms.pod import pod

if TYPE_CHECKING:
    import scipy.sparse as sp

#: Singular values (and greedy residuals) below this fraction of the largest are exact zeros.
_RANK_RTOL = 1e-10


def _check_basis(U: np.ndarray) -> np.ndarray:
    B = np.asarray(U, dtype=float)
    if B.ndim != 2 or B.size == 0:
        raise ValueError(f"basis must be a non-empty 2-D array (N×m), got shape {B.shape}")
    if not np.all(np.isfinite(B)):
        raise ValueError("basis contains NaN or Inf")
    if B.shape[1] > B.shape[0]:
        raise ValueError(f"basis has m = {B.shape[1]} columns but only N = {B.shape[0]} rows: rank < m")
    return B


def deim_indices(U: np.ndarray) -> np.ndarray:
    """DEIM interpolation indices of a basis (Chaturantabut & Sorensen 2010, Alg. 1).

    ``p₁ = argmax |u₁|``; for l = 2…m, solve ``(PᵀU_{l−1}) c = Pᵀ u_l``, form the residual
    ``r = u_l − U_{l−1} c`` and take ``p_l = argmax |r|`` (first index on ties).

    Args:
        U: (N, m) basis with linearly independent columns (orthonormal for the error bound of
            :func:`deim_error_bound`), in the order the greedy visits them (POD order).

    Returns:
        (m,) distinct int indices p₁…p_m in selection order.

    Raises:
        ValueError: U not a finite non-empty 2-D array, or a column (numerically) in the span of
            the previous ones (``max |r| ≤ 1e-10 · max |u_l|``), i.e. rank(U) < m.

    Cost: O(N m²) for the residuals plus O(m⁴) for the m small solves.
    """
    B = _check_basis(U)
    m = B.shape[1]
    indices = np.empty(m, dtype=np.intp)
    for j in range(m):
        u = B[:, j]
        p = indices[:j]
        r = u - B[:, :j] @ np.linalg.solve(B[p, :j], u[p]) if j else u
        k = int(np.argmax(np.abs(r)))
        if not abs(r[k]) > _RANK_RTOL * np.max(np.abs(u)):
            where = "is zero" if j == 0 else f"lies in the span of columns 0..{j - 1}"
            raise ValueError(f"basis column {j} {where}: rank(U) < m = {m}")
        indices[j] = k
    return indices


@dataclass(frozen=True, eq=False)
class DEIMInterpolant:
    """DEIM interpolant ``f̂ = U (PᵀU)⁻¹ Pᵀ f`` of a nonlinear term.

    Attributes:
        indices: (m,) interpolation indices p₁…p_m (selection order).
        basis: (N, m) U, POD basis of the nonlinear snapshots (orthonormal columns).
        lu: (m, m) LU factors of ``PᵀU = U[indices]`` (``scipy.linalg.lu_factor`` layout).
        piv: (m,) pivot indices of that factorization.
        singular_values: all singular values of the snapshot matrix (descending).
        energy_captured: ``Σ_{i≤m} σᵢ² / ‖F‖_F²``.
    """

    indices: np.ndarray
    basis: np.ndarray
    lu: np.ndarray
    piv: np.ndarray
    singular_values: np.ndarray
    energy_captured: float

    @property
    def order(self) -> int:
        """m, the number of basis vectors and interpolation indices."""
        return int(self.indices.size)

    def coefficients(self, values_at_indices: np.ndarray) -> np.ndarray:
        """Coefficients ``c = (PᵀU)⁻¹ Pᵀ f`` of the interpolant in the basis U.

        Args:
            values_at_indices: (m,) or (m, K) values ``f[indices]`` (K vectors at once).

        Returns:
            (m,) or (m, K) coefficients.

        Cost: O(m² K) (triangular solves with the stored LU factors).
        """
        import scipy.linalg as sla

        v = np.asarray(values_at_indices, dtype=float)
        if v.ndim not in (1, 2) or v.shape[0] != self.order:
            raise ValueError(
                f"values_at_indices must have shape (m,) or (m, K) with m = {self.order}, got {v.shape}"
            )
        return sla.lu_solve((self.lu, self.piv), v)

    def interpolate(self, values_at_indices: np.ndarray) -> np.ndarray:
        """DEIM approximation ``f̂ = U (PᵀU)⁻¹ Pᵀ f`` on the full grid.

        Args:
            values_at_indices: (m,) or (m, K) values ``f[indices]``.

        Returns:
            (N,) or (N, K); equals f exactly when f ∈ span U.

        Cost: O(N m K + m² K).
        """
        return self.basis @ self.coefficients(values_at_indices)

    def projected(self, Phi: np.ndarray) -> np.ndarray:
        """The ROM's nonlinear-term matrix ``Φᵀ U (PᵀU)⁻¹`` (so ``Φᵀ f ≈ M f[indices]``).

        Args:
            Phi: (N, r) state projection basis.

        Returns:
            (r, m) matrix M, computed as ``((PᵀU)⁻ᵀ (UᵀΦ))ᵀ``.

        Cost: O(N r m + r m²), once per ROM; a ROM step then costs O(r m) for this product.
        """
        import scipy.linalg as sla

        P = np.asarray(Phi, dtype=float)
        if P.ndim != 2 or P.shape[0] != self.basis.shape[0]:
            raise ValueError(f"Phi must be 2-D with N = {self.basis.shape[0]} rows, got shape {P.shape}")
        return sla.lu_solve((self.lu, self.piv), self.basis.T @ P, trans=1).T


def deim(snapshots: np.ndarray, *, order: int | None = None, energy: float | None = None) -> DEIMInterpolant:
    """DEIM interpolant from snapshots ``F = [f(x_1) … f(x_K)]`` of a nonlinear term.

    U is the POD basis of F (thin SVD, :func:`aurora_flow.algorithms.pod.pod` with
    ``method="svd"``): m = ``order``, or the smallest m with ``Σ_{i≤m} σᵢ² / ‖F‖_F² ≥ energy``
    when no order is given (``energy`` is ignored when ``order`` is given). Then
    ``indices = deim_indices(U)`` and ``PᵀU`` is LU-factored.

    Args:
        snapshots: (N, K) float array, one nonlinear-term snapshot per column.
        order: m, number of DEIM basis vectors and indices, 1 ≤ m ≤ numerical rank of F.
        energy: target energy fraction in (0, 1]; used when ``order`` is None.

    Returns:
        :class:`DEIMInterpolant` with basis (N, m) and indices (m,).

    Raises:
        ValueError: malformed or all-zero snapshots, neither order nor energy given, energy
            outside (0, 1], order outside [1, min(N, K)], or m above the numerical rank of F
            (singular values ≤ 1e-10 · σ₁ count as zero): those basis vectors are rounding
            noise and make PᵀU singular.

    Cost: O(N K min(N, K)) for the SVD, plus O(N m² + m⁴) for the indices.
    """
    import scipy.linalg as sla

    res = pod(snapshots, energy=energy, order=order, method="svd")
    s = res.singular_values
    rank = int(np.sum(s > _RANK_RTOL * s[0]))
    if res.order > rank:
        raise ValueError(
            f"DEIM order m = {res.order} exceeds the numerical rank {rank} of the snapshots "
            f"(singular values <= {_RANK_RTOL:g}·σ₁ count as zero)"
        )
    indices = deim_indices(res.basis)
    lu, piv = sla.lu_factor(res.basis[indices])
    return DEIMInterpolant(
        indices=indices,
        basis=res.basis,
        lu=lu,
        piv=piv,
        singular_values=s,
        energy_captured=res.energy_captured,
    )


def deim_error_bound(interp: DEIMInterpolant, Phi: np.ndarray | None = None) -> float:
    """A-priori DEIM error constant (Chaturantabut & Sorensen 2010, Lemma 3.2).

    With ``Phi=None``: ``C = ‖(PᵀU)⁻¹‖₂ = 1/σ_min(PᵀU)``, so that for every f ∈ ℝᴺ
    ``‖f − f̂‖₂ ≤ C ‖(I − UUᵀ) f‖₂``. The bound is attained: ``I − U(PᵀU)⁻¹Pᵀ`` is an oblique
    projector annihilating span U, whose norm equals that of ``U(PᵀU)⁻¹Pᵀ``, i.e. C.

    With a state basis Phi (N, r): the constant of the ROM's projected nonlinear term,
    ``C_Φ = ‖Φᵀ − M Pᵀ‖₂`` with ``M = interp.projected(Phi)``, so that
    ``‖Φᵀ f − M f[indices]‖₂ ≤ C_Φ ‖(I − UUᵀ) f‖₂`` (also attained, the rows of ``Φᵀ − M Pᵀ``
    being orthogonal to span U); ``C_Φ ≤ C`` when Phi has orthonormal columns.

    Args:
        interp: the interpolant.
        Phi: optional (N, r) state projection basis.

    Returns:
        The constant, ≥ 1 (without Phi).

    Cost: O(m³) without Phi; O(N r (m + r)) with Phi.
    """
    import scipy.linalg as sla

    if Phi is None:
        sampled = interp.basis[interp.indices]
        return float(1.0 / sla.svdvals(sampled)[-1])
    M = interp.projected(Phi)
    G = np.asarray(Phi, dtype=float).T.copy()
    G[:, interp.indices] -= M
    return float(sla.svdvals(G)[0])


def sample_stencil(
    indices: np.ndarray,
    neighbours: Callable[[int], Iterable[int]] | sp.sparray | sp.spmatrix,
) -> np.ndarray:
    """Full-state entries needed to evaluate F at the DEIM indices.

    The sorted union over i ∈ indices of the entries x_j that F_i depends on: the columns of the
    stored entries (explicit zeros included) in rows ``indices`` of the Jacobian pattern,
    or the union of ``neighbours(i)`` when a callable is given. Build the pattern from the
    structure of F (for ``F(x) = −D (x∘x/2)``, that of D), not from a Jacobian evaluated at one
    state: its entries can vanish there (and scipy's sparse products drop them). A ROM
    evaluates F at the indices from ``x[stencil] = Φ[stencil] x̃`` alone.

    Args:
        indices: (m,) DEIM indices.
        neighbours: (N, N) scipy.sparse Jacobian pattern of F, or a callable mapping an index i
            to the state indices F_i reads.

    Returns:
        (s,) sorted distinct int array, s ≤ m × stencil width.

    Raises:
        ValueError: indices not a 1-D integer array, indices outside the pattern's rows, or a
            negative or non-integer state index from the callable.
        TypeError: neighbours neither sparse nor callable.

    Cost: O(m w log(m w)) for stencil width w, plus O(nnz) once to convert a non-CSR pattern.
    """
    import scipy.sparse as sp

    idx = np.asarray(indices)
    if idx.ndim != 1 or not (idx.size == 0 or np.issubdtype(idx.dtype, np.integer)):
        raise ValueError(f"indices must be a 1-D integer array, got shape {idx.shape}, dtype {idx.dtype}")
    if sp.issparse(neighbours):
        J = sp.csr_array(neighbours)
        if idx.size and (idx.min() < 0 or idx.max() >= J.shape[0]):
            raise ValueError(f"indices must lie in [0, {J.shape[0]}), the rows of the Jacobian pattern")
        cols = [J.indices[J.indptr[i] : J.indptr[i + 1]] for i in idx]
    elif callable(neighbours):
        cols = [np.asarray(list(neighbours(int(i)))) for i in idx]
        for i, c in zip(idx, cols):
            if c.size and (not np.issubdtype(c.dtype, np.integer) or c.min() < 0):
                raise ValueError(f"neighbours({int(i)}) must return non-negative integers, got {c!r}")
    else:
        raise TypeError(
            f"neighbours must be a scipy.sparse pattern or a callable, got {type(neighbours).__name__}"
        )
    if not cols:
        return np.empty(0, dtype=np.intp)
    return np.unique(np.concatenate([np.asarray(c, dtype=np.intp) for c in cols]))
