"""Sparse identification of nonlinear dynamics (SINDy; Brunton, Proctor & Kutz 2016, PNAS 113(15),
with control inputs as in Brunton, Proctor & Kutz 2016, IFAC-PapersOnLine 49(18) "SINDYc").

A compact implementation rather than a wrapper of pysindy. pysindy 2.1 does install and fit
here (numpy 2.4, scipy 1.17; it recovers Lorenz to 3 digits), but it pulls in scikit-learn and
``derivative``, and aurora-flow's algorithms are numpy/scipy only. What the framework needs is
small: a polynomial library in (r, u), sequentially thresholded least squares (STLSQ) with a
ridge term, a continuous-time fit on centred finite differences or a discrete-time fit of
r_{k+1}, and a model object that predicts, steps (RK4) and linearizes. On the Lorenz data of
the tests this STLSQ gives pysindy's ``STLSQ(threshold=0.1)`` coefficients to 4 digits.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations_with_replacement
from typing import Literal

import numpy as np


def _as_samples(M: np.ndarray | None, K: int | None, name: str) -> np.ndarray:
    """(K, d) float array of samples; None → (K, 0); 1-D (K,) → (K, 1)."""
    if M is None:
        return np.zeros((0 if K is None else K, 0))
    A = np.asarray(M, dtype=float)
    if A.ndim == 1:
        A = A[:, None]
    if A.ndim != 2 or (K is not None and A.shape[0] != K):
        raise ValueError(f"{name} must be a K×d array with K = {K}, got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError(f"{name} contains NaN or Inf")
    return A


def monomials(n_vars: int, degree: int, include_bias: bool) -> list[tuple[int, ...]]:
    """Variable-index tuples of all monomials of total degree ≤ ``degree``, in the column order of
    :func:`polynomial_library` (graded; ``(0, 0, 2)`` is z₀² z₂, ``()`` the constant). Cost O(p d)."""
    terms: list[tuple[int, ...]] = [()] if include_bias else []
    for d in range(1, degree + 1):
        terms.extend(combinations_with_replacement(range(n_vars), d))
    return terms


def polynomial_library(
    r: np.ndarray, u: np.ndarray | None = None, degree: int = 2, include_bias: bool = True
) -> tuple[np.ndarray, list[str]]:
    """Polynomial candidate library ``Θ(r, u)``: all monomials of ``[r; u]`` of degree ≤ d.

    Columns in graded order: 1 (if ``include_bias``), r0 … u0 …, then the degree-2 products
    (r0^2, r0 r1, …, u0^2), and so on; names such as ``"r0 u1"`` or ``"r1^2"``.

    Args:
        r: (K, n) states, or (n,) for a single sample.
        u: (K, m) inputs, (m,) for a single sample, or None.
        degree: maximal total degree, ≥ 1.
        include_bias: whether to include the constant column.

    Returns:
        ``(Theta, names)`` with Theta (K, p), p = C(n + m + d, d) − (0 if bias else 1).

    Cost: O(K p d).
    """
    if degree < 1:
        raise ValueError(f"degree must be ≥ 1, got {degree!r}")
    single = np.ndim(r) == 1
    R = np.atleast_2d(np.asarray(r, dtype=float)) if single else _as_samples(r, None, "r")
    Uu = (
        np.atleast_2d(np.asarray(u, dtype=float)).reshape(1, -1)
        if single and u is not None
        else _as_samples(u, R.shape[0], "u")
    )
    Z = np.hstack([R, Uu])
    labels = [f"r{i}" for i in range(R.shape[1])] + [f"u{j}" for j in range(Uu.shape[1])]
    terms = monomials(Z.shape[1], degree, include_bias)
    Theta = np.empty((Z.shape[0], len(terms)))
    names = []
    for col, term in enumerate(terms):
        Theta[:, col] = np.prod(Z[:, list(term)], axis=1) if term else 1.0
        names.append(
            " ".join(
                f"{labels[v]}^{term.count(v)}" if term.count(v) > 1 else labels[v] for v in sorted(set(term))
            )
            or "1"
        )
    return Theta, names


def _ridge(A: np.ndarray, y: np.ndarray, alpha: float, scale: np.ndarray) -> np.ndarray:
    """ξ = ξ'/scale with ξ' = argmin ‖A ξ' − y‖² + α‖ξ'/scale‖² (A = Θ diag(1/scale)).

    A holds the scaled columns Θ_j/scale_j, so this is the ridge problem ``‖Θ ξ − y‖² + α‖ξ‖²``
    in the original units, solved by lstsq on the stacked system [A; √α diag(1/scale)]
    (no normal equations). y is (K,) or (K, n).
    """
    if alpha > 0:
        y = np.concatenate([y, np.zeros((A.shape[1],) + y.shape[1:])])
        A = np.vstack([A, np.sqrt(alpha) * np.diag(1.0 / scale)])
    x = np.linalg.lstsq(A, y, rcond=None)[0]
    return x / (scale if x.ndim == 1 else scale[:, None])


def stlsq(
    Theta: np.ndarray,
    dXdt: np.ndarray,
    *,
    threshold: float = 0.1,
    alpha: float = 1e-5,
    max_iter: int = 20,
    normalize: bool = True,
) -> np.ndarray:
    """Sequentially thresholded least squares (Brunton et al. 2016, Code 1) with a ridge term.

    Iterate: ``Ξ = argmin ‖Θ Ξ − Ẋ‖_F² + α‖Ξ‖_F²`` on the current support; zero every
    coefficient with ``|ξ| < threshold``; refit each column on its remaining terms; stop when
    the support no longer changes (or after ``max_iter`` rounds). Objective, ridge and
    threshold are all in the original units, as in pysindy's ``STLSQ`` (so ``threshold``
    means "drop terms smaller than this in the equation"); ``normalize`` only scales the
    library columns to unit 2-norm inside the least-squares solve, for conditioning.

    Args:
        Theta: (K, p) library matrix.
        dXdt: (K, n) targets (derivatives, or next states for a discrete fit).
        threshold: sparsity threshold λ ≥ 0.
        alpha: ridge weight ≥ 0.
        max_iter: maximal thresholding rounds ≥ 1.
        normalize: scale library columns to unit norm for the regression.

    Returns:
        Ξ (p, n), exactly zero outside the support.

    Cost: O(max_iter · n · K p²).
    """
    Th = np.asarray(Theta, dtype=float)
    Y = _as_samples(dXdt, Th.shape[0] if Th.ndim == 2 else None, "dXdt")
    if Th.ndim != 2 or not np.all(np.isfinite(Th)):
        raise ValueError("Theta must be a finite K×p array")
    if threshold < 0 or alpha < 0 or max_iter < 1:
        raise ValueError("threshold and alpha must be ≥ 0 and max_iter ≥ 1")
    scale = np.linalg.norm(Th, axis=0) if normalize else np.ones(Th.shape[1])
    scale[scale == 0] = 1.0
    Thn = Th / scale
    Xi = _ridge(Thn, Y, alpha, scale)
    support = np.abs(Xi) >= threshold
    for _ in range(max_iter):
        Xi = np.zeros_like(Xi)
        for j in range(Y.shape[1]):
            idx = np.nonzero(support[:, j])[0]
            if idx.size:
                Xi[idx, j] = _ridge(Thn[:, idx], Y[:, j], alpha, scale[idx])
        new_support = np.abs(Xi) >= threshold
        Xi[~new_support] = 0.0
        if np.array_equal(new_support, support):
            break
        support = new_support
    return Xi


def centered_difference(R: np.ndarray, Ts: float) -> np.ndarray:
    """Second-order finite-difference derivative of uniformly sampled rows.

    Interior ``(r_{k+1} − r_{k−1}) / (2Ts)``; ends one-sided second order
    ``(∓3r₀ ± 4r₁ ∓ r₂) / (2Ts)``. Args: R (K, n) with K ≥ 3, Ts > 0. Returns (K, n). Cost O(K n).
    """
    R = np.asarray(R, dtype=float)
    if R.shape[0] < 3:
        raise ValueError("finite differences need at least 3 samples")
    D = np.empty_like(R)
    D[1:-1] = (R[2:] - R[:-2]) / (2 * Ts)
    D[0] = (-3 * R[0] + 4 * R[1] - R[2]) / (2 * Ts)
    D[-1] = (3 * R[-1] - 4 * R[-2] + R[-3]) / (2 * Ts)
    return D


@dataclass(frozen=True, eq=False)
class SINDyModel:
    """Identified model ``ṙ = Θ(r, u) Ξ`` (continuous) or ``r_{k+1} = Θ(r_k, u_k) Ξ`` (discrete).

    Attributes:
        coefficients: Ξ (p, n), one column per state.
        feature_names: the p library terms (see :func:`polynomial_library`).
        degree: polynomial degree of the library.
        include_bias: whether the library has the constant term.
        n_states: n.
        n_inputs: m.
        Ts: sample time of the data.
        time: ``"continuous"`` or ``"discrete"``.
    """

    coefficients: np.ndarray
    feature_names: list[str]
    degree: int
    include_bias: bool
    n_states: int
    n_inputs: int
    Ts: float
    time: Literal["continuous", "discrete"]

    def rhs(self, r: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """The identified map ``Θ(r, u) Ξ``: ṙ (continuous) or r_{k+1} (discrete).

        r: (n,) or (K, n); u: (m,) or (K, m) or None when m = 0. Returns the same leading shape.
        Cost: O(K p (d + n)).
        """
        if self.n_inputs and u is None:
            raise ValueError(f"model has {self.n_inputs} inputs: u is required")
        Theta, _ = polynomial_library(r, u if self.n_inputs else None, self.degree, self.include_bias)
        out = Theta @ self.coefficients
        return out[0] if np.ndim(r) == 1 else out

    def predict_derivative(self, r: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """ṙ = Θ(r, u) Ξ for a continuous-time model (ValueError for a discrete one)."""
        if self.time != "continuous":
            raise ValueError("a discrete-time SINDy model predicts r_{k+1}, not ṙ: use rhs or step")
        return self.rhs(r, u)

    def step(self, r: np.ndarray, u: np.ndarray | None = None, Ts: float | None = None) -> np.ndarray:
        """r_{k+1} from r_k with u held constant over the step (zero-order hold).

        Continuous model: one classical RK4 step of length ``Ts`` (default: the model's Ts).
        Discrete model: ``rhs(r, u)``; Ts, if given, must equal the model's. Cost: 4 rhs calls.
        """
        h = self.Ts if Ts is None else float(Ts)
        if self.time == "discrete":
            if not np.isclose(h, self.Ts):
                raise ValueError(f"discrete-time model is fixed to Ts = {self.Ts}, got {h}")
            return self.rhs(r, u)
        r = np.asarray(r, dtype=float)
        k1 = self.rhs(r, u)
        k2 = self.rhs(r + 0.5 * h * k1, u)
        k3 = self.rhs(r + 0.5 * h * k2, u)
        k4 = self.rhs(r + h * k3, u)
        return r + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)

    def simulate(self, r0: np.ndarray, U: np.ndarray | None, n_steps: int | None = None) -> np.ndarray:
        """Roll out ``step`` from r0: returns (n_steps + 1, n) states; U is (n_steps, m) or None."""
        if self.n_inputs:
            U = _as_samples(U, None, "U")
            n_steps = U.shape[0]
        elif n_steps is None:
            raise ValueError("n_steps is required for a model without inputs")
        out = np.empty((n_steps + 1, self.n_states))
        out[0] = np.asarray(r0, dtype=float)
        for k in range(n_steps):
            out[k + 1] = self.step(out[k], U[k] if self.n_inputs else None)
        return out

    def linearize(self) -> tuple[np.ndarray, np.ndarray]:
        """Jacobians at (r, u) = (0, 0): ``(A, B)`` of shapes (n, n), (n, m).

        For a polynomial library these are the coefficients of the degree-1 terms, exact for any
        degree (continuous: ``ṙ ≈ A r + B u``; discrete: ``r⁺ ≈ Ad r + Bd u``). A non-zero bias
        term means (0, 0) is not an equilibrium; the Jacobian is still returned. Cost O(p n).
        """
        n, m = self.n_states, self.n_inputs
        first = 1 if self.include_bias else 0
        J = self.coefficients[first : first + n + m].T
        return J[:, :n].copy(), J[:, n:].copy()


def sindy_fit(
    R: np.ndarray,
    U: np.ndarray | None,
    Ts: float,
    *,
    degree: int = 2,
    threshold: float = 0.1,
    derivative: Literal["finite_difference", "discrete"] = "finite_difference",
    alpha: float = 1e-5,
    max_iter: int = 20,
    normalize: bool = True,
    include_bias: bool = True,
) -> SINDyModel:
    """Identify a sparse polynomial model from one uniformly sampled trajectory.

    ``"finite_difference"``: ``Ṙ ≈`` :func:`centered_difference` (second order) and
    ``Ṙ = Θ(R, U) Ξ`` solved by :func:`stlsq` (continuous time; inputs are taken at the
    sample instants, so piecewise-constant inputs bias Ṙ near their jumps — prefer smooth
    excitation or the discrete fit). ``"discrete"``: ``R[1:] = Θ(R[:-1], U[:-1]) Ξ``.

    Args:
        R: (K, n) states r_k as rows.
        U: (K, m) inputs u_k as rows, or None.
        Ts: sample time > 0.
        degree, include_bias: library (:func:`polynomial_library`).
        threshold, alpha, max_iter, normalize: :func:`stlsq`.
        derivative: ``"finite_difference"`` or ``"discrete"``.

    Returns:
        :class:`SINDyModel`.

    Cost: O(K p d) for the library plus the STLSQ cost.
    """
    Rr = _as_samples(R, None, "R")
    K, n = Rr.shape
    Uu = _as_samples(U, K, "U")
    if not Ts > 0:
        raise ValueError(f"Ts must be positive, got {Ts!r}")
    if derivative == "finite_difference":
        Theta, names = polynomial_library(Rr, Uu, degree, include_bias)
        target = centered_difference(Rr, Ts)
        time: Literal["continuous", "discrete"] = "continuous"
    elif derivative == "discrete":
        if K < 2:
            raise ValueError("a discrete fit needs at least 2 samples")
        Theta, names = polynomial_library(Rr[:-1], Uu[:-1], degree, include_bias)
        target = Rr[1:]
        time = "discrete"
    else:
        raise ValueError(f"derivative must be 'finite_difference' or 'discrete', got {derivative!r}")
    Xi = stlsq(Theta, target, threshold=threshold, alpha=alpha, max_iter=max_iter, normalize=normalize)
    return SINDyModel(
        coefficients=Xi,
        feature_names=names,
        degree=degree,
        include_bias=include_bias,
        n_states=n,
        n_inputs=Uu.shape[1],
        Ts=float(Ts),
        time=time,
    )
