"""Recursive least squares for the ROM operators ``[Ad Bd]`` (paper Eq. (RLS), C2 response).

The paper writes the update for ``θ = vec(Ad)`` with regressor ``ψ = rᵀ ⊗ I_r`` and an
r²×r² covariance. docs/readings.md §8 extends the regression to ``Θ = [Ad Bd]`` against
``z = [φ; u]`` (n = q + m), where φ = r for a linear ROM and φ = φ(r) (q ≥ r entries) for a
ROM linear in its operators only, r_{k+1} = A φ(r_k) + B u_k (an EDMDc dictionary). Because
``ψ = zᵀ ⊗ I_r`` and ``P₀ = p0 I = (p0 I_n) ⊗ I_r``, the covariance stays of the form
``P ⊗ I_r`` for ever, and the gain is ``g ⊗ I_r``: every row of Θ is an independent scalar RLS
problem with the same regressor z, so one n×n covariance P serves all rows. Cost O(n²) + O(r n)
per step instead of O((r n)³) (:func:`kronecker_rls_step` keeps the literal form as a
reference; the tests show both agree). A model linear in a few physical parameters instead,
y = Φ θ with a matrix regressor per sample, gets the plain vector form
(:class:`RLSParameterEstimator`).

Hand-written: the shared-covariance form, the constant-trace bound and the PD safeguard are the
point of this module, and no numpy/scipy routine provides them.
"""

from __future__ import annotations

import numpy as np


def _check_settings(forgetting: float, p0: float, p_max: float, n: int) -> None:
    """λ_f in (0, 1], p0 > 0 and a trace bound that P₀ = p0·I (n × n) satisfies."""
    if not 0.0 < forgetting <= 1.0:
        raise ValueError(f"forgetting factor must lie in (0, 1], got {forgetting!r}")
    if not p0 > 0:
        raise ValueError(f"p0 must be positive, got {p0!r}")
    if not p_max >= n * p0:
        raise ValueError(f"p_max (trace bound) must be ≥ n·p0 = {n * p0:g}, got {p_max!r}")


def _check_rcond(rcond: float) -> None:
    if not 0.0 <= rcond <= 1.0:
        raise ValueError(f"rcond must lie in [0, 1], got {rcond!r}")


def _bound_trace(P: np.ndarray, p_max: float) -> None:
    """The constant-trace rescaling, in place: trace(P) ≤ p_max (:class:`RLSOperatorEstimator`)."""
    trace = np.trace(P)
    if trace > p_max:
        P *= p_max / trace


class RLSOperatorEstimator:
    """Exponentially weighted RLS for ``r_{k+1} = Ad φ_k + Bd u_k`` (Åström & Wittenmark,
    *Adaptive Control*, 2nd ed., §2.2, with forgetting factor λ_f); φ_k = r_k for a linear ROM.

    Per step, with ``z = [φ; u]`` and ``Θ = [Ad Bd]`` (r×n):

        e = r_{k+1} − Θ z                       (a-priori prediction error, r-vector)
        w = P z,  g = w / (λ_f + zᵀ w)           (gain, n-vector)
        Θ ← Θ + e gᵀ
        P ← [(I − g zᵀ) P (I − g zᵀ)ᵀ + λ_f g gᵀ] / λ_f      (Joseph form)

    The Joseph form equals the textbook ``(P − g wᵀ)/λ_f`` in exact arithmetic but is a
    congruence plus a PSD term, so rounding cannot make P indefinite; it is evaluated with
    rank-one products in O(n²) and symmetrized.

    Boundedness (windup under poor excitation, where P grows like λ_f^{-k} in unexcited
    directions): whenever ``trace(P) > p_max`` P is rescaled to trace p_max — the constant-trace
    algorithm (Åström & Wittenmark §11.4; Goodwin & Sin 1984). It keeps P SPD, bounded, and
    the information in excited directions (relative shape of P). As a last guard, if a
    non-positive ``zᵀPz`` or diagonal entry is ever seen (P lost definiteness by rounding), P is
    reset to ``p0·I`` (covariance resetting) and ``n_resets`` counts it.

    The estimate minimizes ``Σ_i λ_f^{k−1−i} ‖r_{i+1} − Θ z_i‖² + λ_f^k p0⁻¹ ‖Θ − Θ₀‖_F²``
    (until the trace bound first acts), so with large p0 it is batch weighted least squares.

    **Excited directions only** (:meth:`excited_estimate`). In closed loop the regressor
    z = [r; u] with u ≈ −K r̂ + feed-forward nearly lies in a subspace: the direction of
    [Ad Bd] along which z hardly varies is not identifiable from the data (the classical
    closed-loop identifiability problem, Ljung, *System Identification*, §13.4), and with
    forgetting the estimate wanders along it while P winds up there. A certainty-equivalence
    redesign on such an estimate is arbitrary: measured on the CD player (BT r = 6, LQR, step
    reference), RLS-A redesigns from the raw estimate drove J_track from 6.6 % to 461 % and
    3.1·10⁴ % under mass ±20 %. The gated estimate keeps the prior Θ₀ (the design ROM) in the
    directions the data did not excite: with P = V diag(p) Vᵀ and E = {i : min(p)/p_i ≥ rcond}
    (information at least ``rcond`` of the best-excited direction's),
    Θ_E = Θ₀ + (Θ − Θ₀) V_E V_Eᵀ — truncated-SVD regularization of the least-squares problem
    in the estimator's own metric. O(n³) per call (one n×n symmetric eigendecomposition).

    Args:
        Ad: (r, q) initial estimate (q = r for a linear ROM, the regressor's length otherwise).
        Bd: (r, m) initial estimate (m may be 0).
        forgetting: λ_f in (0, 1].
        p0: initial covariance scale, P₀ = p0·I_n, > 0.
        p_max: bound on trace(P); must be ≥ n·p0 (``np.inf`` disables the bound).
    """

    def __init__(
        self,
        Ad: np.ndarray,
        Bd: np.ndarray,
        *,
        forgetting: float = 0.99,
        p0: float = 1e2,
        p_max: float = 1e6,
    ) -> None:
        A = np.atleast_2d(np.asarray(Ad, dtype=float))
        B = np.asarray(Bd, dtype=float)
        if B.ndim == 1:
            B = B[:, None]
        r, q = A.shape
        if q < r or B.ndim != 2 or B.shape[0] != r:
            raise ValueError(f"Ad must be r×q with q ≥ r and Bd r×m, got {A.shape} and {B.shape}")
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
            raise ValueError("Ad and Bd must be finite")
        n = q + B.shape[1]
        _check_settings(forgetting, p0, p_max, n)
        self._r, self._q, self._m = r, q, B.shape[1]
        self._theta = np.hstack([A, B])
        self._theta0 = self._theta.copy()
        self._lambda = float(forgetting)
        self._p0 = float(p0)
        self._p_max = float(p_max)
        self._P = self._p0 * np.eye(n)
        self.n_updates = 0
        self.n_resets = 0

    @property
    def Ad(self) -> np.ndarray:
        """(r, q) current estimate of Ad (a copy)."""
        return self._theta[:, : self._q].copy()

    @property
    def Bd(self) -> np.ndarray:
        """(r, m) current estimate of Bd (a copy)."""
        return self._theta[:, self._q :].copy()

    def excited_estimate(self, rcond: float) -> tuple[np.ndarray, np.ndarray]:
        """(Ad, Bd) changed from the prior Θ₀ only in the excited directions (class docstring):
        rcond = 0 returns the raw estimate, rcond = 1 keeps only the best-excited direction."""
        _check_rcond(rcond)
        if rcond == 0.0:
            return self.Ad, self.Bd
        p, V = np.linalg.eigh(self._P)
        p = np.maximum(p, np.finfo(float).tiny)
        VE = V[:, p[0] / p >= rcond]
        theta = self._theta0 + ((self._theta - self._theta0) @ VE) @ VE.T
        return theta[:, : self._q].copy(), theta[:, self._q :].copy()

    @property
    def covariance(self) -> np.ndarray:
        """(n, n) shared covariance P, n = q + m (the full one is ``P ⊗ I_r``; a copy)."""
        return self._P.copy()

    def update(self, r: np.ndarray, u: np.ndarray, r_next: np.ndarray) -> None:
        """One RLS step with the sample ``(φ_k, u_k, r_{k+1})``.

        Args:
            r: (q,) regressor φ_k (the reduced state r_k of a linear ROM).
            u: (m,) input u_k (empty for m = 0).
            r_next: (r,) successor r_{k+1}.

        Cost: O(n²) for P plus O(r n) for Θ, n = q + m.
        """
        rk = np.asarray(r, dtype=float).reshape(-1)
        uk = np.asarray(u, dtype=float).reshape(-1)
        rn = np.asarray(r_next, dtype=float).reshape(-1)
        if rk.size != self._q or rn.size != self._r or uk.size != self._m:
            raise ValueError(
                f"expected a regressor of length {self._q}, r_next of length {self._r} and u of length "
                f"{self._m}, got {rk.size}, {rn.size}, {uk.size}"
            )
        z = np.concatenate([rk, uk])
        if not np.all(np.isfinite(z)) or not np.all(np.isfinite(rn)):
            raise ValueError("RLS sample contains NaN or Inf")
        lam, P = self._lambda, self._P
        w = P @ z
        s = float(z @ w)
        if s < 0 or np.any(np.diag(P) <= 0):
            self._P = P = self._p0 * np.eye(z.size)
            self.n_resets += 1
            w = P @ z
            s = float(z @ w)
        g = w / (lam + s)
        self._theta += np.outer(rn - self._theta @ z, g)
        M = P - np.outer(g, w)  # (I − g zᵀ) P
        M -= np.outer(M @ z - lam * g, g)  # … (I − g zᵀ)ᵀ + λ g gᵀ
        M += M.T  # symmetrize (numpy buffers the overlapping transpose)
        M *= 0.5 / lam
        _bound_trace(M, self._p_max)
        self._P = M
        self.n_updates += 1


class RLSParameterEstimator:
    """Exponentially weighted RLS for a model linear in a few physical parameters,
    ``y_k = Φ_k θ`` with a (k × p) regressor per sample (Åström & Wittenmark §2.2, vector
    observations): ``S = λ_f I + Φ P Φᵀ``, ``K = P Φᵀ S⁻¹``, ``θ ← θ + K (y − Φ θ)``,
    ``P ← (P − K Φ P) / λ_f``, symmetrized and held to trace ≤ ``p_max`` as
    :class:`RLSOperatorEstimator` (why there). Here the rows do not share one regressor, so P is
    the full p × p covariance: O(p² k + k³) per sample, small for a handful of parameters (a
    Lagrangian ROM's mass and damping scales, whose inverse-dynamics residual is linear in them).

    :meth:`excited_estimate` keeps the prior θ₀ in the directions the data cannot tell apart
    (returned as a 1-tuple, so both estimators answer the same call). The parameters here have
    different units of effect (an inertial torque, a damping torque ten times smaller), so the
    test is scale-free: on the information J = P⁻¹ normalized to unit diagonal,
    C = S⁻¹ J S⁻¹ with S = diag(J)^½, a direction is kept when its eigenvalue is at least
    ``rcond`` of the largest. That flags collinear regressors (closed-loop data along the
    feedback law), not a parameter whose effect is merely small.

    Args:
        theta0: (p,) initial estimate.
        forgetting, p0, p_max: as :class:`RLSOperatorEstimator` (p_max ≥ p·p0).
    """

    def __init__(self, theta0: np.ndarray, *, forgetting: float = 0.99, p0: float = 1e2, p_max: float = 1e6) -> None:
        theta = np.asarray(theta0, dtype=float).reshape(-1)
        if not np.all(np.isfinite(theta)) or theta.size == 0:
            raise ValueError("theta0 must be a finite, non-empty vector")
        _check_settings(forgetting, p0, p_max, theta.size)
        self._theta, self._theta0 = theta.copy(), theta.copy()
        self._lambda, self._p0, self._p_max = float(forgetting), float(p0), float(p_max)
        self._P = self._p0 * np.eye(theta.size)
        self.n_updates = 0

    @property
    def theta(self) -> np.ndarray:
        """(p,) current estimate (a copy)."""
        return self._theta.copy()

    @property
    def covariance(self) -> np.ndarray:
        return self._P.copy()

    def excited_estimate(self, rcond: float) -> tuple[np.ndarray]:
        """(θ,) changed from θ₀ only in the directions the data determine (class docstring)."""
        _check_rcond(rcond)
        if rcond == 0.0:
            return (self.theta,)
        J = np.linalg.inv(self._P)
        s = np.sqrt(np.maximum(np.diag(J), np.finfo(float).tiny))
        c, V = np.linalg.eigh(J / np.outer(s, s))
        VE = V[:, c >= rcond * c[-1]]
        return (self._theta0 + (VE @ (VE.T @ (s * (self._theta - self._theta0)))) / s,)

    def update(self, Phi: np.ndarray, y: np.ndarray) -> None:
        """One RLS step with the sample ``y = Φ θ + e``: Φ (k, p), y (k,)."""
        F = np.atleast_2d(np.asarray(Phi, dtype=float))
        yk = np.asarray(y, dtype=float).reshape(-1)
        if F.shape != (yk.size, self._theta.size):
            raise ValueError(f"expected Φ of shape ({yk.size}, {self._theta.size}), got {F.shape}")
        if not (np.all(np.isfinite(F)) and np.all(np.isfinite(yk))):
            raise ValueError("RLS sample contains NaN or Inf")
        lam, P = self._lambda, self._P
        PFt = P @ F.T
        K = np.linalg.solve(lam * np.eye(yk.size) + F @ PFt, PFt.T).T
        self._theta += K @ (yk - F @ self._theta)
        M = (P - K @ PFt.T) / lam
        M = 0.5 * (M + M.T)
        _bound_trace(M, self._p_max)
        self._P = M
        self.n_updates += 1


def kronecker_rls_step(
    theta: np.ndarray,
    P: np.ndarray,
    r: np.ndarray,
    u: np.ndarray,
    r_next: np.ndarray,
    forgetting: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The paper's literal Eq. (RLS) on ``θ = vec([Ad Bd])`` (column-major vec), for reference.

    ``ψ = zᵀ ⊗ I_r`` (r × rn), ``K = P ψᵀ (ψ P ψᵀ + λ_f I_r)⁻¹``,
    ``θ ← θ + K (r_{k+1} − ψ θ)``, ``P ← λ_f⁻¹ (I − K ψ) P``.

    Args:
        theta: (r n,) parameter vector, n = r + m.
        P: (r n, r n) covariance.
        r, u, r_next: sample as in :meth:`RLSOperatorEstimator.update`.
        forgetting: λ_f in (0, 1].

    Returns:
        ``(theta, P)`` updated (new arrays).

    Cost: O((r n)³) per step for the covariance product — the cost the shared-covariance
    form of :class:`RLSOperatorEstimator` avoids.
    """
    rk = np.asarray(r, dtype=float).reshape(-1)
    z = np.concatenate([rk, np.asarray(u, dtype=float).reshape(-1)])
    psi = np.kron(z[None, :], np.eye(rk.size))
    PpsiT = P @ psi.T
    K = np.linalg.solve(psi @ PpsiT + forgetting * np.eye(rk.size), PpsiT.T).T
    theta_new = theta + K @ (np.asarray(r_next, dtype=float).reshape(-1) - psi @ theta)
    P_new = (P - K @ (psi @ P)) / forgetting
    return theta_new, P_new
