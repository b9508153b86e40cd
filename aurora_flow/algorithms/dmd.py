"""Dynamic mode decomposition with control (DMDc; Proctor, Brunton & Kutz 2016, "Dynamic mode
decomposition with control", SIAM J. Appl. Dyn. Syst. 15(1), Sec. 3.3, unknown B).

Hand-written: pydmd's DMDc would do, but it is not a dependency and aurora-flow's algorithms
are numpy/scipy only; the method is two truncated SVDs and a few products.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aurora_flow.algorithms.pod import energy_order
from aurora_flow.algorithms.subspace import rank_threshold

#: Singular values below this fraction of σ₁ are treated as exact zeros (noise-free data).
_RANK_RTOL = 1e-10


@dataclass(frozen=True, eq=False)
class DMDcResult:
    """Reduced DMDc model ``x̃_{k+1} = Ar_d x̃_k + Br_d u_k`` with ``x ≈ basis · x̃``.

    Attributes:
        basis: (N, r) Û, leading left singular vectors of X' (the projection basis).
        Ar_d: (r, r) discrete-time reduced state matrix Ã.
        Br_d: (r, m) discrete-time reduced input matrix B̃.
        eigenvalues: (r,) eigenvalues of Ã (complex in general).
        modes: (N, r) exact DMD modes (complex in general).
        order: p, truncation rank of Ω = [X; U].
        output_order: r, truncation rank of X'.
    """

    basis: np.ndarray
    Ar_d: np.ndarray
    Br_d: np.ndarray
    eigenvalues: np.ndarray
    modes: np.ndarray
    order: int
    output_order: int


def _truncation(s: np.ndarray, shape: tuple[int, int], energy: float, fixed: int | None, name: str) -> int:
    """Rank by energy criterion (or fixed), never above the numerical rank (rtol 1e-10)."""
    numerical = int(np.sum(s > rank_threshold(shape, s[0], noise_level=0.0, rtol=_RANK_RTOL)))
    if fixed is not None:
        if not 1 <= fixed <= s.size:
            raise ValueError(f"{name} must lie in [1, {s.size}], got {fixed!r}")
        if fixed > numerical:
            raise ValueError(f"{name}={fixed} exceeds the numerical rank {numerical} of the data")
        return int(fixed)
    return min(energy_order(s, energy), numerical)


def dmdc(
    X: np.ndarray,
    U: np.ndarray,
    Xnext: np.ndarray | None = None,
    *,
    energy: float = 0.999,
    order: int | None = None,
    output_order: int | None = None,
) -> DMDcResult:
    """DMD with control: fit ``X' ≈ A X + B U`` and return it in reduced coordinates.

    Equations (Proctor et al. 2016, Eqs. (3.10)–(3.13)):
        ``Ω = [X; U] ≈ Ũ Σ̃ Ṽᵀ`` truncated to rank p, ``Ũ = [U₁; U₂]`` (N and m rows);
        ``X' ≈ Û Σ̂ V̂ᵀ`` truncated to rank r;
        ``Ã = Ûᵀ X' Ṽ Σ̃⁻¹ U₁ᵀ Û``,  ``B̃ = Ûᵀ X' Ṽ Σ̃⁻¹ U₂ᵀ``;
        ``Ã W = W Λ``, exact modes ``Φ = X' Ṽ Σ̃⁻¹ U₁ᵀ Û W``.
    p and r follow the energy criterion on each SVD unless ``order``/``output_order`` fix
    them; neither exceeds the numerical rank (σᵢ > 1e-10 σ₁) and r ≤ p is not imposed.

    Args:
        X: (N, K) states x_k as columns; with ``Xnext=None`` it is the trajectory
            x_0 … x_K and X[:, :-1] → X[:, 1:] is used.
        U: (m, K) inputs u_k (a 1-D array is a single input). With ``Xnext=None``, U may
            have X.shape[1] − 1 columns or X.shape[1] (the last is then unused).
        Xnext: optional (N, K) successors x_{k+1}.
        energy: energy fraction in (0, 1] for both truncations.
        order: fixed p (rank of Ω).
        output_order: fixed r (rank of X').

    Returns:
        :class:`DMDcResult`.

    Cost: O((N + m) K min(N + m, K)) for the two SVDs, O(N K p) for the products, O(r³) eig.
    """
    X_ = np.asarray(X, dtype=float)
    U_ = np.asarray(U, dtype=float)
    if U_.ndim == 1:
        U_ = U_[None, :]
    if X_.ndim != 2 or U_.ndim != 2:
        raise ValueError(f"X must be N×K and U m×K, got shapes {X_.shape} and {U_.shape}")
    if Xnext is None:
        if X_.shape[1] < 2:
            raise ValueError("a trajectory X needs at least two columns")
        K = X_.shape[1] - 1
        if U_.shape[1] not in (K, K + 1):
            raise ValueError(f"U must have {K} or {K + 1} columns for a trajectory of {K + 1} states")
        X0, X1, U_ = X_[:, :-1], X_[:, 1:], U_[:, :K]
    else:
        X0, X1 = X_, np.asarray(Xnext, dtype=float)
        if X1.shape != X0.shape or U_.shape[1] != X0.shape[1]:
            raise ValueError(
                f"X, Xnext must share shape N×K and U be m×K; got {X0.shape}, {X1.shape}, {U_.shape}"
            )
    if not (np.all(np.isfinite(X0)) and np.all(np.isfinite(X1)) and np.all(np.isfinite(U_))):
        raise ValueError("DMDc data contain NaN or Inf")
    if not 0.0 < energy <= 1.0:
        raise ValueError(f"energy must lie in (0, 1], got {energy!r}")
    N = X0.shape[0]
    Omega = np.vstack([X0, U_])
    Ut, st, Vth = np.linalg.svd(Omega, full_matrices=False)
    if st[0] == 0 or not np.any(X1):
        raise ValueError("DMDc data are all zero")
    p = _truncation(st, Omega.shape, energy, order, "order")
    Uh, sh, _ = np.linalg.svd(X1, full_matrices=False)
    r = _truncation(sh, X1.shape, energy, output_order, "output_order")
    Ut, st, Vt = Ut[:, :p], st[:p], Vth[:p].T
    U1, U2 = Ut[:N], Ut[N:]
    Uh = Uh[:, :r]
    G = (X1 @ Vt) / st  # X' Ṽ Σ̃⁻¹, N×p
    GU1 = G @ (U1.T @ Uh)  # X' Ṽ Σ̃⁻¹ U₁ᵀ Û, N×r
    Ar = Uh.T @ GU1
    Br = Uh.T @ (G @ U2.T)
    eigenvalues, W = np.linalg.eig(Ar)
    return DMDcResult(
        basis=Uh,
        Ar_d=Ar,
        Br_d=Br,
        eigenvalues=eigenvalues,
        modes=GU1 @ W,
        order=p,
        output_order=r,
    )
