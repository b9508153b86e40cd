"""Fixed-step explicit integration of a reduced model over one sample, on arrays or CasADi symbols.

Classical RK4 (Butcher 2008, §23) with the input held: k₁ = f(r, u), k₂ = f(r + dt k₁/2, u),
k₃ = f(r + dt k₂/2, u), k₄ = f(r + dt k₃, u), r⁺ = r + dt (k₁ + 2k₂ + 2k₃ + k₄)/6, repeated
``substeps`` times. Written with arithmetic only, so the same call builds a CasADi expression
when r and u are symbols (the model a nonlinear MPC optimizes is the one that was validated).
:func:`rk4_substeps` picks the fewest substeps with dt·ρ ≤ 2.5, inside RK4's real-axis
stability interval [−2.785, 0], for a Jacobian of spectral radius ρ. :func:`heun` is the
two-evaluation second-order alternative (stable for dt·ρ ≤ 2; substeps keep it within 1). :func:`exponential_euler`
gives the propagators of the exponential Euler step r⁺ = e^{hA} r + hφ₁(hA) n(r, u) for
ṙ = A r + n(r, u) (Cox & Matthews 2002). :func:`step_jacobians` differentiates any one-step map
by central differences (error O(h²)).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

RK4_STABLE = 2.5


def rk4(f: Callable[[Any, Any], Any], r: Any, u: Any, sample_time: float, substeps: int) -> Any:
    """r after ``sample_time`` of ṙ = f(r, u) with u held, by ``substeps`` RK4 steps. Cost: 4·substeps f."""
    dt = sample_time / substeps
    for _ in range(substeps):
        k1 = f(r, u)
        k2 = f(r + 0.5 * dt * k1, u)
        k3 = f(r + 0.5 * dt * k2, u)
        k4 = f(r + dt * k3, u)
        r = r + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return r


#: Heun's real stability interval is [−2, 0]; substeps keep h·ρ within half of it
HEUN_STABLE = 1.0


def heun(f: Any, r: np.ndarray, u: np.ndarray, sample_time: float, substeps: int) -> np.ndarray:
    """r after ``sample_time`` of ṙ = f(r, u), u held, by ``substeps`` steps of Heun's method
    (explicit trapezoidal rule, second order): r⁺ = r + h(k₁ + k₂)/2, k₂ = f(r + h k₁, u)."""
    h = sample_time / substeps
    for _ in range(substeps):
        k1 = f(r, u)
        r = r + 0.5 * h * (k1 + f(r + h * k1, u))
    return r


def exponential_euler(A: np.ndarray, sample_time: float) -> tuple[np.ndarray, np.ndarray]:
    """(e^{hA}, hφ₁(hA)), φ₁(z) = (e^z − 1)/z, h = ``sample_time``: the top blocks of
    exp(h [[A, I], [0, 0]]) (Van Loan 1978), no inverse of A (A may be singular). Cost O(r³)."""
    import scipy.linalg as sla

    r = A.shape[0]
    block = np.zeros((2 * r, 2 * r))
    block[:r, :r], block[:r, r:] = A, np.eye(r)
    X = sla.expm(sample_time * block)
    return X[:r, :r], X[:r, r:]


def rk4_substeps(spectral_radius: float, sample_time: float) -> int:
    """The fewest RK4 substeps over ``sample_time`` that keep dt·ρ ≤ :data:`RK4_STABLE`."""
    return max(1, math.ceil(sample_time * spectral_radius / RK4_STABLE))


def step_jacobians(step: Callable[[np.ndarray, np.ndarray], np.ndarray], r0: np.ndarray,
                   u0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(∂step/∂r (r×r), ∂step/∂u (r×m)) at (r0, u0) by central differences with
    h = 1e-6·max(1, ‖r0‖). Cost: 2(r + m) steps."""
    r0, u0 = np.asarray(r0, dtype=float), np.asarray(u0, dtype=float)
    h = 1e-6 * max(1.0, float(np.linalg.norm(r0)))
    Ad = np.column_stack([(step(r0 + h * e, u0) - step(r0 - h * e, u0)) / (2 * h) for e in np.eye(r0.size)])
    Bd = np.column_stack([(step(r0, u0 + h * e) - step(r0, u0 - h * e)) / (2 * h) for e in np.eye(u0.size)])
    return Ad, Bd
