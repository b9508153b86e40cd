"""One-step maps of ẋ = f(x, u) with u held over a sample: RK4, Rosenbrock ROS2, SDIRK2.

- ``"rk4"``: classical RK4, ``substeps`` steps of h = Ts/substeps per sample. Stable while
  every h·λ of the Jacobian lies in |1 + z + z²/2 + z³/6 + z⁴/24| ≤ 1 (:mod:`.spectrum`
  measures the limit); fourth order.
- ``"ros2"``: the two-stage Rosenbrock method of Verwer, Spee, Blom & Hundsdorfer (SIAM J. Sci.
  Comput. 20, 1999), γ = 1 + 1/√2::

      W = I − γ h J(x),   W k₁ = f(x),   W k₂ = f(x + h k₁) − 2 k₁,   x⁺ = x + h (3k₁ + k₂)/2.

  L-stable and second order for any W (a W-method), linearly implicit: one factorization of
  W and two solves per step, no Newton iteration; J is the system's analytical Jacobian,
  dense (LAPACK LU) or sparse (SuperLU). Cheapest of the implicit schemes, but its large γ
  damps resolved oscillations hard (joint-rate errors of 30–40 % at 1 ms under a PRBS on
  the flexible arms, against 3–6 % for SDIRK2), and it trusts J(x) over the whole step.
- ``"sdirk2"``: Alexander's two-stage singly diagonally implicit Runge–Kutta method
  (SIAM J. Numer. Anal. 14, 1977), γ = 1 − 1/√2, stiffly accurate::

      Y₁ = x + hγ f(Y₁),   Y₂ = x + h(1 − γ) k₁ + hγ f(Y₂),   x⁺ = Y₂,   k₁ = (Y₁ − x)/(hγ),

  L-stable, second order, each stage solved by simplified Newton on W = I − hγJ (J at the
  step start, refactorized at the current iterate when a correction shrinks by less than
  half). Unlike ROS2 it evaluates f at the solution, so stiff forces that switch or turn
  within a step are integrated stably: in a quadrotor flip the cord goes slack and snaps
  taut (f only piecewise smooth), ROS2 diverges at every h from 5 ms down to 0.5 ms, SDIRK2
  at 5 ms stays within 3e-5 of a fine RK4 reference. A step whose Newton iteration fails
  is redone as two half steps.

All take f and J as callables, so they serve any model of this package.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from aurora_flow.algorithms.integrators import rk4

Rhs = Callable[[np.ndarray, np.ndarray], np.ndarray]
Jac = Callable[[np.ndarray, np.ndarray], Any]

METHODS = ("rk4", "ros2", "sdirk2")
ROS2_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
SDIRK2_GAMMA = 1.0 - 1.0 / math.sqrt(2.0)


class _Stepper:
    method = ""

    def __init__(self, f: Rhs, n: int, m: int, sample_time: float, substeps: int = 1) -> None:
        if not sample_time > 0:
            raise ValueError(f"sample time must be positive, got {sample_time!r}")
        if substeps < 1:
            raise ValueError(f"substeps must be at least 1, got {substeps!r}")
        self.f, self.n, self.m = f, int(n), int(m)
        self.Ts, self.substeps = float(sample_time), int(substeps)
        self.h = self.Ts / self.substeps

    def reset(self) -> None:
        """Nothing to forget: both schemes are one-step."""

    def _check(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
        if x.shape != (self.n,) or u.shape != (self.m,):
            raise ValueError(f"step needs x ({self.n},) and u ({self.m},), got {x.shape} and {u.shape}")
        return x, u

    def simulate(self, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
        """States (K+1, n) from x0 under the held inputs U (K, m)."""
        U = np.atleast_2d(np.asarray(U, dtype=float))
        X = np.empty((U.shape[0] + 1, self.n))
        X[0] = x0
        for k, u in enumerate(U):
            X[k + 1] = self.step(X[k], u)
        return X

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


class RK4Stepper(_Stepper):
    """Classical RK4 with ``substeps`` steps per sample (module docstring). Cost: 4·substeps f."""

    method = "rk4"

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x, u = self._check(x, u)
        return rk4(self.f, x, u, self.Ts, self.substeps)


def _factorize(J: Any, c: float, n: int) -> Callable[[np.ndarray], np.ndarray]:
    """A solver of (I − c J) z = b, sparse LU for a sparse J, LAPACK LU otherwise."""
    if sp.issparse(J):
        return spla.splu(sp.csc_matrix(sp.identity(n, format="csc") - c * J)).solve
    W = -c * np.asarray(J, dtype=float)
    W[np.diag_indices_from(W)] += 1.0
    factors = sla.lu_factor(W, check_finite=False)
    return lambda b: sla.lu_solve(factors, b, check_finite=False)


class ROS2Stepper(_Stepper):
    """Rosenbrock ROS2 (module docstring) on the analytical Jacobian ``jac``.

    ``jac`` may return a dense array or a scipy sparse matrix; the matching LU is used.
    Cost per substep: one Jacobian, one LU of the N×N matrix W, two f and two solves.
    """

    method = "ros2"

    def __init__(self, f: Rhs, jac: Jac, n: int, m: int, sample_time: float, substeps: int = 1) -> None:
        super().__init__(f, n, m, sample_time, substeps)
        self.jac = jac

    def _solver(self, J: Any) -> Callable[[np.ndarray], np.ndarray]:
        return _factorize(J, ROS2_GAMMA * self.h, self.n)

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x, u = self._check(x, u)
        f, h = self.f, self.h
        for _ in range(self.substeps):
            solve = self._solver(self.jac(x, u))
            k1 = solve(f(x, u))
            k2 = solve(f(x + h * k1, u) - 2.0 * k1)
            x = x + h * (1.5 * k1 + 0.5 * k2)
        if not np.all(np.isfinite(x)):
            raise FloatingPointError("ROS2 step left the finite numbers (step too large for the nonlinearity?)")
        return x


class SDIRK2Stepper(_Stepper):
    """Alexander's L-stable SDIRK2 (module docstring) with simplified Newton per stage.

    Converged when max|δ| ≤ ``tol``·max(1, max|y|). A step whose Newton iteration misses that
    in ``max_newton`` iterations is redone as two half steps, recursively up to
    ``max_halvings`` times (h/1024), then ``FloatingPointError``: non-smooth forces — a cord
    segment going slack and snapping taut — make Newton cycle between the branches at large
    h, and a shorter step restores convergence. Cost per substep: one Jacobian and LU (more
    when Newton contracts slowly), 2–4 f per stage near a trim, 4–8 in fast manoeuvres.
    """

    method = "sdirk2"

    def __init__(self, f: Rhs, jac: Jac, n: int, m: int, sample_time: float, substeps: int = 1,
                 tol: float = 1e-8, max_newton: int = 15, max_halvings: int = 10) -> None:
        super().__init__(f, n, m, sample_time, substeps)
        self.jac, self.tol, self.max_newton = jac, float(tol), int(max_newton)
        self.max_halvings = int(max_halvings)
        self.newton_iterations = 0
        self.factorizations = 0
        self.halvings = 0

    def _stage(self, r: np.ndarray, y: np.ndarray, u: np.ndarray, solve: list[Any], c: float) -> np.ndarray:
        previous = np.inf
        for _ in range(self.max_newton):
            F = y - c * self.f(y, u) - r
            delta = solve[0](F)
            size = float(np.max(np.abs(delta)))
            if size > 0.5 * previous:
                solve[0] = _factorize(self.jac(y, u), c, self.n)
                self.factorizations += 1
                delta = solve[0](F)
                size = float(np.max(np.abs(delta)))
            y = y - delta
            self.newton_iterations += 1
            if not np.all(np.isfinite(y)):
                break
            if size <= self.tol * max(1.0, float(np.max(np.abs(y)))):
                return y
            previous = size
        raise FloatingPointError(f"SDIRK2 stage: simplified Newton did not converge in {self.max_newton} "
                                 f"iterations at h = {c / SDIRK2_GAMMA:g} s")

    def _advance(self, x: np.ndarray, u: np.ndarray, h: float, depth: int) -> np.ndarray:
        c = SDIRK2_GAMMA * h
        try:
            solve = [_factorize(self.jac(x, u), c, self.n)]
            self.factorizations += 1
            y1 = self._stage(x, x, u, solve, c)
            k1 = (y1 - x) / c
            r2 = x + (1.0 - SDIRK2_GAMMA) * h * k1
            return self._stage(r2, r2 + c * k1, u, solve, c)
        except FloatingPointError:
            if depth >= self.max_halvings:
                raise
            self.halvings += 1
            return self._advance(self._advance(x, u, 0.5 * h, depth + 1), u, 0.5 * h, depth + 1)

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x, u = self._check(x, u)
        for _ in range(self.substeps):
            x = self._advance(x, u, self.h, 0)
        return x


def make_stepper(method: str, f: Rhs, jac: Jac, n: int, m: int, sample_time: float, substeps: int = 1) -> _Stepper:
    """``"rk4"``, ``"ros2"`` or ``"sdirk2"`` stepper of f (and J for the implicit ones)."""
    if method == "rk4":
        return RK4Stepper(f, n, m, sample_time, substeps)
    if method == "ros2":
        return ROS2Stepper(f, jac, n, m, sample_time, substeps)
    if method == "sdirk2":
        return SDIRK2Stepper(f, jac, n, m, sample_time, substeps)
    raise ValueError(f"unknown integrator {method!r}; expected one of {METHODS} (or 'auto')")
