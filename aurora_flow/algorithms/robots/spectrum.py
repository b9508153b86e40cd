"""What the linearization's spectrum says: time scales and the explicit RK4 step limit.

For eigenvalues λ of ∂f/∂x at an operating point:

- τ_fast = 1/max|λ|; τ_dom = 1/min|λ| over the λ with |λ| > 1e-4·max|λ|. Integrators — a
  joint about a vertical axis, a base position, a hovering vehicle's position and yaw — have
  λ = 0, and a joint gravity barely loads (a wrist roll whose mass centre is millimetres off
  its axis) has |λ| ~ 1e-3 rad/s: neither sets a time constant the experiments should last.
- RK4's step limit h* is the largest h with |R(hλ)| ≤ 1, R(z) = 1 + z + z²/2 + z³/6 + z⁴/24,
  for every λ with Re λ ≤ 0 (an unstable physical mode grows under any step). Found by a
  scan in h and a bisection at the first violation; the region reaches 2.785 on the negative
  real axis and 2√2 on the imaginary axis, so h*·max|λ| lies between about 2.5 and 2.83 for
  the lightly damped modes here. It is a property of the linearization at one point: a
  trajectory visiting lighter configurations needs margin.
"""

from __future__ import annotations

import numpy as np


def rk4_amplification(z: np.ndarray) -> np.ndarray:
    """|R(z)| of classical RK4."""
    z = np.asarray(z, dtype=complex)
    return np.abs(1.0 + z * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z / 24.0))))


def rk4_step_limit(eigenvalues: np.ndarray, tol: float = 1e-10) -> float:
    """Largest h with |R(hλ)| ≤ 1 + tol for every λ with Re λ ≤ 0 (``inf`` if all λ = 0)."""
    lam = np.asarray(eigenvalues, dtype=complex).ravel()
    scale = float(np.max(np.abs(lam), initial=0.0))
    lam = lam[(lam.real <= 0.0) & (np.abs(lam) > 1e-12 * max(scale, 1e-300))]
    if lam.size == 0:
        return float("inf")
    rho = float(np.max(np.abs(lam)))

    def stable(h: float) -> bool:
        return bool(np.all(rk4_amplification(h * lam) <= 1.0 + tol))

    grid = np.linspace(0.05, 3.0, 600) / rho
    lo = 0.0
    for h in grid:
        if not stable(h):
            break
        lo = h
    else:
        return float(grid[-1])
    hi = h
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def time_scales(eigenvalues: np.ndarray, integrator_rtol: float = 1e-4) -> tuple[float, float]:
    """(τ_dom, τ_fast) from the spectrum (module docstring)."""
    mag = np.abs(np.asarray(eigenvalues, dtype=complex).ravel())
    top = float(np.max(mag, initial=0.0))
    if top == 0.0:
        raise ValueError("the Jacobian is nilpotent: no time scale")
    slow = float(np.min(mag[mag > integrator_rtol * top]))
    return 1.0 / slow, 1.0 / top
