"""Full-order model of the controlled 1-D viscous Burgers equation (finite differences).

``∂v/∂t + ∂(v²/2)/∂ξ = ν ∂²v/∂ξ² + Σ_j b_j(ξ) u_j(t)`` on ξ ∈ (0, 1), ``v(0) = v(1) = 0``,
measured by window averages. On N interior points ``ξ_i = i h``, ``h = 1/(N+1)``, the
conservative central semi-discretization is::

    x' = f(x, u) = ν L x − D g(x) + B u,    g(x) = x ⊙ x / 2,    y = C x,

``L = tridiag(1, −2, 1)/h²``, ``D = tridiag(−1, 0, 1)/(2h)`` (the boundary zeros drop out),
second order in h. The nonlinearity acts only through the componentwise ``g``, which is what
DEIM interpolates (:func:`nonlinear_argument` gives its snapshots), and the Jacobian
``ν L − D diag(x)`` is tridiagonal. For ``u = 0`` and ``δ_i = x_{i+1} − x_i`` (``x_0 = x_{N+1} = 0``)
the discrete energy obeys ``d/dt ½h‖x‖² = −Σ_i δ_i² (ν/h − δ_i/12)``: dissipative whenever
every jump is below ``12ν/h``, i.e. on any grid that resolves the solution.

:class:`BurgersStepper` steps it at a sample time with the input held (zero-order hold) by
Crank–Nicolson or BDF2, solving each implicit stage by a simplified Newton iteration on a
sparse LU (``scipy.sparse.linalg.splu``) that is kept across iterations and steps and rebuilt
only when convergence slows (:data:`SLOW_CONTRACTION`). Hand-written because scipy's stiff
integrators (``solve_ivp`` BDF/Radau) restart their step-size control and factorizations on
every call over a sample interval, while a sampled input sequence needs fixed steps that reuse
one factorization for many samples.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

SCHEMES = ("crank_nicolson", "bdf2")
#: Simplified Newton refactorizes the iteration matrix at the current iterate when a Newton
#: correction shrinks by less than this factor against the previous one: at ratio θ an
#: iteration gains log10(1/θ) digits, and a refactorization costs about five to seven
#: iterations (assembly + LU against residual + solve), so a slower rate is not worth keeping.
SLOW_CONTRACTION = 0.1


class NewtonConvergenceError(RuntimeError):
    """A Newton iteration of this module missed ``‖δ‖ ≤ tol ‖x‖`` within its iteration budget,
    left the finite numbers, or met a singular iteration matrix."""


@dataclass(frozen=True, eq=False)
class BurgersOperators:
    """Finite-difference operators of the controlled Burgers equation on N interior points.

    Attributes:
        L: (N, N) CSR, 3-point Laplacian ``tridiag(1, −2, 1)/h²`` (Dirichlet).
        D: (N, N) CSR, central first difference ``tridiag(−1, 0, 1)/(2h)``.
        B: (N, m) CSR, column j the actuator profile ``b_j`` on the grid, ``h Σ_i B_ij = 1``.
        C: (p, N) CSR, row k the mean over the grid points of sensor window k.
        xi: (N,) grid ``ξ_i = i h``.
        h: grid spacing ``1/(N+1)``.
        nu: viscosity ν > 0.
    """

    L: sp.csr_array
    D: sp.csr_array
    B: sp.csr_array
    C: sp.csr_array
    xi: np.ndarray
    h: float
    nu: float

    @property
    def n(self) -> int:
        return self.xi.size

    @property
    def m(self) -> int:
        return self.B.shape[1]

    @property
    def p(self) -> int:
        return self.C.shape[0]


def _centres(values: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    """``values`` as a float vector of points in (0, 1); ValueError otherwise."""
    out = np.asarray(values, dtype=float).ravel()
    if out.size == 0 or np.any((out <= 0.0) | (out >= 1.0)):
        raise ValueError(f"{name} must be a non-empty list of points in (0, 1), got {out}")
    return out


def burgers_operators(
    n: int,
    nu: float,
    actuator_centres: Sequence[float] | np.ndarray = (0.125, 0.375, 0.625, 0.875),
    actuator_width: float = 0.1,
    sensor_centres: Sequence[float] | np.ndarray = (0.2, 0.4, 0.6, 0.8),
    sensor_width: float = 0.05,
) -> BurgersOperators:
    """Operators of ``x' = ν L x − D (x ⊙ x)/2 + B u``, ``y = C x`` on N interior points.

    Actuator j is the C¹ cosine bump ``(1 + cos(π(ξ − c_j)/w))/2`` on ``|ξ − c_j| < w``
    (``w = actuator_width``, the support radius), scaled so that ``h Σ_i B_ij = 1``: a unit
    input adds mass ``∫ v dξ`` at unit rate at any N. Sensor k averages the grid values on
    ``|ξ − s_k| ≤ sensor_width`` (so ``C @ 1 = 1``).

    Args:
        n: number of interior grid points N ≥ 1.
        nu: viscosity ν > 0.
        actuator_centres: (m,) points in (0, 1); default m = 4 at ``(j + 1/2)/4``, j = 0..3.
        actuator_width: bump support radius w > 0.
        sensor_centres: (p,) points in (0, 1); default p = 4 at ``k/5``, k = 1..4.
        sensor_width: window half-width > 0.

    Returns:
        :class:`BurgersOperators`; ValueError if a bump or window holds no grid point.

    Cost: O(N (m + p)).
    """
    import scipy.sparse as sp

    if n < 1:
        raise ValueError(f"n must be at least 1, got {n!r}")
    if not nu > 0:
        raise ValueError(f"viscosity nu must be positive, got {nu!r}")
    if not (actuator_width > 0 and sensor_width > 0):
        raise ValueError(f"widths must be positive, got {actuator_width!r}, {sensor_width!r}")
    h = 1.0 / (n + 1)
    xi = h * np.arange(1, n + 1)
    ones = np.ones(n)
    L = sp.diags_array([ones[1:], -2.0 * ones, ones[1:]], offsets=[-1, 0, 1], format="csr") / h**2
    D = sp.diags_array([-ones[1:], ones[1:]], offsets=[-1, 1], format="csr") / (2.0 * h)

    a = _centres(actuator_centres, "actuator_centres")
    r = (xi[:, None] - a[None, :]) / actuator_width
    bumps = np.where(np.abs(r) < 1.0, 0.5 * (1.0 + np.cos(np.pi * r)), 0.0)
    mass = h * bumps.sum(axis=0)
    if np.any(mass == 0.0):
        raise ValueError(f"actuators at {a[mass == 0.0]} cover no grid point; increase n or actuator_width")

    s = _centres(sensor_centres, "sensor_centres")
    windows = (np.abs(xi[None, :] - s[:, None]) <= sensor_width).astype(float)
    count = windows.sum(axis=1)
    if np.any(count == 0.0):
        raise ValueError(f"sensor windows at {s[count == 0.0]} hold no grid point; increase n or sensor_width")
    return BurgersOperators(
        L=L, D=D, B=sp.csr_array(bumps / mass), C=sp.csr_array(windows / count[:, None]), xi=xi, h=h, nu=float(nu)
    )


def _vector(v: np.ndarray, size: int, name: str) -> np.ndarray:
    """1-D float view of ``v``; ValueError unless it holds exactly ``size`` entries in 1-D."""
    out = np.asarray(v, dtype=float)
    if out.shape != (size,):
        raise ValueError(f"{name} must be a 1-D array of length {size}, got shape {out.shape}")
    return out


def nonlinear_argument(x: np.ndarray) -> np.ndarray:
    """``g(x) = x ⊙ x / 2`` componentwise, for any shape (a state (N,) or snapshots (N, K)). Cost O(size)."""
    x = np.asarray(x, dtype=float)
    return 0.5 * x * x


def nonlinear_term(ops: BurgersOperators, x: np.ndarray) -> np.ndarray:
    """``−D g(x)`` for a state (N,) or snapshot columns (N, K); same shape out. Cost O(size)."""
    return -(ops.D @ nonlinear_argument(x))


def rhs(ops: BurgersOperators, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``f(x, u) = ν L x − D g(x) + B u`` for x (N,), u (m,); returns (N,). Cost O(N + nnz(B))."""
    x = _vector(x, ops.n, "x")
    return ops.nu * (ops.L @ x) + nonlinear_term(ops, x) + ops.B @ _vector(u, ops.m, "u")


def jacobian(ops: BurgersOperators, x: np.ndarray) -> sp.csr_array:
    """Exact ``∂f/∂x = ν L − D diag(x)`` (g'(x) = diag(x)) at x (N,): (N, N) tridiagonal CSR. Cost O(N)."""
    import scipy.sparse as sp

    x = _vector(x, ops.n, "x")
    return sp.csr_array(ops.nu * ops.L - ops.D @ sp.diags_array(x))


def linearize(ops: BurgersOperators, x_bar: np.ndarray) -> tuple[sp.csr_array, sp.csr_array, sp.csr_array]:
    """``(A, B, C)`` of ``δx' = A δx + B δu``, ``δy = C δx`` about ``x_bar`` (N,):
    A = :func:`jacobian` at x_bar (N, N) CSR, B (N, m) and C (p, N) the model's (the input and
    output maps are linear). Pair with :func:`equilibrium` for the trim. Cost O(N)."""
    return jacobian(ops, x_bar), ops.B, ops.C


class _IterationMatrix:
    """``c0 I − c1 J(y)`` as CSC on the fixed pattern of I ∪ L ∪ D, filled in O(nnz) per call
    (scipy's sparse arithmetic for the same matrix costs ~0.7 ms at N = 1000, more than its LU)."""

    def __init__(self, ops: BurgersOperators) -> None:
        import scipy.sparse as sp

        n = ops.n
        pattern = sp.csc_array(sp.identity(n, format="csc") + abs(ops.L) + abs(ops.D))
        pattern.sort_indices()
        self._shape = (n, n)
        self._indices, self._indptr = pattern.indices, pattern.indptr
        rows, self._cols = pattern.indices, np.repeat(np.arange(n), np.diff(pattern.indptr))
        self._eye = (rows == self._cols).astype(float)
        self._nuL = ops.nu * np.asarray(ops.L[rows, self._cols], dtype=float)
        self._D = np.asarray(ops.D[rows, self._cols], dtype=float)

    def __call__(self, y: np.ndarray, c0: float, c1: float) -> sp.csc_array:
        import scipy.sparse as sp

        data = c0 * self._eye - c1 * (self._nuL - self._D * y[self._cols])
        return sp.csc_array((data, self._indices, self._indptr), shape=self._shape)


class _SimplifiedNewton:
    """Solve ``F(y) = 0`` by ``y ← y − M⁻¹ F(y)`` with M ≈ F'(·) kept factorized between calls.

    The LU of ``M = matrix(y)`` is built at the first iterate of the first call and reused;
    when ``‖δ_k‖ > SLOW_CONTRACTION ‖δ_{k−1}‖`` it is rebuilt at the current iterate and δ_k
    recomputed (with a fresh matrix every time, this is Newton's method). Converged when
    ``‖δ‖ ≤ tol ‖y‖``; at contraction θ ≤ SLOW_CONTRACTION the remaining error ≈ θ/(1 − θ)‖δ‖ is
    below ‖δ‖. ``max_newton`` bounds the residual evaluations per call. The iteration matrices
    here are banded (1-D grid), so SuperLU runs in natural order: no fill beyond the band,
    half the factorization time of COLAMD at N = 4000.
    """

    def __init__(self, matrix: Callable[[np.ndarray], sp.csc_array], tol: float, max_newton: int) -> None:
        self._matrix, self.tol, self.max_newton = matrix, tol, max_newton
        self._lu: spla.SuperLU | None = None
        self.iterations = 0
        self.factorizations = 0

    def _factorize(self, y: np.ndarray, what: str) -> None:
        import scipy.sparse.linalg as spla

        try:
            self._lu = spla.splu(self._matrix(y), permc_spec="NATURAL")
        except RuntimeError as err:  # SuperLU: "Factor is exactly singular"
            self._lu = None
            raise NewtonConvergenceError(f"{what}: singular Newton iteration matrix ({err})") from err
        self.factorizations += 1

    def solve(self, residual: Callable[[np.ndarray], np.ndarray], y: np.ndarray, what: str) -> np.ndarray:
        if not np.all(np.isfinite(y)):
            raise NewtonConvergenceError(f"{what}: starting point is not finite")
        if self._lu is None:
            self._factorize(y, what)
        previous = relative = np.inf
        for _ in range(self.max_newton):
            F = residual(y)
            delta = self._lu.solve(F)
            size = np.linalg.norm(delta)
            if size > SLOW_CONTRACTION * previous:
                self._factorize(y, what)
                delta = self._lu.solve(F)
                size = np.linalg.norm(delta)
            y = y - delta
            self.iterations += 1
            scale = np.linalg.norm(y)
            if not (np.isfinite(size) and np.isfinite(scale)):
                self._lu = None
                raise NewtonConvergenceError(f"{what}: Newton iterate is not finite")
            if size <= self.tol * scale:
                return y
            previous, relative = size, (size / scale if scale > 0 else np.inf)
        self._lu = None
        raise NewtonConvergenceError(
            f"{what}: Newton did not converge in {self.max_newton} iterations "
            f"(last ‖δ‖/‖x‖ = {relative:.2e}, tol {self.tol:.1e})"
        )


class BurgersStepper:
    """One sample step ``x_{k+1} = Φ(x_k, u_k)`` of the Burgers model under ZOH input.

    Each sample interval Ts is split into ``substeps`` steps of ``dt = Ts/substeps`` with
    ``u = u_k`` held:

    - ``'crank_nicolson'``: ``y − x − dt/2 (f(y, u) + f(x, u)) = 0``. One-step, second order,
      A-stable but not L-stable (stiff modes are barely damped).
    - ``'bdf2'``: ``3y − 4x + x₋ − 2 dt f(y, u) − dt B (u − u₋) = 0``, with ``x₋, u₋`` the
      previous substep's start and input; the last term moves ``x₋`` onto the trajectory driven
      by ``u`` (second order across input jumps, as in ``simulation.BDF2Stepper``). L-stable.
      It restarts with one Crank–Nicolson substep when called with an ``x`` other than the one it
      returned last (or after :meth:`reset`), so it is BDF2 only for sequential calls.

    Both are solved for y from ``y₀ = x`` by the simplified Newton iteration of this module
    (iteration matrix ``I − γ dt J``, γ = 1/2 or 2/3, LU reused across iterations and steps,
    rebuilt at the current iterate when a correction shrinks by less than
    :data:`SLOW_CONTRACTION`); :class:`NewtonConvergenceError` when ``‖δ‖ ≤ tol ‖y‖`` is not
    met in ``max_newton`` iterations.

    Args:
        ops: the model (:func:`burgers_operators`).
        sample_time: Ts > 0.
        substeps: integration steps per sample, ≥ 1.
        scheme: ``'crank_nicolson'`` or ``'bdf2'``.
        tol: relative Newton tolerance.
        max_newton: Newton iterations allowed per substep.

    Attributes: ``n``, ``m``, ``Ts``, ``method`` (as ``simulation.LinearStepper``, so
    ``simulation.simulate`` runs it too), ``newton_iterations`` and ``factorizations`` (totals).

    Cost: per Newton iteration O(N) — one residual (sparse mat-vecs, nnz(L) + nnz(D) = 5N) and
    two triangular solves on banded factors; a refactorization is O(N) too, five to seven
    iterations' worth. At N = 1000, ν = 0.01, Ts = 0.01 and a piecewise-constant input: ~7 Newton
    iterations and one refactorization per five steps, 0.5–0.8 ms a step (1.4–2.3 ms at N = 4000).
    """

    def __init__(
        self,
        ops: BurgersOperators,
        sample_time: float,
        substeps: int = 1,
        scheme: str = "crank_nicolson",
        tol: float = 1e-10,
        max_newton: int = 20,
    ) -> None:
        import scipy.sparse as sp

        if not sample_time > 0:
            raise ValueError(f"sample time must be positive, got {sample_time!r}")
        if substeps < 1 or max_newton < 1:
            raise ValueError(f"substeps and max_newton must be at least 1, got {substeps!r}, {max_newton!r}")
        if scheme not in SCHEMES:
            raise ValueError(f"unknown scheme {scheme!r}; expected one of {SCHEMES}")
        self.ops, self.n, self.m = ops, ops.n, ops.m
        self.Ts, self.substeps, self.method = float(sample_time), int(substeps), scheme
        self.dt = self.Ts / self.substeps
        self._nuL = sp.csr_array(ops.nu * ops.L)
        matrix = _IterationMatrix(ops)
        self._cn = _SimplifiedNewton(lambda y: matrix(y, 1.0, 0.5 * self.dt), tol, max_newton)
        self._bdf2 = _SimplifiedNewton(lambda y: matrix(y, 1.0, 2.0 / 3.0 * self.dt), tol, max_newton)
        self.reset()

    @property
    def newton_iterations(self) -> int:
        return self._cn.iterations + self._bdf2.iterations

    @property
    def factorizations(self) -> int:
        return self._cn.factorizations + self._bdf2.factorizations

    def reset(self) -> None:
        """Forget the BDF2 history (the next step starts with Crank–Nicolson)."""
        self._x_prev: np.ndarray | None = None
        self._Bu_prev: np.ndarray | None = None
        self._x_last: np.ndarray | None = None

    def _f(self, x: np.ndarray, Bu: np.ndarray) -> np.ndarray:
        return self._nuL @ x - self.ops.D @ (0.5 * x * x) + Bu

    def _crank_nicolson(self, x: np.ndarray, Bu: np.ndarray) -> np.ndarray:
        half = 0.5 * self.dt
        r = x + half * self._f(x, Bu)
        return self._cn.solve(lambda y: y - half * self._f(y, Bu) - r, x, "Crank–Nicolson step")

    def _bdf2_step(self, x: np.ndarray, Bu: np.ndarray) -> np.ndarray:
        c = 2.0 / 3.0 * self.dt
        r = (4.0 * x - self._x_prev + self.dt * (Bu - self._Bu_prev)) / 3.0
        return self._bdf2.solve(lambda y: y - c * self._f(y, Bu) - r, x, "BDF2 step")

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``x_{k+1}`` (N,) from ``x_k`` (N,) with ``u_k`` (m,) held over the sample."""
        x = _vector(x, self.n, "x")
        Bu = self.ops.B @ _vector(u, self.m, "u")
        if self.method == "crank_nicolson":
            for _ in range(self.substeps):
                x = self._crank_nicolson(x, Bu)
            return x
        if self._x_last is None or not np.array_equal(x, self._x_last):
            self._x_prev = None
        x = x.copy()
        for _ in range(self.substeps):
            x_new = self._crank_nicolson(x, Bu) if self._x_prev is None else self._bdf2_step(x, Bu)
            self._x_prev, self._Bu_prev, x = x, Bu, x_new
        self._x_last = x.copy()
        return x

    def simulate(self, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Trajectory from x0 (N,) under held inputs U (K, m), row k over ``[k Ts, (k+1) Ts)``.

        Returns the snapshot matrix X (N, K + 1), ``X[:, 0] = x0`` (the layout of ``pod``;
        ``simulation.simulate`` gives its transpose). Calls :meth:`reset` first. Cost: K steps.
        """
        U = np.asarray(U, dtype=float)
        if U.ndim != 2 or U.shape[1] != self.m:
            raise ValueError(f"U must have shape (K, {self.m}), got {U.shape}")
        self.reset()
        X = np.empty((self.n, U.shape[0] + 1))
        X[:, 0] = _vector(x0, self.n, "x0")
        for k, u in enumerate(U):
            X[:, k + 1] = self.step(X[:, k], u)
        return X


def equilibrium(
    ops: BurgersOperators,
    u_bar: np.ndarray,
    x_guess: np.ndarray | None = None,
    tol: float = 1e-10,
    max_newton: int = 30,
) -> np.ndarray:
    """Trim state: ``x̄`` (N,) with ``f(x̄, ū) = 0`` for the constant input ``u_bar`` (m,).

    Newton on ``f(·, ū)`` with the Jacobian ``ν L − D diag(x)`` under the stepper's
    simplified-Newton rule (refactorized at the current iterate when a correction shrinks by
    less than :data:`SLOW_CONTRACTION`), from ``x_guess`` (default 0, whose first iterate is
    the Stokes solution ``−(νL)⁻¹ B ū``). :class:`NewtonConvergenceError` when
    ``‖δ‖ ≤ tol ‖x‖`` is not met in ``max_newton`` iterations. Cost: O(N) per iteration.
    """
    Bu = ops.B @ _vector(u_bar, ops.m, "u_bar")
    x = np.zeros(ops.n) if x_guess is None else _vector(x_guess, ops.n, "x_guess")
    matrix = _IterationMatrix(ops)
    nuL = ops.nu * ops.L
    newton = _SimplifiedNewton(lambda y: matrix(y, 0.0, -1.0), tol, max_newton)
    return newton.solve(lambda y: nuL @ y - ops.D @ (0.5 * y * y) + Bu, x, "equilibrium")
