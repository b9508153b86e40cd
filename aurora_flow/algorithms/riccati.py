"""Dense discrete algebraic Riccati equation (DARE) by the structure-preserving doubling algorithm.

    X = AᵀXA − (AᵀXB + S)(R + BᵀXB)⁻¹(BᵀXA + Sᵀ) + Q,   R ≻ 0,

for the stabilizing solution X (ρ(A − BK) < 1, K = (R + BᵀXB)⁻¹(BᵀXA + Sᵀ)). The cross term is
removed first: A₀ = A − BR⁻¹Sᵀ, H₀ = Q − SR⁻¹Sᵀ, G₀ = BR⁻¹Bᵀ (the same X). Then the
structure-preserving doubling algorithm (SDA; Chu, Fan, Lin & Wang, Int. J. Control 77 (2004)
767–788; convergence: Lin & Xu, SIAM J. Matrix Anal. Appl. 28 (2006) 26–39)

    W_k = I + G_k H_k,   A_{k+1} = A_k W_k⁻¹ A_k,
    G_{k+1} = G_k + A_k W_k⁻¹ G_k A_kᵀ,   H_{k+1} = H_k + A_kᵀ H_k W_k⁻¹ A_k,

converges quadratically, H_k → X with an error of order ρ(A − BK)^{2^k}: a loop with
ρ = 1 − 10⁻⁶ needs about 21 doublings. Each costs one LU of W_k (I + G_kH_k is nonsingular for
G_k, H_k ⪰ 0) and five n×n products, all BLAS-3.

Why hand-written: ``scipy.linalg.solve_discrete_are`` (the QZ method on the (2n + m)-pencil,
then reordering) is the reference, and it is about 10× slower at the orders the modal ROMs
reach (n = 306, side by side: 2.7–3.8 s against 0.27–0.37 s); no library in the stack has a
dense SDA. Every result is checked: when the doubling does not converge, leaves the finite numbers, its
equation's residual exceeds ``RESIDUAL_TOL`` relative to ‖X‖₁ + ‖Q‖₁, or its X is not
stabilizing (the doubling's limit when (A, Q) is not detectable), the QZ solve is used and
raises what it raises.
"""

from __future__ import annotations

import numpy as np

__all__ = ["RESIDUAL_TOL", "dare_residual", "solve_dare"]

#: Largest accepted ‖residual‖₁ / (‖X‖₁ + ‖Q‖₁) of a doubling solution (QZ solves reach
#: 1e-12–1e-14; the doubling 1e-11–1e-13).
RESIDUAL_TOL = 1e-9
#: Doublings before giving up (ρ(A − BK) = 1 − 10⁻¹² needs about 41).
MAX_DOUBLINGS = 64
#: Relative change of H_k in ‖·‖₁ at which the doubling has converged.
STEP_TOL = 1e-13


def dare_residual(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, X: np.ndarray,
                  S: np.ndarray | None = None) -> float:
    """‖AᵀXA − X − (AᵀXB + S)(R + BᵀXB)⁻¹(BᵀXA + Sᵀ) + Q‖₁ / (‖X‖₁ + ‖Q‖₁). Cost: O(n³)."""
    XA, XB = X @ A, X @ B
    cross = A.T @ XB if S is None else A.T @ XB + S
    res = A.T @ XA - X - cross @ np.linalg.solve(R + B.T @ XB, cross.T) + Q
    return float(np.linalg.norm(res, 1) / max(np.linalg.norm(X, 1) + np.linalg.norm(Q, 1), np.finfo(float).tiny))


def _stabilizing(A: np.ndarray, B: np.ndarray, R: np.ndarray, X: np.ndarray, S: np.ndarray | None) -> bool:
    """ρ(A − BK) < 1 for K = (R + BᵀXB)⁻¹(BᵀXA + Sᵀ). Without detectability of (A, Q) the
    doubling converges to a solution that is not stabilizing, where the QZ solve may still find
    the stabilizing one. Cost: O(n³)."""
    BtX = B.T @ X
    K = np.linalg.solve(R + BtX @ B, BtX @ A if S is None else BtX @ A + S.T)
    return bool(np.abs(np.linalg.eigvals(A - B @ K)).max(initial=0.0) < 1.0)


@np.errstate(over="ignore", invalid="ignore")  # a diverging doubling is caught by the finiteness test
def _doubling(A: np.ndarray, G: np.ndarray, H: np.ndarray) -> np.ndarray | None:
    """H_k of the SDA once its relative change is below STEP_TOL; None if it never is."""
    import scipy.linalg as sla

    n = A.shape[0]
    eye = np.eye(n)
    for _ in range(MAX_DOUBLINGS):
        lu = sla.lu_factor(eye + G @ H, check_finite=False)
        WA = sla.lu_solve(lu, np.hstack((A, G)), check_finite=False)  # W⁻¹[A, G]
        WinvA, WinvG = WA[:, :n], WA[:, n:]
        G_next = G + A @ WinvG @ A.T
        H_next = H + A.T @ (H @ WinvA)
        A = A @ WinvA
        G_next = 0.5 * (G_next + G_next.T)
        H_next = 0.5 * (H_next + H_next.T)
        if not (np.isfinite(H_next).all() and np.isfinite(A).all()):
            return None
        change = np.linalg.norm(H_next - H, 1)
        G, H = G_next, H_next
        if change <= STEP_TOL * np.linalg.norm(H, 1):
            return H
    return None


def solve_dare(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
               S: np.ndarray | None = None) -> np.ndarray:
    """Solution X (n, n) of the DARE above (module docstring), symmetric: the stabilizing one
    whenever it exists. Without one the result may be a non-stabilizing solution, so callers
    test ρ(A − BK) < 1 (:func:`~aurora_flow.algorithms.lqr.dlqr` and
    :func:`~aurora_flow.algorithms.estimation.steady_state_kalman` do).

    Shapes: A (n, n), B (n, m), Q (n, n) symmetric, R (m, m) symmetric positive definite,
    S (n, m) or None. Cost: O(n³) per doubling, ≈ 20–40 doublings; the QZ fallback O((2n + m)³).

    Raises:
        numpy.linalg.LinAlgError, ValueError: from ``scipy.linalg.solve_discrete_are`` when the
            doubling fails and the QZ solve finds no stabilizing solution either.
    """
    import scipy.linalg as sla

    A, B, Q, R = (np.asarray(M, dtype=float) for M in (A, B, Q, R))
    S = None if S is None else np.asarray(S, dtype=float)
    X = None
    if np.isfinite(A).all() and np.isfinite(B).all() and np.isfinite(Q).all():
        try:
            Rinv_BT = np.linalg.solve(R, B.T)
            A0, H0 = (A, Q) if S is None else (A - B @ np.linalg.solve(R, S.T), Q - S @ np.linalg.solve(R, S.T))
            X = _doubling(A0, 0.5 * (B @ Rinv_BT + (B @ Rinv_BT).T), 0.5 * (H0 + H0.T))
        except np.linalg.LinAlgError:
            X = None
        if X is not None and not (dare_residual(A, B, Q, R, X, S) <= RESIDUAL_TOL and _stabilizing(A, B, R, X, S)):
            X = None
    if X is None:
        X = sla.solve_discrete_are(A, B, Q, R, s=S)
    return 0.5 * (X + X.T)
