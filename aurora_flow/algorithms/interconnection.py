"""Feedback of a sampled plant (A, B, C) with an output-feedback compensator (A_K, B_K, C_K, D_K).

The compensator is ξ_{k+1} = A_K ξ_k + B_K y_k, u_k = C_K ξ_k + D_K y_k (y_ref = 0, no
saturation); the plant x_{k+1} = A x_k + B u_k, y_k = C x_k. The verification of a controller
that is nonlinear, or linear with states of its own, needs only these two interconnections: the
closed loop (its spectral radius) and the loop broken at the plant input (margins, σ_min(I + L)).
A compensator without states (a static law) has A_K of shape (0, 0).
"""

from __future__ import annotations

import numpy as np

Compensator = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _shaped(compensator: Compensator, n_y: int, n_u: int) -> Compensator:
    AK, BK, CK, DK = (np.asarray(M, dtype=float) for M in compensator)
    q = AK.shape[0] if AK.size else 0
    return AK.reshape(q, q), BK.reshape(q, n_y), CK.reshape(n_u, q), DK.reshape(n_u, n_y)


def closed_loop(A: np.ndarray, B: np.ndarray, C: np.ndarray, compensator: Compensator) -> np.ndarray:
    """State matrix of [x; ξ]: [[A + B D_K C, B C_K], [B_K C, A_K]]."""
    AK, BK, CK, DK = _shaped(compensator, C.shape[0], B.shape[1])
    return np.block([[A + B @ DK @ C, B @ CK], [BK @ C, AK]])


def loop_at_input(A: np.ndarray, B: np.ndarray, C: np.ndarray,
                  compensator: Compensator) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A_L, B_L, C_L, D_L) of L = −K(z) P(z) broken at the plant input (m × m, negative feedback:
    the loop closes as u = −L u), states [x; ξ]."""
    AK, BK, CK, DK = _shaped(compensator, C.shape[0], B.shape[1])
    n, q, m = A.shape[0], AK.shape[0], B.shape[1]
    AL = np.block([[A, np.zeros((n, q))], [BK @ C, AK]])
    BL = np.vstack([B, np.zeros((q, m))])
    CL = np.hstack([-DK @ C, -CK])
    return AL, BL, CL, np.zeros((m, m))
