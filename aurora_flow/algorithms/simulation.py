"""Discrete-time open-loop stepping of full-order linear (descriptor) systems.

``E x' = A x + B u`` (``E = I`` when omitted) with the input held constant over each
sample interval ``[k Ts, (k+1) Ts)`` (zero-order hold). One interface, two regimes:

- :class:`DenseZOHStepper`: exact ZOH (``discretization.zoh``), dense, O(N^2) per step;
  for N small enough for an O(N^3) matrix exponential — block by block, with a sparse Ad
  and O(nnz(Ad)) per step, when the state decouples (``discretization.zoh_decoupled``).
- :class:`CrankNicolsonStepper` and :class:`BDF2Stepper`: implicit A-stable second-order
  schemes on scipy.sparse operators, one sparse LU (SuperLU via ``scipy.sparse.linalg.splu``)
  factorized once and reused, O(nnz(L + U)) per step; for large sparse and descriptor systems.

:func:`make_stepper` picks the regime from N (overridable); :func:`simulate` runs a
stepper over an input sequence. Hand-written because scipy's ODE solvers neither reuse
one factorization across a sampled input sequence nor accept a descriptor matrix, and
``scipy.signal.dlsim`` is dense only.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from aurora_flow.algorithms.discretization import decoupled_blocks, zoh, zoh_decoupled

METHODS = ("auto", "zoh", "crank_nicolson", "bdf2")
# below this N a dense product beats a sparse one's constant overhead even on a 2×2-block Ad
# (per step: CD player, N = 120, 3.5 µs dense vs 4.9 µs CSR; ISS 1R, N = 270, 17 vs 10 µs)
SPARSE_STEP_MIN_N = 200

Matrix = np.ndarray | sp.sparray | sp.spmatrix


def _check_Ts(Ts: float) -> float:
    if not Ts > 0:
        raise ValueError(f"sample time Ts must be positive, got {Ts!r}")
    return float(Ts)


def _vector(v: np.ndarray, size: int, name: str) -> np.ndarray:
    """1-D float view of ``v``; ValueError unless it holds exactly ``size`` entries in 1-D."""
    out = np.asarray(v, dtype=float)
    if out.shape != (size,):
        raise ValueError(f"{name} must be a 1-D array of length {size}, got shape {out.shape}")
    return out


def _sparse_square(M: Matrix, n: int, name: str) -> sp.csc_array:
    """(n, n) matrix as a float CSC array (dense input is converted, never the reverse)."""
    out = sp.csc_array(M, dtype=float)
    if out.shape != (n, n):
        raise ValueError(f"{name} has shape {out.shape}, expected {(n, n)}")
    return out


def _input_matrix(B: Matrix, n: int, m: int | None = None) -> np.ndarray | sp.csr_array:
    """(n, m) input matrix: sparse stays sparse (CSR for products), dense stays dense.

    A 1-D ``B`` is one input column; ``m`` (when given) is the required column count.
    """
    out = sp.csr_array(B, dtype=float) if sp.issparse(B) else np.asarray(B, dtype=float)
    if out.ndim == 1:
        out = out.reshape(-1, 1)
    if out.shape[0] != n:
        raise ValueError(f"B has {out.shape[0]} rows, expected {n}")
    if m is not None and out.shape[1] != m:
        raise ValueError(f"B has {out.shape[1]} columns, expected {m}")
    return out


class LinearStepper(ABC):
    """One sample step ``x_{k+1} = Φ(x_k, u_k)`` of ``E x' = A x + B u`` under ZOH input.

    Attributes:
        n: state dimension N.
        m: number of inputs.
        Ts: sample time.
        method: ``'zoh'``, ``'crank_nicolson'`` or ``'bdf2'``.
    """

    n: int
    m: int
    Ts: float
    method: str

    @abstractmethod
    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Return ``x_{k+1}`` (shape (n,)) from ``x_k`` (n,) and the held input ``u_k`` (m,)."""

    @abstractmethod
    def update_operators(self, A: Matrix, B: Matrix | None = None, E: Matrix | None = None) -> None:
        """Replace ``A`` (and ``B``, ``E`` when given) by new values ``A(θ)``, ``B(θ)``, ``E(θ)``.

        Dimensions must stay the same; ``None`` keeps the current matrix. The discrete
        operators are recomputed (ZOH) or refactorized (implicit schemes) at once.
        """

    def reset(self) -> None:
        """Forget any step history (no-op for one-step methods)."""


class DenseZOHStepper(LinearStepper):
    """Exact ZOH stepping ``x_{k+1} = Ad x_k + Bd u_k`` with ``(Ad, Bd) = zoh(A, B, Ts, E)``.

    Inputs may be sparse; they are densified (this is the small-N path). The discrete
    operators are exposed as ``Ad`` (N, N) and ``Bd`` (N, m), dense. When A (and E) decouple
    into independent subsystems none larger than half the state (the modal forms of the ISS and
    CD player models), the exponential is taken block by block and, from ``SPARSE_STEP_MIN_N``
    states on, the steps use the sparse Ad.
    Cost: O((N + m)^3) setup (matrix exponential; Σ (bᵢ + m)³ decoupled), O(N^2 + N m) per step
    (O(nnz(Ad) + N m) decoupled: on ISS 12A, N = 1412, 5 648 instead of 2·10⁶ entries).
    """

    method = "zoh"

    def __init__(self, A: Matrix, B: Matrix, Ts: float, E: Matrix | None = None) -> None:
        self.Ts = _check_Ts(Ts)
        self.n = A.shape[0]
        self._B = _input_matrix(B, self.n)
        self.m = self._B.shape[1]
        self._E: Matrix | None = None
        self.update_operators(A, None, E)

    def update_operators(self, A: Matrix, B: Matrix | None = None, E: Matrix | None = None) -> None:
        if A.shape != (self.n, self.n):
            raise ValueError(f"A has shape {A.shape}, expected {(self.n, self.n)}")
        if B is not None:
            self._B = _input_matrix(B, self.n, self.m)
        if E is not None:
            self._E = E
        blocks = decoupled_blocks(A, self._E)
        if blocks is None:
            self.Ad, self.Bd = zoh(A, self._B, self.Ts, self._E)
            self._Ad_step: np.ndarray | sp.csr_array = self.Ad
        else:
            Ad_sparse, self.Bd = zoh_decoupled(A, self._B, self.Ts, blocks, self._E)
            self.Ad = Ad_sparse.toarray()
            self._Ad_step = Ad_sparse if self.n >= SPARSE_STEP_MIN_N else self.Ad

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self._Ad_step @ _vector(x, self.n, "x") + self.Bd @ _vector(u, self.m, "u")


class _SparseImplicitStepper(LinearStepper):
    """Shared operator handling of the implicit sparse schemes (CSC ``A``, ``E``; ``E = I`` default)."""

    def __init__(
        self, A: Matrix, B: Matrix, Ts: float, E: Matrix | None = None, permc_spec: str = "COLAMD"
    ) -> None:
        self.Ts = _check_Ts(Ts)
        self.n = A.shape[0]
        self.permc_spec = permc_spec
        self._B = _input_matrix(B, self.n)
        self.m = self._B.shape[1]
        self._E = sp.identity(self.n, format="csc", dtype=float)
        self.update_operators(A, None, E)

    def update_operators(self, A: Matrix, B: Matrix | None = None, E: Matrix | None = None) -> None:
        if B is not None:
            self._B = _input_matrix(B, self.n, self.m)
        if E is not None:
            self._E = _sparse_square(E, self.n, "E")
        self._A = _sparse_square(A, self.n, "A")
        self._factorize()

    @abstractmethod
    def _factorize(self) -> None:
        """Build the scheme's matrices and sparse LU from ``self._A``, ``self._B``, ``self._E``."""

    def _splu(self, M: sp.csc_array) -> spla.SuperLU:
        return spla.splu(M, permc_spec=self.permc_spec)


class CrankNicolsonStepper(_SparseImplicitStepper):
    """Crank–Nicolson (trapezoidal rule) under ZOH input, sparse.

    ``(E - Ts/2 A) x_{k+1} = (E + Ts/2 A) x_k + Ts B u_k`` — the trapezoidal rule with
    ``u(t) = u_k`` at both ends of the interval. One-step, so it is second order in ``Ts``
    for any held input sequence (on stiff PDE discretizations with rough data and a varying
    input, the usual stiff order reduction, towards ~1.75 in our heat-equation runs, can appear).
    A-stable, not L-stable (Hairer & Wanner, *Solving ODEs II*, IV.3): modes with
    ``|λ| Ts ≫ 2`` are damped only by ``|(2 + λTs)/(2 - λTs)| ≈ 1``.

    Args:
        A, E: (N, N) dense or scipy.sparse (converted to CSC; ``E = I`` if omitted).
        B: (N, m) dense or sparse.
        Ts: sample time.
        permc_spec: SuperLU column ordering passed to ``splu`` (default ``COLAMD``;
            ``MMD_AT_PLUS_A`` gives less fill on structurally symmetric patterns).

    Cost: one sparse LU of ``E - Ts/2 A`` at setup and on ``update_operators``;
    per step one sparse mat-vec O(nnz(A) + nnz(E)), O(nnz(B)) and two triangular solves
    O(nnz(L + U)).
    """

    method = "crank_nicolson"

    def _factorize(self) -> None:
        half = 0.5 * self.Ts
        self._rhs_matrix = sp.csr_array(self._E + half * self._A)
        self._TsB = self.Ts * self._B
        self._lu = self._splu(self._E - half * self._A)

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        rhs = self._rhs_matrix @ _vector(x, self.n, "x") + self._TsB @ _vector(u, self.m, "u")
        return self._lu.solve(rhs)


class BDF2Stepper(_SparseImplicitStepper):
    """Two-step backward differentiation formula (BDF2) under ZOH input, sparse.

    ``(3E - 2 Ts A) x_{k+1} = E (4 x_k - x_{k-1}) + Ts B (3 u_k - u_{k-1})``.

    This is BDF2, ``3x_{k+1} - 4x_k + x_{k-1} = 2 Ts x'(t_{k+1}^-)``, with the held-input
    kink accounted for: ``x_{k-1}`` lies on the trajectory driven by ``u_{k-1}``, and moving
    it onto the trajectory driven by ``u_k`` shifts ``E x_{k-1}`` by ``-Ts B (u_k - u_{k-1})``
    to first order, giving the extra ``Ts B (u_k - u_{k-1})``. Without that term the scheme
    is only first order for a varying held input; with it, it is second order for sampled
    smooth inputs and exact for ``A = 0``. For a constant input it is plain BDF2. A-stable
    and L-stable (stiff modes are damped, unlike Crank–Nicolson).

    History: the stepper keeps ``x_{k-1}``, ``u_{k-1}`` and the state it returned last.
    When ``step`` is called with an ``x`` different from the one it returned last (or after
    :meth:`reset`), it restarts with one Crank–Nicolson step (second-order start, its LU
    built lazily), so it is always safe to call, but it is BDF2 only for sequential calls.
    ``update_operators`` keeps the history (a variable-coefficient multistep step).

    Args: as :class:`CrankNicolsonStepper`.

    Cost: one sparse LU of ``3E - 2 Ts A`` (plus the CN starter's LU on the first restart);
    per step O(nnz(E) + nnz(B) + N) for the right-hand side and O(nnz(L + U)) solves.
    """

    method = "bdf2"

    def _factorize(self) -> None:
        self._TsB = self.Ts * self._B
        self._lu = self._splu(3.0 * self._E - (2.0 * self.Ts) * self._A)
        self._starter: CrankNicolsonStepper | None = None

    def __init__(
        self, A: Matrix, B: Matrix, Ts: float, E: Matrix | None = None, permc_spec: str = "COLAMD"
    ) -> None:
        self.reset()
        super().__init__(A, B, Ts, E, permc_spec)

    def reset(self) -> None:
        self._x_prev: np.ndarray | None = None
        self._u_prev: np.ndarray | None = None
        self._x_last: np.ndarray | None = None

    def _start_step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        if self._starter is None:
            self._starter = CrankNicolsonStepper(self._A, self._B, self.Ts, self._E, self.permc_spec)
        return self._starter.step(x, u)

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x = _vector(x, self.n, "x")
        u = _vector(u, self.m, "u")
        if self._x_last is None or not np.array_equal(x, self._x_last):
            x_new = self._start_step(x, u)
        else:
            rhs = self._E @ (4.0 * x - self._x_prev) + self._TsB @ (3.0 * u - self._u_prev)
            x_new = self._lu.solve(rhs)
        self._x_prev, self._u_prev, self._x_last = x.copy(), u.copy(), x_new.copy()
        return x_new


def stack_inputs(B: Matrix, G: Matrix | None) -> Matrix:
    """[B G]: an input matrix with a trailing disturbance channel (the stepper steps [u; w]);
    sparse CSR if either part is sparse, B itself when G is None. Cost O(nnz)."""
    if G is None:
        return B
    return sp.hstack([B, G]).tocsr() if sp.issparse(B) or sp.issparse(G) else np.hstack([B, G])


def make_stepper(
    A: Matrix,
    B: Matrix,
    Ts: float,
    E: Matrix | None = None,
    method: str = "auto",
    dense_limit: int = 1500,
) -> LinearStepper:
    """Stepper for ``E x' = A x + B u`` at sample time ``Ts``.

    ``method='auto'`` gives exact ZOH (:class:`DenseZOHStepper`) when ``N <= dense_limit``
    (only then are the matrices densified) and :class:`CrankNicolsonStepper` otherwise;
    ``'zoh'``, ``'crank_nicolson'`` and ``'bdf2'`` force a scheme.

    Args:
        A: (N, N), B: (N, m), E: (N, N) or None; dense or scipy.sparse.
        Ts: sample time, > 0.
        method: one of ``'auto'``, ``'zoh'``, ``'crank_nicolson'``, ``'bdf2'``.
        dense_limit: largest N for which 'auto' goes dense.

    Cost: that of the chosen stepper's setup (O(N^3) dense, one sparse LU otherwise).
    """
    if method not in METHODS:
        raise ValueError(f"unknown simulation method {method!r}; expected one of {METHODS}")
    if method == "auto":
        method = "zoh" if A.shape[0] <= dense_limit else "crank_nicolson"
    if method == "zoh":
        return DenseZOHStepper(A, B, Ts, E)
    if method == "crank_nicolson":
        return CrankNicolsonStepper(A, B, Ts, E)
    return BDF2Stepper(A, B, Ts, E)


def simulate(stepper: LinearStepper, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
    """Open-loop trajectory ``x_{k+1} = stepper.step(x_k, u_k)``, ``k = 0..K-1``.

    Calls ``stepper.reset()`` first, so a multistep stepper starts afresh from ``x0``.

    Args:
        stepper: any :class:`LinearStepper`.
        x0: (N,) initial state.
        U: (K, m) held inputs, row ``k`` applied over ``[k Ts, (k+1) Ts)``.

    Returns:
        X: (K + 1, N) states, ``X[0] = x0``.

    Cost: K stepper steps.
    """
    U = np.asarray(U, dtype=float)
    if U.ndim != 2 or U.shape[1] != stepper.m:
        raise ValueError(f"U must have shape (K, {stepper.m}), got {U.shape}")
    stepper.reset()
    X = np.empty((U.shape[0] + 1, stepper.n))
    X[0] = _vector(x0, stepper.n, "x0")
    for k, u in enumerate(U):
        X[k + 1] = stepper.step(X[k], u)
    return X
