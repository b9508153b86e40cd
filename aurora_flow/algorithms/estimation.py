"""Steady-state Kalman gain and a fixed-gain linear observer for discrete models.

The Riccati solve is :func:`~aurora_flow.algorithms.riccati.solve_dare` on the dual pair (Adᵀ, Cdᵀ); the
module exists to fix the estimator *form* unambiguously (predictor vs. current), which
libraries differ on, and to add a detectability check with a readable error.

Model: x_{k+1} = Ad x_k + Bd u_k + w_k,  y_k = Cd x_k + Dd u_k + v_k,
w ~ N(0, Qw), v ~ N(0, Rv), uncorrelated.

Forms (Franklin, Powell & Workman, *Digital Control of Dynamic Systems*, §8.2 & §9.3):
- predictor (one-step-ahead):
  x̂_{k+1|k} = Ad x̂_{k|k-1} + Bd u_k + L (y_k − Cd x̂_{k|k-1} − Dd u_k);
- current (filter):
  x̂_{k|k} = x̂_{k|k-1} + M (y_k − Cd x̂_{k|k-1} − Dd u_k),
  with L = Ad M.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aurora_flow.algorithms.lqr import is_stabilizable

__all__ = ["KalmanGain", "KalmanNoise", "LinearObserver", "kalman_noise", "steady_state_kalman"]


@dataclass(frozen=True)
class KalmanGain:
    """Result of :func:`steady_state_kalman`.

    Attributes:
        L: (n, p) predictor-form gain, L = Ad P Cdᵀ (Cd P Cdᵀ + Rv)⁻¹.
        P: (n, n) steady-state *prior* error covariance, P = Cov(x_k − x̂_{k|k-1}).
        M: (n, p) current-form (filter) gain, M = P Cdᵀ (Cd P Cdᵀ + Rv)⁻¹; L = Ad M.
        error_eigenvalues: (n,) eigenvalues of Ad − L Cd (predictor error dynamics).
    """

    L: np.ndarray
    P: np.ndarray
    M: np.ndarray
    error_eigenvalues: np.ndarray


@dataclass(frozen=True)
class KalmanNoise:
    """Noise covariances of :func:`kalman_noise`: state Qw (r×r), measurement Rv (p×p) and
    output-disturbance drift Qd (p×p, None when not asked for)."""

    Qw: np.ndarray
    Rv: np.ndarray
    Qd: np.ndarray | None


def kalman_noise(coords: np.ndarray, Y: np.ndarray, *, process: float, measurement: float,
                 disturbance: float | None = None) -> KalmanNoise:
    """The Kalman filter's noise sizing, relative to the training data (one rule for every
    controller): Qw = process²·diag(var r), r = Ψᵀx the reduced coordinates of the snapshots
    (``coords``, r×K); Rv = diag((measurement·rms y)²) and Qd = diag((disturbance·rms y)²) per
    output (Y, K×p). Variances are floored (1e-12 of the largest, 1e-300) so every covariance
    stays definite when a coordinate or an output is not excited. Relative sizing makes the
    filter invariant to the units of x and y."""
    var_r = coords.var(axis=1)
    var_r = np.maximum(var_r, 1e-12 * max(float(var_r.max()), 1e-300))
    rms_y = np.sqrt(np.mean(Y**2, axis=0))
    Rv = np.diag(np.maximum((measurement * rms_y) ** 2, 1e-300))
    Qd = None if disturbance is None else np.diag(np.maximum((disturbance * rms_y) ** 2, 1e-300))
    return KalmanNoise(process**2 * np.diag(var_r), Rv, Qd)


def steady_state_kalman(
    Ad: np.ndarray, Cd: np.ndarray, Qw: np.ndarray, Rv: np.ndarray
) -> KalmanGain:
    """Steady-state Kalman gain from the filter DARE (dual of LQR).

    P = Ad P Adᵀ − Ad P Cdᵀ (Cd P Cdᵀ + Rv)⁻¹ Cd P Adᵀ + Qw, i.e.
    :func:`~aurora_flow.algorithms.riccati.solve_dare` applied to (Adᵀ, Cdᵀ, Qw, Rv); gains as in :class:`KalmanGain` (same L as
    python-control's ``dlqe`` with G = I).

    Shapes: Ad (n, n), Cd (p, n), Qw (n, n) PSD (pass G Qw Gᵀ for noise entering through
    G), Rv (p, p) PD. Cost: O(n³).

    Raises:
        ValueError: if (Ad, Cd) is not detectable or the DARE has no stabilizing solution.
    """
    from aurora_flow.algorithms.riccati import solve_dare

    A = np.atleast_2d(np.asarray(Ad, dtype=float))
    C = np.atleast_2d(np.asarray(Cd, dtype=float))
    Qw = np.atleast_2d(np.asarray(Qw, dtype=float))
    Rv = np.atleast_2d(np.asarray(Rv, dtype=float))
    n = A.shape[0]
    p = C.shape[0]
    if A.shape != (n, n) or C.shape[1] != n or Qw.shape != (n, n) or Rv.shape != (p, p):
        raise ValueError(
            f"shape mismatch: Ad {A.shape}, Cd {C.shape}, Qw {Qw.shape}, Rv {Rv.shape}"
        )
    if not is_stabilizable(A.T, C.T):
        raise ValueError(
            "(Ad, Cd) is not detectable: an eigenvalue of Ad with |λ| >= 1 is unobservable "
            "(PBH test); no stabilizing observer gain exists"
        )
    try:
        P = solve_dare(A.T, C.T, Qw, Rv)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(
            "the filter DARE has no stabilizing solution (check Rv ≻ 0 and that every "
            f"unstable mode is excited by Qw): {exc}"
        ) from exc
    P = 0.5 * (P + P.T)
    S = C @ P @ C.T + Rv
    M = np.linalg.solve(S, C @ P).T  # P Cᵀ S⁻¹ (S symmetric)
    L = A @ M
    eig = np.linalg.eigvals(A - L @ C)
    if eig.size and max(abs(eig)) >= 1.0:
        raise ValueError(
            f"the filter DARE solution is not stabilizing (spectral radius {max(abs(eig)):.6g})"
        )
    return KalmanGain(L=L, P=P, M=M, error_eigenvalues=eig)


class LinearObserver:
    """Fixed-gain Luenberger/Kalman observer in predictor form.

    State: the prior x̂_{k|k-1}. ``update(y_k, u_k)`` applies
    x̂_{k+1|k} = Ad x̂_{k|k-1} + Bd u_k + L (y_k − Cd x̂_{k|k-1} − Dd u_k)
    and returns x̂_{k+1|k}, the estimate to use for the control at step k+1. The error
    e_k = x_k − x̂_{k|k-1} obeys e_{k+1} = (Ad − L Cd) e_k without noise.

    Shapes: Ad (n, n), Bd (n, m), Cd (p, n), L (n, p), Dd (p, m) or None.
    Cost: O(n² + n m + n p) per update.
    """

    def __init__(
        self,
        Ad: np.ndarray,
        Bd: np.ndarray,
        Cd: np.ndarray,
        L: np.ndarray,
        Dd: np.ndarray | None = None,
    ) -> None:
        self.Ad = np.atleast_2d(np.asarray(Ad, dtype=float))
        self.Bd = np.asarray(Bd, dtype=float).reshape(self.Ad.shape[0], -1)
        self.Cd = np.atleast_2d(np.asarray(Cd, dtype=float))
        self.L = np.asarray(L, dtype=float).reshape(self.Ad.shape[0], self.Cd.shape[0])
        m = self.Bd.shape[1]
        self.Dd = (
            np.zeros((self.Cd.shape[0], m))
            if Dd is None
            else np.asarray(Dd, dtype=float).reshape(self.Cd.shape[0], m)
        )
        self._x = np.zeros(self.Ad.shape[0])

    @property
    def estimate(self) -> np.ndarray:
        """Current prior estimate x̂_{k|k-1}, shape (n,) (a copy)."""
        return self._x.copy()

    def reset(self, x0: np.ndarray | None = None) -> None:
        """Set the prior x̂_{0|-1} = x0 (zeros when None)."""
        n = self.Ad.shape[0]
        self._x = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).reshape(n).copy()

    def update(self, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Consume measurement y_k (p,) and applied input u_k (m,); return x̂_{k+1|k} (n,)."""
        y = np.asarray(y, dtype=float).reshape(self.Cd.shape[0])
        u = np.asarray(u, dtype=float).reshape(self.Bd.shape[1])
        innovation = y - self.Cd @ self._x - self.Dd @ u
        self._x = self.Ad @ self._x + self.Bd @ u + self.L @ innovation
        return self._x.copy()
