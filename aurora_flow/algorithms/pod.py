"""Proper orthogonal decomposition (POD) of snapshot matrices.

The SVD itself is LAPACK's (``numpy.linalg.svd``, divide and conquer); what is written here is
the truncation rule (energy criterion or fixed order), argument checking, and a compact
randomized SVD (Halko, Martinsson & Tropp 2011, "Finding structure with randomness", SIAM Rev.
53(2), Alg. 4.4 + 5.1). A randomized SVD exists in scikit-learn, but aurora-flow's algorithms
are numpy/scipy only, and the energy criterion needs the exact total energy ``‖X‖_F²`` beside
the leading singular values, which the ~20 lines below give directly.

The thin SVD of an N×K matrix with K ≪ N costs O(N K²) (LAPACK reduces by QR first), which is
the cost of the method of snapshots without squaring the condition number, so no separate
method-of-snapshots path is kept.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

#: ``method="auto"`` switches to the randomized SVD when min(N, K) exceeds this.
RANDOMIZED_MIN_DIM = 1000
#: Relative slack in the energy comparison, absorbing rounding in the cumulative sums.
_ENERGY_SLACK = 1e-12


@dataclass(frozen=True, eq=False)
class PODResult:
    """Truncated POD of a snapshot matrix.

    Attributes:
        basis: (N, r) POD modes, orthonormal columns, ordered by decreasing singular value.
        singular_values: all singular values computed (descending; min(N, K) of them for the
            full SVD, the rank of the sketch for the randomized SVD).
        order: r, the number of modes kept.
        energy_captured: ``Σ_{i≤r} σᵢ² / ‖X‖_F²`` (the denominator is exact in both methods).
    """

    basis: np.ndarray
    singular_values: np.ndarray
    order: int
    energy_captured: float


def energy_order(singular_values: np.ndarray, energy: float, *, total_energy: float | None = None) -> int:
    """Smallest r with ``Σ_{i≤r} σᵢ² ≥ energy · E_tot`` (the POD energy criterion).

    Args:
        singular_values: (q,) non-negative singular values in descending order.
        energy: target fraction in (0, 1].
        total_energy: ``E_tot``; defaults to ``Σ σᵢ²`` over the given values. Pass ``‖X‖_F²``
            when only the leading values are known (randomized SVD).

    Returns:
        r in [1, q]; q when the target is not reached with the values given.

    The comparison allows a relative slack of 1e-12 for rounding in the cumulative sum.
    Cost: O(q).
    """
    s = np.asarray(singular_values, dtype=float)
    if s.ndim != 1 or s.size == 0:
        raise ValueError("singular_values must be a non-empty 1-D array")
    if np.any(s < 0) or np.any(np.diff(s) > 0):
        raise ValueError("singular_values must be non-negative and in descending order")
    if not 0.0 < energy <= 1.0:
        raise ValueError(f"energy must lie in (0, 1], got {energy!r}")
    cumulative = np.cumsum(s**2)
    total = cumulative[-1] if total_energy is None else float(total_energy)
    if not total > 0:
        raise ValueError("total energy is zero: the snapshots are all zero")
    reached = np.nonzero(cumulative >= energy * total * (1.0 - _ENERGY_SLACK))[0]
    return int(reached[0]) + 1 if reached.size else int(s.size)


def randomized_svd(
    X: np.ndarray,
    rank: int,
    *,
    oversampling: int = 10,
    power_iterations: int = 2,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Randomized truncated SVD ``X ≈ U diag(s) Vᵀ`` (Halko–Martinsson–Tropp 2011).

    Range finder with a Gaussian test matrix of ``rank + oversampling`` columns and
    ``power_iterations`` subspace iterations, re-orthonormalized by QR after every product
    (HMT Alg. 4.4), then the SVD of the small projected matrix ``B = QᵀX`` (Alg. 5.1).

    Args:
        X: (N, K) dense or scipy.sparse matrix (only products with X and Xᵀ are used).
        rank: number of singular triplets returned, 1 ≤ rank ≤ min(N, K).
        oversampling: extra sketch columns p (HMT recommend 5–10).
        power_iterations: q; error bound improves as (σ_{k+1})·(…)^{1/(2q+1)}.
        seed: seed of the Gaussian test matrix.

    Returns:
        ``(U, s, Vt)`` with shapes (N, rank), (rank,), (rank, K).

    Cost: O((2q + 2) · N K (rank + p)) for the products plus O((N + K)(rank + p)²).
    """
    N, K = X.shape
    if not 1 <= rank <= min(N, K):
        raise ValueError(f"rank must lie in [1, min(N, K)] = [1, {min(N, K)}], got {rank}")
    ell = min(rank + oversampling, min(N, K))
    omega = np.random.default_rng(seed).standard_normal((K, ell))
    Q, _ = np.linalg.qr(X @ omega)
    for _ in range(power_iterations):
        W, _ = np.linalg.qr(X.T @ Q)
        Q, _ = np.linalg.qr(X @ W)
    B = np.asarray((X.T @ Q).T)
    Ub, s, Vt = np.linalg.svd(B, full_matrices=False)
    return Q @ Ub[:, :rank], s[:rank], Vt[:rank]


def _check_snapshots(snapshots: np.ndarray) -> np.ndarray:
    X = np.asarray(snapshots, dtype=float)
    if X.ndim != 2 or X.size == 0:
        raise ValueError(f"snapshots must be a non-empty 2-D array (N×K), got shape {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ValueError("snapshots contain NaN or Inf")
    return X


def pod(
    snapshots: np.ndarray,
    *,
    energy: float | None = 0.995,
    order: int | None = None,
    method: Literal["auto", "svd", "randomized"] = "auto",
    max_rank: int | None = None,
    seed: int = 0,
) -> PODResult:
    """POD basis of a snapshot matrix ``X = [x_1 … x_K]`` (columns are states).

    Equation: ``X = U Σ Vᵀ`` (SVD); the basis is ``Φ = U[:, :r]`` with r the smallest order
    with ``Σ_{i≤r} σᵢ² / ‖X‖_F² ≥ energy`` (energy criterion), or ``r = order`` when an order
    is given (then ``energy`` is ignored). ``max_rank`` caps r in both cases.

    Methods: ``"svd"`` is the thin LAPACK SVD; ``"randomized"`` is :func:`randomized_svd`
    with sketch rank ``order`` (or ``max_rank``) when given, otherwise a rank doubled from 20
    until the energy target is met (falling back to the full SVD once the rank would pass
    min(N, K)/2). ``"auto"`` picks the randomized SVD when min(N, K) > 1000.

    Args:
        snapshots: (N, K) float array.
        energy: target energy fraction in (0, 1]; used when ``order`` is None.
        order: fixed number of modes, 1 ≤ order ≤ min(N, K).
        method: ``"auto"``, ``"svd"`` or ``"randomized"``.
        max_rank: optional upper bound on r.
        seed: seed of the randomized sketch.

    Returns:
        :class:`PODResult` with basis (N, r).

    Raises:
        ValueError: malformed snapshots, all-zero snapshots, neither energy nor order given,
            energy outside (0, 1], order or max_rank outside [1, min(N, K)], unknown method.

    Cost: full SVD O(N K min(N, K)); randomized O(N K k) for sketch rank k.
    """
    X = _check_snapshots(snapshots)
    N, K = X.shape
    q = min(N, K)
    if order is None and energy is None:
        raise ValueError("give either energy (a fraction in (0, 1]) or order (a mode count)")
    if order is None and not 0.0 < energy <= 1.0:
        raise ValueError(f"energy must lie in (0, 1], got {energy!r}")
    for name, value in (("order", order), ("max_rank", max_rank)):
        if value is not None and not (isinstance(value, (int, np.integer)) and 1 <= value <= q):
            raise ValueError(f"{name} must be an integer in [1, min(N, K)] = [1, {q}], got {value!r}")
    if method not in ("auto", "svd", "randomized"):
        raise ValueError(f"method must be 'auto', 'svd' or 'randomized', got {method!r}")
    total = float(np.sum(X**2))
    if not total > 0:
        raise ValueError("snapshots are all zero: POD is undefined")
    cap = q if max_rank is None else int(max_rank)
    use_randomized = method == "randomized" or (method == "auto" and q > RANDOMIZED_MIN_DIM)

    if use_randomized:
        target = order if order is not None else max_rank
        if target is not None:
            U, s, _ = randomized_svd(X, min(int(target), cap), seed=seed)
        else:
            k = min(20, q)
            while True:
                U, s, _ = randomized_svd(X, k, seed=seed)
                if np.sum(s**2) >= energy * total * (1.0 - _ENERGY_SLACK) or k == q:
                    break
                if 2 * k > q // 2:
                    U, s, _ = np.linalg.svd(X, full_matrices=False)
                    break
                k *= 2
    else:
        U, s, _ = np.linalg.svd(X, full_matrices=False)

    if order is not None:
        r = min(int(order), cap, s.size)
    else:
        r = min(energy_order(s, energy, total_energy=total), cap)
    return PODResult(
        basis=np.ascontiguousarray(U[:, :r]),
        singular_values=s,
        order=r,
        energy_captured=float(np.sum(s[:r] ** 2) / total),
    )
