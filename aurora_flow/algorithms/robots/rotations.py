"""Attitude as a rotation vector φ (R = exp([φ]×)) and the derivatives its kinematics need.

With ω the body angular velocity, Ṙ = R[ω]× gives φ̇ = J_r⁻¹(φ) ω, where (θ = |φ|)

    J_r(φ)   = I − (1 − cos θ)/θ² [φ]× + (θ − sin θ)/θ³ [φ]×²,
    J_r⁻¹(φ) = I + ½[φ]× + β(θ)[φ]×²,   β(θ) = 1/θ² − cot(θ/2)/(2θ),

smooth for θ < 2π: the only singularity is a full turn about a fixed axis, far from any flight
(ZYX Euler angles fail at ±90° pitch, quaternions need a norm constraint). Right
perturbations R(φ + δφ) ≈ R exp([J_r(φ) δφ]×) give the Jacobians used by the quadrotor:
∂(R a)/∂φ = −R[a]× J_r(φ) and ∂(Rᵀ b)/∂φ = [Rᵀ b]× J_r(φ). Small angles use Taylor series
(θ < 1e-4: truncation below 1e-16).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

_SMALL = 1e-4


def hat(a: np.ndarray) -> np.ndarray:
    """[a]×, the 3×3 cross-product matrix."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def exp_so3(phi: np.ndarray) -> np.ndarray:
    """R = exp([φ]×) (Rodrigues)."""
    theta = float(np.linalg.norm(phi))
    P = hat(phi)
    if theta < _SMALL:
        return np.eye(3) + (1.0 - theta**2 / 6.0) * P + (0.5 - theta**2 / 24.0) * (P @ P)
    return np.eye(3) + math.sin(theta) / theta * P + (1.0 - math.cos(theta)) / theta**2 * (P @ P)


def exp_so3_symbolic(phi: Any) -> Any:
    """R = exp([φ]×) as a CasADi expression of a (3, 1) symbol: the same Rodrigues formula and
    small-angle series as :func:`exp_so3`, the branch chosen by ``if_else`` (so the graph is
    differentiable at φ = 0, the hover an NMPC linearizes at)."""
    import casadi as ca

    P = ca.vertcat(ca.horzcat(0, -phi[2], phi[1]), ca.horzcat(phi[2], 0, -phi[0]), ca.horzcat(-phi[1], phi[0], 0))
    theta2 = ca.dot(phi, phi)
    small = theta2 < _SMALL**2
    theta = ca.sqrt(ca.if_else(small, 1.0, theta2))  # the exact branch never sees θ = 0
    a = ca.if_else(small, 1.0 - theta2 / 6.0, ca.sin(theta) / theta)
    b = ca.if_else(small, 0.5 - theta2 / 24.0, (1.0 - ca.cos(theta)) / theta**2)
    return ca.DM.eye(3) + a * P + b * (P @ P)


def right_jacobian(phi: np.ndarray) -> np.ndarray:
    """J_r(φ)."""
    theta = float(np.linalg.norm(phi))
    P = hat(phi)
    if theta < _SMALL:
        return np.eye(3) - (0.5 - theta**2 / 24.0) * P + (1.0 / 6.0 - theta**2 / 120.0) * (P @ P)
    return np.eye(3) - (1.0 - math.cos(theta)) / theta**2 * P + (theta - math.sin(theta)) / theta**3 * (P @ P)


def _beta(theta: float) -> tuple[float, float]:
    """β(θ) and dβ/dθ of J_r⁻¹ (module docstring)."""
    if theta < _SMALL:
        return 1.0 / 12.0 + theta**2 / 720.0, theta / 360.0
    if theta >= 2.0 * math.pi - 1e-6:
        raise ValueError(f"rotation vector of norm {theta:.6f} reached the 2π singularity of its kinematics")
    half = 0.5 * theta
    cot = math.cos(half) / math.sin(half)
    beta = 1.0 / theta**2 - cot / (2.0 * theta)
    dbeta = -2.0 / theta**3 + cot / (2.0 * theta**2) + 1.0 / (4.0 * theta * math.sin(half) ** 2)
    return beta, dbeta


def right_jacobian_inv(phi: np.ndarray) -> np.ndarray:
    """J_r⁻¹(φ)."""
    beta, _ = _beta(float(np.linalg.norm(phi)))
    P = hat(phi)
    return np.eye(3) + 0.5 * P + beta * (P @ P)


def d_right_jacobian_inv_times(phi: np.ndarray, w: np.ndarray) -> np.ndarray:
    """∂(J_r⁻¹(φ) w)/∂φ (3×3) for a fixed w: −½[w]× + β(φwᵀ + (φ·w)I − 2wφᵀ) + [φ]×²w β'(θ) φᵀ/θ."""
    theta = float(np.linalg.norm(phi))
    beta, dbeta = _beta(theta)
    out = -0.5 * hat(w) + beta * (np.outer(phi, w) + float(phi @ w) * np.eye(3) - 2.0 * np.outer(w, phi))
    if theta > 0.0:
        PPw = phi * float(phi @ w) - theta**2 * w
        out += np.outer(PPw, phi) * (dbeta / theta)
    return out
