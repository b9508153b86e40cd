"""Subspace diagnostics for the Evaluation Agent's Case 2/Case 3 tests (paper, Sec. "Diagnostic
classification"; docs/readings.md §4): principal angles between span(Φ) and recent snapshots,
and a noise-aware numerical rank of the snapshot matrix.

The angles are scipy's (``scipy.linalg.subspace_angles``, Björck & Golub 1973 with the
sine-based formula for small angles); only the noise-aware truncation of the snapshot space and
the rank threshold are written here.
"""

from __future__ import annotations

import numpy as np

#: Safety factor on the Marchenko–Pastur edge: covers the finite-size (Tracy–Widom)
#: fluctuation of the largest noise singular value for matrices of a few dozen rows and up.
NOISE_EDGE_FACTOR = 1.1


def _as_2d(M: np.ndarray, name: str) -> np.ndarray:
    A = np.asarray(M, dtype=float)
    if A.ndim == 1:
        A = A[:, None]
    if A.ndim != 2 or A.size == 0:
        raise ValueError(f"{name} must be a non-empty 2-D array, got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError(f"{name} contains NaN or Inf")
    return A


def rank_threshold(shape: tuple[int, int], sigma_max: float, *, noise_level: float, rtol: float) -> float:
    """Singular-value threshold ``max(rtol·σ₁, c·noise_level·(√N + √K))`` with c = 1.1.

    For an N×K matrix of i.i.d. Gaussian entries of standard deviation s, the largest singular
    value concentrates at the Marchenko–Pastur edge ``s(√N + √K)`` (Geman 1980; Davidson &
    Szarek 2001: ``E σ_max ≤ s(√N + √K)``); singular values of signal + noise above that edge
    carry signal. c = 1.1 leaves room for finite-size fluctuation. Cost: O(1).
    """
    N, K = shape
    if rtol < 0 or noise_level < 0:
        raise ValueError("rtol and noise_level must be non-negative")
    return max(rtol * sigma_max, NOISE_EDGE_FACTOR * noise_level * (np.sqrt(N) + np.sqrt(K)))


def numerical_rank(snapshots: np.ndarray, *, noise_level: float = 0.0, rtol: float = 1e-8) -> int:
    """Noise-aware numerical rank: ``#{i : σᵢ > max(rtol·σ₁, 1.1·noise_level·(√N + √K))}``.

    ``noise_level`` is the standard deviation of i.i.d. additive measurement noise on each
    snapshot entry (0 for noise-free data, where only the relative tolerance acts); see
    :func:`rank_threshold` for the Marchenko–Pastur noise floor. A signal direction is then
    counted only if its singular value stands clear of what pure noise of that level produces.

    Args:
        snapshots: (N, K) array (a 1-D array is one snapshot).
        noise_level: noise standard deviation per entry, ≥ 0.
        rtol: relative tolerance on σ₁, ≥ 0.

    Returns:
        rank in [0, min(N, K)] (0 for an all-zero matrix).

    Cost: O(N K min(N, K)) for the singular values.
    """
    import scipy.linalg as sla

    X = _as_2d(snapshots, "snapshots")
    s = sla.svdvals(X)
    if s[0] == 0:
        return 0
    return int(np.sum(s > rank_threshold(X.shape, s[0], noise_level=noise_level, rtol=rtol)))


def directions_outside(snapshots: np.ndarray, Q: np.ndarray, *, noise_level: float, rtol: float) -> np.ndarray:
    """Orthonormal basis of the directions ``snapshots`` occupy outside span Q.

    The left singular vectors of the out-of-span part (I − QQᵀ)X (X: N×K, Q: N×r orthonormal;
    projected twice against rounding) whose singular values pass :func:`rank_threshold`
    *relative to σ₁(X)*: a direction counts when the trajectory's energy along it is significant
    against the trajectory's own, noise included. Returns N×k, k ≥ 0 (k = 0: X lies in span Q).
    Projecting X's dominant singular vectors instead and orthonormalizing the remainders (the
    first version) is wrong: those vectors mix span Q with the out-of-span directions, so every
    one of them leaves a remainder and QR turns k dependent remainders into k orthonormal
    directions, most of them noise (8 signal directions in Q and 3 outside gave 11). This is the
    healthy reference of the monitor's principal angle and what a C1 injection avoids
    (:mod:`aurora_flow.supervision.faults`). Cost O(N K min(N, K)).
    """
    X = _as_2d(snapshots, "snapshots")
    if Q.shape[0] != X.shape[0]:
        raise ValueError(f"snapshots have {X.shape[0]} rows, the basis has {Q.shape[0]}")
    sigma_max = float(np.linalg.norm(X, 2))
    R = X
    for _ in range(2):
        R = R - Q @ (Q.T @ R)
    if sigma_max == 0.0:
        return np.zeros((X.shape[0], 0))
    U, sv, _ = np.linalg.svd(R, full_matrices=False)
    return U[:, sv > rank_threshold(X.shape, sigma_max, noise_level=noise_level, rtol=rtol)]


def principal_angles(basis: np.ndarray, snapshots: np.ndarray, *, noise_level: float = 0.0,
                     rtol: float = 0.0) -> np.ndarray:
    """Principal angles between span(basis) and span(snapshots), in radians, descending.

    Equation: with orthonormal bases Q_Φ, Q_X, ``cos θᵢ = σᵢ(Q_Φᵀ Q_X)`` (Björck & Golub 1973);
    computed by ``scipy.linalg.subspace_angles`` (largest angle first). There are
    min(dim span Φ, dim span X) angles. When ``noise_level > 0`` or ``rtol > 0``, span(snapshots)
    is first restricted to its leading left singular vectors above :func:`rank_threshold`
    (the noise floor and ``rtol``·σ₁), so noise and negligible directions do not pose as new
    dynamics — with the monitor's ``snapshot_noise`` and ``rank_rtol`` this is the monitor's
    θ_prin of a window.

    Note: if dim span X > dim span Φ, all angles can be zero although X leaves span(Φ) (span Φ
    inside span X); the paper's Case 2 pairs the angle with the rank test for this reason.

    Args:
        basis: (N, r) basis (orthonormality not required).
        snapshots: (N, K) snapshot matrix (a 1-D array is one snapshot).
        noise_level: per-entry noise standard deviation of the snapshots, ≥ 0.
        rtol: relative tolerance on σ₁ of the snapshots' singular values, ≥ 0.

    Returns:
        (min(r, q),) angles in [0, π/2], descending; q = dim of the (truncated) snapshot span.

    Cost: O(N (r + K) min(N, K)).
    """
    import scipy.linalg as sla

    Phi = _as_2d(basis, "basis")
    X = _as_2d(snapshots, "snapshots")
    if Phi.shape[0] != X.shape[0]:
        raise ValueError(f"basis has {Phi.shape[0]} rows but snapshots have {X.shape[0]}")
    if noise_level > 0 or rtol > 0:
        U, s, _ = sla.svd(X, full_matrices=False)
        k = int(np.sum(s > rank_threshold(X.shape, s[0], noise_level=noise_level, rtol=rtol)))
        if k == 0:
            raise ValueError("snapshots lie entirely below the noise floor: no signal subspace")
        X = U[:, :k]
    return sla.subspace_angles(Phi, X)


def largest_principal_angle(basis: np.ndarray, snapshots: np.ndarray, *, noise_level: float = 0.0) -> float:
    """Largest principal angle θ_prin (radians) between span(basis) and span(snapshots).

    The first entry of :func:`principal_angles` (same arguments, same cost).
    """
    return float(principal_angles(basis, snapshots, noise_level=noise_level)[0])
