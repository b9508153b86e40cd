"""Scoring numerics: the paper's tracking error J_track, dominant time constant, spectral radius,
the median / p95 of per-step timings, and the bootstrap interval of a mean.

Hand-written because J_track's window handling (T_trans falling between samples, weights,
zero-energy references) is specific to the paper's Criterion 2 (Eq. (jtrack)).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import scipy.sparse as sps

__all__ = [
    "bootstrap_ci",
    "continuous_eigenvalues",
    "dominant_time_constant",
    "j_track",
    "spectral_radius",
]


def _as_samples(a: np.ndarray, K: int, name: str) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] != K:
        raise ValueError(f"{name} must have shape (K={K}, p), got {np.shape(a)}")
    return arr


def j_track(
    t: np.ndarray,
    y: np.ndarray,
    y_ref: np.ndarray,
    *,
    t_trans: float,
    W_y: np.ndarray | None = None,
) -> float:
    """Normalised tracking error, paper Eq. (jtrack), in percent:

        J = 100 · sqrt( ∫_{T_trans}^{T} ‖W_y (y − y_ref)‖² dt / ∫_{T_trans}^{T} ‖W_y y_ref‖² dt ).

    Both integrals use the trapezoidal rule on the samples with t ≥ t_trans; when t_trans
    falls between two samples, y and y_ref are linearly interpolated at t_trans so the window
    starts exactly there. T is the last sample time. W_y defaults to the identity (docs/readings.md
    §11: identity on normalised outputs); a 1-D W_y is a diagonal.

    Shapes: t (K,) increasing; y, y_ref (K, p) or (K,); W_y (q, p), (p,) or None → float.
    Cost: O(K p q).

    Raises:
        ValueError: if fewer than two samples span the window, or the weighted reference has
            zero energy over it (J undefined).
    """
    t = np.asarray(t, dtype=float).ravel()
    K = t.size
    Y = _as_samples(y, K, "y")
    R = _as_samples(y_ref, K, "y_ref")
    if Y.shape != R.shape:
        raise ValueError(f"y {Y.shape} and y_ref {R.shape} differ in shape")
    if K < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("t must hold at least two strictly increasing samples")
    if not t_trans < t[-1]:
        raise ValueError(f"t_trans = {t_trans} leaves no window before T = {t[-1]}")
    k0 = int(np.searchsorted(t, t_trans, side="left"))
    tw, Yw, Rw = t[k0:], Y[k0:], R[k0:]
    if k0 > 0 and t[k0] > t_trans:  # interpolate the window start
        a = (t_trans - t[k0 - 1]) / (t[k0] - t[k0 - 1])
        tw = np.concatenate([[t_trans], tw])
        Yw = np.vstack([(1 - a) * Y[k0 - 1] + a * Y[k0], Yw])
        Rw = np.vstack([(1 - a) * R[k0 - 1] + a * R[k0], Rw])
    E = Yw - Rw
    if W_y is not None:
        W = np.asarray(W_y, dtype=float)
        if W.ndim == 1:
            E, Rw = E * W, Rw * W
        else:
            E, Rw = E @ W.T, Rw @ W.T
    num = np.trapezoid(np.sum(E**2, axis=1), tw)
    den = np.trapezoid(np.sum(Rw**2, axis=1), tw)
    if not den > 0.0:
        raise ValueError(
            "the (weighted) reference has zero energy over [t_trans, T]; J_track is undefined"
        )
    return float(100.0 * np.sqrt(num / den))


def continuous_eigenvalues(discrete_eigenvalues: np.ndarray, Ts: float) -> np.ndarray:
    """Continuous-time equivalents s = log(z) / Ts of discrete eigenvalues z (ZOH map).

    z = 0 (deadbeat) maps to −inf. Shapes: (k,) → (k,) complex. Cost: O(k).
    """
    z = np.asarray(discrete_eigenvalues, dtype=complex)
    with np.errstate(divide="ignore"):
        return np.log(z) / Ts


def dominant_time_constant(
    eigenvalues: np.ndarray, *, relevant: np.ndarray | None = None
) -> float:
    """Slowest time constant τ_dom = 1 / min_i |Re λ_i| over the relevant modes.

    ``eigenvalues`` are continuous-time closed-loop eigenvalues (use
    :func:`continuous_eigenvalues` for a discrete loop). ``relevant`` is a boolean mask
    selecting the modes that matter for the output (e.g. those with non-negligible modal
    residue, computed by the caller); default all. Used for T_trans = 2 τ_dom (docs/readings.md §11).

    Shapes: eigenvalues (k,), relevant (k,) bool → float (s). Cost: O(k).

    Raises:
        ValueError: if no mode is selected or a selected mode is not strictly stable
            (Re λ ≥ 0 has no finite time constant).
    """
    lam = np.asarray(eigenvalues, dtype=complex).ravel()
    if relevant is not None:
        mask = np.asarray(relevant, dtype=bool).ravel()
        if mask.shape != lam.shape:
            raise ValueError("relevant must be a boolean mask of the eigenvalues' shape")
        lam = lam[mask]
    if not lam.size:
        raise ValueError("no relevant eigenvalue selected")
    re = lam.real
    if np.any(re >= 0):
        raise ValueError(
            f"a relevant mode is not strictly stable (max Re λ = {re.max():.6g}); "
            "no finite dominant time constant"
        )
    return float(1.0 / np.min(-re))


def spectral_radius(A: np.ndarray | sps.spmatrix) -> float:
    """ρ(A) = max_i |λ_i(A)|.

    Dense: all eigenvalues (O(n³)). Sparse: ARPACK, the largest-magnitude eigenvalue
    (``eigs(k=1, which='LM')``, O(nnz) per iteration); small sparse inputs (n ≤ 2) are
    densified since ARPACK needs k < n − 1. Shapes: (n, n) → float.
    """
    import scipy.sparse as sps
    import scipy.sparse.linalg as spla

    if sps.issparse(A):
        n = A.shape[0]
        if n <= 2:
            return float(np.max(np.abs(np.linalg.eigvals(A.toarray()))))
        val = spla.eigs(A.astype(float), k=1, which="LM", return_eigenvectors=False)
        return float(np.abs(val).max())
    M = np.atleast_2d(np.asarray(A))
    if M.size == 0:
        return 0.0
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def closed_loop_time_constant(Acl: np.ndarray, Ts: float) -> float:
    """τ_cl = 1 / min |Re λ| of a discrete closed loop A_cl sampled at Ts (its eigenvalues mapped
    to continuous time, :func:`continuous_eigenvalues`; non-finite images — λ = 0 — left out).
    Shapes: Acl (n, n) → float (s). Cost O(n³)."""
    eig = continuous_eigenvalues(np.linalg.eigvals(Acl), Ts)
    return dominant_time_constant(eig[np.isfinite(eig)])


def median_and_p95(values: Sequence[float]) -> tuple[float, float]:
    """(median, p95) of a non-empty sample, p95 by nearest rank: the sorted sample at index
    ⌊0.95 (n − 1)⌋, a value that occurred. The per-step timings of the run report use it."""
    ordered = np.sort(np.asarray(values, dtype=float))
    if ordered.size == 0:
        raise ValueError("median_and_p95 of an empty sample")
    return float(np.median(ordered)), float(ordered[int(0.95 * (ordered.size - 1))])


def solve_stats(seconds: Sequence[float], fallbacks: int) -> dict[str, float | int]:
    """The run report's record of an MPC's per-step solves: their number, the median and p95
    solve time in ms (:func:`median_and_p95`) and the fallbacks; empty before the first solve."""
    if len(seconds) == 0:
        return {}
    median, p95 = median_and_p95(1e3 * np.asarray(seconds, dtype=float))
    return {"solves": len(seconds), "solve_ms_median": median, "solve_ms_p95": p95, "fallbacks": int(fallbacks)}


def bootstrap_ci(values: Sequence[float], *, resamples: int = 1000, level: float = 0.95,
                 seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of the mean of ``values`` (the paper's protocol:
    95 %, B = 1000 resamples): the (1 − level)/2 and (1 + level)/2 quantiles of the means of
    ``resamples`` samples drawn with replacement. Seeded, so a table is reproducible.
    Cost O(B n). A single value gives the degenerate interval (v, v)."""
    sample = np.asarray(values, dtype=float)
    if sample.size == 0 or not np.all(np.isfinite(sample)):
        raise ValueError("bootstrap_ci needs a non-empty sample of finite values")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie in (0, 1), got {level}")
    rng = np.random.default_rng(seed)
    means = sample[rng.integers(0, sample.size, size=(resamples, sample.size))].mean(axis=1)
    lo, hi = np.quantile(means, [(1.0 - level) / 2.0, (1.0 + level) / 2.0])
    return float(lo), float(hi)
