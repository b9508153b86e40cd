"""Condensed linear MPC on a discrete (reduced) model, solved by DAQP (or Clarabel, or cvxpy).

Problem (Rawlings, Mayne & Diehl, *Model Predictive Control*, 2nd ed., §1.3 and §2.4; paper
Eq. (mpc) with V_f(r) = rᵀ P∞ r):

    min_{U, ε}  Σ_{i=0}^{Np-1} (r_i − r_ss)ᵀQ(r_i − r_ss) + (u_i − u_ss)ᵀR(u_i − u_ss)
                + Σ_{i=0}^{Nc-1} Δu_iᵀ R_Δ Δu_i                     (optional, Δu_0 = u_0 − u_prev)
                + (r_Np − r_ss)ᵀ P∞ (r_Np − r_ss) + ρ (1ᵀε + εᵀε)
    s.t.        r_{i+1} = Ad r_i + Bd u_i,  u_i = u_{Nc-1} for i ≥ Nc  (move blocking),
                u_min ≤ u_i ≤ u_max                                   (hard),
                y_min − ε ≤ Cy r_i ≤ y_max + ε,  i ∈ I_y,  ε ≥ 0     (soft, a slack per row of Cy),

I_y = {1..Np} by default; with a constraint horizon N_y (``constraint_horizon``),
I_y = {1..N_y} ∪ {Np} (:func:`output_constraint_steps`).

The slack is shared over the horizon (ε_j bounds the worst violation of output j: an L∞ exact
penalty), so there are only q slacks and the QP is feasible whenever the input box is
non-empty. The L1 term makes the penalty exact for large enough ρ (constraints are met
whenever they can be); the quadratic term keeps the slack unique. Polyhedral state
constraints G Φ r ≤ h (Φr ∈ X) are passed as ``output_matrix = G Φ``, ``y_max = h``.
Condensed (r = Sx r0 + Γ U), this is the QP of :class:`CondensedQP` in z = [U; ε] with a
constant Hessian H; per step only its linear term g and the right-hand side b change.

Solvers. The default (``backend="daqp"``) is DAQP, a dual active-set solver for small dense
QPs (Arnström, Bemporad & Axehill, IEEE TAC 67 (2022)): the full condensed QP is set up once
(H factorized, A H⁻¹ formed) and each step only updates g and b and re-solves from the previous
step's active set, which for a receding horizon is nearly the new one. It returns the exact
optimum of the QP (a vertex of its KKT system, not an interior-point approximation). The RTI
nonlinear MPC solves its condensed QPs with the same solver through CasADi
(:mod:`aurora_flow.algorithms.nmpc`); here the ``daqp`` package is called directly, so that
linear MPC needs no CasADi.

``backend="direct"`` is an interior-point alternative written here: in the condensed QP every
soft output row couples all Nc·m inputs, so Clarabel's KKT factorization costs
≈ Σ_rows nnz(row)² per iteration, and only the few *active* output rows determine the optimum.
It solves the QP by constraint generation on a working set (:meth:`LinearMPC._solve_direct`):
Clarabel on the input box, ε ≥ 0 and the output rows of the working set; rows the solution
violates are added and the QP re-solved. Once nothing is violated the relaxed optimum is
feasible, hence the unique optimum of the full QP (exact, not an approximation). The next
step's working set is the rows with a positive multiplier; while it does not change, the
Clarabel solver set up once is only updated (``solver.update(q=g, b=b)``), and the solvers of
the last :data:`SOLVER_CACHE_SIZE` working sets are kept. ``backend="cvxpy"`` is the reference:
the full QP as a DPP ``cvxpy.Problem`` compiled on the first solve (any cvxpy solver). Cost per
step of each: benchmarks/bench_mpc.py (figures in docs/notes.md).
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from aurora_flow.algorithms.lqr import dlqr

if TYPE_CHECKING:
    import scipy.sparse as sps

__all__ = [
    "CLARABEL_SETTINGS",
    "DAQP_SETTINGS",
    "SOLVER_CACHE_SIZE",
    "CondensedQP",
    "LinearMPC",
    "SharedSolver",
    "build_condensed_qp",
    "condense_prediction",
    "horizons",
    "output_constraint_steps",
]

#: Clarabel settings of both backends. Iterative refinement is off: the KKT solves then use the
#: statically regularised (1e-8) matrix, but termination is still tested on the true residuals,
#: so the tolerances (1e-8) are unchanged; it saves ≈ 30 % per step here.
CLARABEL_SETTINGS: dict = {"verbose": False, "iterative_refinement_enable": False}

#: DAQP settings: primal feasibility to 1e-9 (its default 1e-6 is absolute, coarse for output
#: bands of small magnitude); the rest are DAQP's defaults.
DAQP_SETTINGS: dict = {"primal_tol": 1e-9}

#: DAQP exit flags that carry an optimal solution (1: optimal; 2: optimal with soft constraints
#: relaxed, which this QP does not use).
_DAQP_OPTIMAL = (1, 2)

#: Clarabel solvers kept per working set (least recently used dropped): a set-up costs ≈ 10
#: interior-point iterations, and working sets recur (the empty one after every transient).
SOLVER_CACHE_SIZE = 4


def horizons(tau_settle: float, Ts: float) -> tuple[int, int]:
    """Paper's MPC horizons: Np = ⌈3 τ_settle / Ts⌉, Nc = ⌈Np / 3⌉.

    A relative guard of 1e-9 keeps exact multiples from rounding up by floating error
    (3·0.1/0.01 = 30.000000000000004 → 30). Shapes: scalars. Cost: O(1).
    """
    if not (tau_settle > 0 and Ts > 0):
        raise ValueError(f"tau_settle and Ts must be positive, got {tau_settle}, {Ts}")
    ratio = 3.0 * tau_settle / Ts
    Np = max(1, math.ceil(ratio * (1.0 - 1e-9)))
    Nc = max(1, math.ceil(Np / 3.0))
    return Np, Nc


def output_constraint_steps(Np: int, constraint_horizon: int | None) -> np.ndarray:
    """Prediction steps carrying the soft output bounds: {1, …, N_y} ∪ {Np}, N_y = constraint_horizon.

    Constraint horizon (Maciejowski, *Predictive Control with Constraints*, 2002, ch. 3:
    output constraints need only be enforced at a subset of the prediction steps; the
    slack keeps the QP feasible whatever the subset). With N_y = Nc the bounds hold where the
    input still moves plus at the end of the horizon; between N_y and Np the plan is free to
    leave the band, which the next steps' plans see again at steps ≤ N_y (receding horizon).
    None (or N_y = Np): every step 1..Np. Shapes: → (N_y + 1,) or (Np,) int. Cost: O(Np).
    """
    Np = int(Np)
    if constraint_horizon is None:
        return np.arange(1, Np + 1)
    if isinstance(constraint_horizon, bool) or int(constraint_horizon) != constraint_horizon:
        raise ValueError(f"constraint_horizon must be an integer, got {constraint_horizon!r}")
    Ny = int(constraint_horizon)
    if not 1 <= Ny <= Np:
        raise ValueError(f"need 1 <= constraint_horizon <= Np = {Np}, got {Ny}")
    return np.union1d(np.arange(1, Ny + 1), [Np])


def condense_prediction(
    Ad: np.ndarray, Bd: np.ndarray, Np: int, Nc: int
) -> tuple[np.ndarray, np.ndarray]:
    """Condensed prediction with move blocking: [r_1; …; r_Np] = Sx r0 + Γ U.

    Sx = [Ad; Ad²; …; Ad^Np]; Su (block i, j) = Ad^{i−j} Bd for j ≤ i (row block i ↔ r_{i+1},
    column block j ↔ u_j); Γ = Su T with the blocking map T (u_i = U_{min(i, Nc−1)}).

    Shapes: Ad (n, n), Bd (n, m) → Sx (Np·n, n), Γ (Np·n, Nc·m). Cost: O(Np² n m (n + Nc)).
    """
    A = np.atleast_2d(np.asarray(Ad, dtype=float))
    B = np.asarray(Bd, dtype=float).reshape(A.shape[0], -1)
    n, m = B.shape
    if not (1 <= Nc <= Np):
        raise ValueError(f"need 1 <= Nc <= Np, got Np={Np}, Nc={Nc}")
    Sx = np.empty((Np * n, n))
    AkB = np.empty((Np, n, m))  # AkB[k] = A^k B
    Ak = np.eye(n)
    for k in range(Np):
        AkB[k] = Ak @ B
        Ak = A @ Ak
        Sx[k * n : (k + 1) * n] = Ak
    Gamma = np.zeros((Np * n, Nc * m))
    for i in range(Np):
        rows = slice(i * n, (i + 1) * n)
        for j in range(min(i, Nc - 1) + 1):
            if j < Nc - 1:
                Gamma[rows, j * m : (j + 1) * m] = AkB[i - j]
            else:  # last block holds u_{Nc-1}, …, u_i: Σ_{k=0}^{i−Nc+1} A^k B
                Gamma[rows, j * m : (j + 1) * m] = AkB[: i - j + 1].sum(axis=0)
    return Sx, Gamma


@dataclass(frozen=True)
class CondensedQP:
    """Condensed MPC QP in z = [U (Nc·m); ε (n_slack)].

        min ½ zᵀ H z + gᵀ z,   g = G_r0 r0 + G_rss r_ss + G_uss u_ss + G_up u_prev + g_const
        s.t. A_ineq z ≤ b0 + B_r0 r0

    ``G_up`` is None when there is no input-rate weight. Rows of A_ineq: first the
    ``n_fixed_rows`` rows that every solve keeps — input upper bounds, input lower bounds
    (finite entries only, for each of the Nc blocks), then ε ≥ 0 — followed by the soft output
    rows, upper then lower bounds (finite entries only; rows ordered step-major over the
    constrained prediction steps ``output_steps``, by default i = 1..Np).
    """

    H: np.ndarray
    G_r0: np.ndarray
    G_rss: np.ndarray
    G_uss: np.ndarray
    G_up: np.ndarray | None
    g_const: np.ndarray
    A_ineq: sps.csc_matrix
    b0: np.ndarray
    B_r0: np.ndarray
    n_inputs: int
    n_slack: int
    n_fixed_rows: int
    output_steps: np.ndarray
    #: per-step maps of a previewed target: g ∋ G_rss_steps r̄ + G_uss_blocks ū for the stacked
    #: state targets r̄ (Np·n: steps 1..Np) and input targets ū (Nc·m: one per move block)
    G_rss_steps: np.ndarray | None = None
    G_uss_blocks: np.ndarray | None = None

    @property
    def n_output_rows(self) -> int:
        """Number of soft output rows (the trailing rows of A_ineq)."""
        return self.A_ineq.shape[0] - self.n_fixed_rows

    def linear_term(
        self, r0: np.ndarray, r_ss: np.ndarray, u_ss: np.ndarray, u_prev: np.ndarray | None
    ) -> np.ndarray:
        """g for the given parameters, shape (n_z,); r_ss (n,) or stacked per step (Np·n,), u_ss
        (m,) or stacked per move block (Nc·m,). Cost: O(n_z (n + m)), O(n_z (Np n + Nc m)) stacked."""
        G_r = self.G_rss if r_ss.size == self.G_rss.shape[1] else self.G_rss_steps
        G_u = self.G_uss if u_ss.size == self.G_uss.shape[1] else self.G_uss_blocks
        g = self.G_r0 @ r0 + G_r @ r_ss + G_u @ u_ss + self.g_const
        if self.G_up is not None and u_prev is not None:
            g = g + self.G_up @ u_prev
        return g

    def rhs(self, r0: np.ndarray) -> np.ndarray:
        """Inequality right-hand side b0 + B_r0 r0, shape (n_rows,)."""
        return self.b0 + self.B_r0 @ r0


def _finite_rows(bound: np.ndarray | None, size: int) -> tuple[np.ndarray, np.ndarray]:
    if bound is None:
        return np.zeros(0, dtype=int), np.zeros(0)
    b = np.broadcast_to(np.asarray(bound, dtype=float), (size,))
    idx = np.flatnonzero(np.isfinite(b))
    return idx, b[idx]


def build_condensed_qp(
    Ad: np.ndarray,
    Bd: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    P_terminal: np.ndarray,
    *,
    Np: int,
    Nc: int,
    u_min: np.ndarray | None = None,
    u_max: np.ndarray | None = None,
    output_matrix: np.ndarray | None = None,
    y_min: np.ndarray | None = None,
    y_max: np.ndarray | None = None,
    slack_weight: float = 1e4,
    R_delta: np.ndarray | None = None,
    output_steps: np.ndarray | None = None,
) -> CondensedQP:
    """Assemble the :class:`CondensedQP` of the module-level problem (see module docstring).

    With e = Sx r0 − 1⊗r_ss, Q̄ = blkdiag(Q, …, Q, P∞), R̄ = blkdiag(R, …, R), the blocking map
    T and the difference map D (Δu = D U − E0 u_prev):
    H = 2 (ΓᵀQ̄Γ + TᵀR̄T + DᵀR̄_ΔD) ⊕ 2ρI,
    g = 2 ΓᵀQ̄ e − 2 TᵀR̄ (1⊗u_ss) − 2 DᵀR̄_Δ E0 u_prev ⊕ ρ1.

    ``output_steps``: the prediction steps i (1-based, increasing, within 1..Np) at which the
    soft output rows are imposed (see :func:`output_constraint_steps`); None: every step 1..Np.

    Shapes: Ad (n, n), Bd (n, m), Q, P_terminal (n, n), R (m, m), output_matrix (q, n),
    bounds broadcastable to (m,) / (q,), output_steps (N_s,). Cost: O(Np² n² Nc m) once.
    """
    import scipy.sparse as sps

    A = np.atleast_2d(np.asarray(Ad, dtype=float))
    B = np.asarray(Bd, dtype=float).reshape(A.shape[0], -1)
    n, m = B.shape
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    R = np.atleast_2d(np.asarray(R, dtype=float))
    P = np.atleast_2d(np.asarray(P_terminal, dtype=float))
    if Q.shape != (n, n) or R.shape != (m, m) or P.shape != (n, n):
        raise ValueError(f"shape mismatch: Q {Q.shape}, R {R.shape}, P {P.shape}, n={n}, m={m}")
    Sx, Gamma = condense_prediction(A, B, Np, Nc)
    nu = Nc * m

    # State cost: blkdiag(Q, …, Q, P) applied block-wise without forming it.
    Gr = Gamma.reshape(Np, n, nu)
    QG = np.einsum("ab,ibk->iak", Q, Gr)
    QG[-1] = P @ Gr[-1]
    QG = QG.reshape(Np * n, nu)
    H_u = Gamma.T @ QG
    G_r0 = 2.0 * QG.T @ Sx
    G_rss_steps = -2.0 * QG.T
    G_rss = G_rss_steps @ np.tile(np.eye(n), (Np, 1))
    # Input cost: TᵀR̄T = blkdiag(R, …, R, (Np − Nc + 1) R); TᵀR̄(1⊗I) = [R; …; R; (Np−Nc+1) R].
    counts = np.ones(Nc)
    counts[-1] = Np - Nc + 1
    H_u = H_u + np.kron(np.diag(counts), R)
    G_uss_blocks = -2.0 * np.kron(np.diag(counts), R)
    G_uss = G_uss_blocks @ np.tile(np.eye(m), (Nc, 1))
    G_up = None
    if R_delta is not None:
        Rd = np.atleast_2d(np.asarray(R_delta, dtype=float))
        D = np.kron(np.eye(Nc) - np.eye(Nc, k=-1), np.eye(m))
        E0 = np.zeros((nu, m))
        E0[:m] = np.eye(m)
        RdD = np.kron(np.eye(Nc), Rd) @ D
        H_u = H_u + D.T @ RdD
        G_up = -2.0 * RdD.T @ E0

    # Inequalities on U (input box, hard).
    rows_A: list[sps.spmatrix] = []
    rows_b0: list[np.ndarray] = []
    rows_Br: list[np.ndarray] = []
    hi_idx, hi_val = _finite_rows(u_max, m)
    lo_idx, lo_val = _finite_rows(u_min, m)
    if u_min is not None and u_max is not None:
        lo_full = np.broadcast_to(np.asarray(u_min, dtype=float), (m,))
        hi_full = np.broadcast_to(np.asarray(u_max, dtype=float), (m,))
        if np.any(lo_full > hi_full):
            raise ValueError("empty input box: u_min > u_max in some channel")
    for idx, val, sign in ((hi_idx, hi_val, 1.0), (lo_idx, lo_val, -1.0)):
        if idx.size:
            cols = (np.arange(Nc)[:, None] * m + idx[None, :]).ravel()
            k = cols.size
            rows_A.append(sps.csr_matrix((np.full(k, sign), (np.arange(k), cols)), shape=(k, nu)))
            rows_b0.append(sign * np.tile(val, Nc))
            rows_Br.append(np.zeros((k, n)))

    # Soft output constraints y_min − ε ≤ Cy r_i ≤ y_max + ε, i ∈ output_steps (after ε ≥ 0).
    steps = np.arange(1, Np + 1) if output_steps is None else np.asarray(output_steps, dtype=int)
    if steps.ndim != 1 or not steps.size or np.any(np.diff(steps) <= 0) or steps[0] < 1 or steps[-1] > Np:
        raise ValueError(f"output_steps must be increasing steps within 1..{Np}, got {steps}")
    Ns = steps.size
    n_slack = 0
    soft_A: list[sps.spmatrix] = []
    soft_b0: list[np.ndarray] = []
    soft_Br: list[np.ndarray] = []
    if output_matrix is not None:
        Cy = np.atleast_2d(np.asarray(output_matrix, dtype=float))
        if Cy.shape[1] != n:
            raise ValueError(f"output_matrix must have {n} columns, got {Cy.shape}")
        q = Cy.shape[0]
        yhi_idx, yhi_val = _finite_rows(y_max, q)
        ylo_idx, ylo_val = _finite_rows(y_min, q)
        soft = np.union1d(yhi_idx, ylo_idx)
        n_slack = soft.size
        slot = {int(row): s for s, row in enumerate(soft)}
        CyG = np.einsum("ab,ibk->iak", Cy, Gr[steps - 1])  # (Ns, q, nu)
        CyS = np.einsum("ab,ibk->iak", Cy, Sx.reshape(Np, n, n)[steps - 1])  # (Ns, q, n)
        for idx, val, sign in ((yhi_idx, yhi_val, 1.0), (ylo_idx, ylo_val, -1.0)):
            if not idx.size:
                continue
            Au = sign * CyG[:, idx, :].reshape(-1, nu)
            Ae = np.zeros((Au.shape[0], n_slack))
            Ae[np.arange(Au.shape[0]), np.tile([slot[int(i)] for i in idx], Ns)] = -1.0
            soft_A.append(sps.csr_matrix(np.hstack([Au, Ae])))
            soft_b0.append(sign * np.tile(val, Ns))
            soft_Br.append(-sign * CyS[:, idx, :].reshape(-1, n))
        if n_slack:
            rows_A.append(sps.hstack([sps.csr_matrix((n_slack, nu)), -sps.eye(n_slack)]))
            rows_b0.append(np.zeros(n_slack))
            rows_Br.append(np.zeros((n_slack, n)))
    n_fixed_rows = sum(a.shape[0] for a in rows_A)
    rows_A, rows_b0, rows_Br = rows_A + soft_A, rows_b0 + soft_b0, rows_Br + soft_Br

    nz = nu + n_slack
    rows_A = [
        a if a.shape[1] == nz else sps.hstack([a, sps.csr_matrix((a.shape[0], nz - a.shape[1]))])
        for a in rows_A
    ]
    A_ineq = sps.vstack(rows_A).tocsc() if rows_A else sps.csc_matrix((0, nz))
    b0 = np.concatenate(rows_b0) if rows_b0 else np.zeros(0)
    B_r0 = np.vstack(rows_Br) if rows_Br else np.zeros((0, n))

    H = np.zeros((nz, nz))
    H[:nu, :nu] = 2.0 * H_u
    H[nu:, nu:] = 2.0 * slack_weight * np.eye(n_slack)
    H = 0.5 * (H + H.T)

    def pad(G: np.ndarray) -> np.ndarray:
        return np.vstack([G, np.zeros((n_slack, G.shape[1]))])

    g_const = np.concatenate([np.zeros(nu), np.full(n_slack, float(slack_weight))])
    return CondensedQP(
        H=H,
        G_r0=pad(G_r0),
        G_rss=pad(G_rss),
        G_uss=pad(G_uss),
        G_up=None if G_up is None else pad(G_up),
        g_const=g_const,
        A_ineq=A_ineq,
        b0=b0,
        B_r0=B_r0,
        n_inputs=nu,
        n_slack=n_slack,
        n_fixed_rows=n_fixed_rows,
        output_steps=steps,
        G_rss_steps=pad(G_rss_steps),
        G_uss_blocks=pad(G_uss_blocks),
    )


class LinearMPC:
    """Condensed linear MPC (module docstring) with an LQR fallback.

    Built once: condensing, the QP data, the cvxpy Problem with Parameters r0, r_ss, u_ss
    (and u_prev when ``R_delta`` is given; ``problem.is_dpp()`` holds). ``backend``: ``daqp``
    (the default of ``auto``; ``auto`` with a cvxpy ``solver`` other than Clarabel means
    ``cvxpy``), ``direct`` or ``cvxpy`` (module docstring). On the daqp path the DAQP
    workspace is set up on the first solve after :meth:`reset` and then warm-started. On the
    direct path a Clarabel solver's q and b are updated each step (set up anew only when the
    working set of soft output rows changes to one not among the last
    :data:`SOLVER_CACHE_SIZE`; ``working_set=False`` keeps all rows, the full QP); ``feas_tol``:
    relative violation 1 + |b_k| above which an output row left out of the working set is
    added. Diagnostics of the last step: ``last_iterations`` (DAQP active-set or Clarabel
    iterations, all rounds), ``last_rounds`` (solves), ``last_working_set`` (output rows
    active, or in the final Clarabel QP). ``constraint_horizon`` N_y: soft output bounds only
    at the steps {1..N_y} ∪ {Np} (:func:`output_constraint_steps`; None: every step) — for
    every backend, so that they solve the same QP; the chosen steps are ``qp.output_steps``.

    ``solve(r0, r_ss, u_ss)`` returns the first input u_0. If the solver raises or does not
    report an optimal solution, the input is u = clip(u_ss − K (r0 − r_ss), u_min, u_max)
    with K = ``K_fallback`` (default: the LQR gain of (Ad, Bd, Q, R)), and an event
    ``{"step", "kind": "fallback", "reason"}`` is appended to ``events``; an inaccurate but
    usable solution is used and logged with ``kind = "inaccurate"``.

    ``warm_start`` is passed to cvxpy (Clarabel, an interior-point method, starts cold).
    Cost per step: QPs with Nc·m + n_slack variables; per DAQP iteration a rank-one update of
    the factorization of the active rows; per interior-point iteration O((Nc m)³ + Σ nnz(row)²)
    over the rows in the solve.
    """

    def __init__(
        self,
        Ad: np.ndarray,
        Bd: np.ndarray,
        Q: np.ndarray,
        R: np.ndarray,
        *,
        Np: int,
        Nc: int,
        u_min: np.ndarray | None = None,
        u_max: np.ndarray | None = None,
        P_terminal: np.ndarray | None = None,
        K_fallback: np.ndarray | None = None,
        output_matrix: np.ndarray | None = None,
        y_min: np.ndarray | None = None,
        y_max: np.ndarray | None = None,
        slack_weight: float = 1e4,
        solver: str = "CLARABEL",
        warm_start: bool = True,
        R_delta: np.ndarray | None = None,
        backend: str = "auto",
        working_set: bool = True,
        feas_tol: float = 1e-7,
        constraint_horizon: int | None = None,
    ) -> None:
        import cvxpy as cp
        import scipy.linalg as sla
        import scipy.sparse as sps

        self.Ad = np.atleast_2d(np.asarray(Ad, dtype=float))
        self.Bd = np.asarray(Bd, dtype=float).reshape(self.Ad.shape[0], -1)
        n, m = self.Bd.shape
        self.n, self.m, self.Np, self.Nc = n, m, int(Np), int(Nc)
        if P_terminal is None or K_fallback is None:
            lqr = dlqr(self.Ad, self.Bd, Q, R)
            P_terminal = lqr.P if P_terminal is None else P_terminal
            K_fallback = lqr.K if K_fallback is None else K_fallback
        self.P_terminal = np.atleast_2d(np.asarray(P_terminal, dtype=float))
        self.K_fallback = np.asarray(K_fallback, dtype=float).reshape(m, n)
        self.u_min = None if u_min is None else np.broadcast_to(np.asarray(u_min, float), (m,))
        self.u_max = None if u_max is None else np.broadcast_to(np.asarray(u_max, float), (m,))
        self.constraint_horizon = constraint_horizon
        self.qp = build_condensed_qp(
            self.Ad, self.Bd, Q, R, self.P_terminal, Np=self.Np, Nc=self.Nc,
            u_min=u_min, u_max=u_max, output_matrix=output_matrix, y_min=y_min, y_max=y_max,
            slack_weight=slack_weight, R_delta=R_delta,
            output_steps=output_constraint_steps(self.Np, constraint_horizon),
        )  # fmt: skip
        if backend == "auto":
            backend = "daqp" if solver.upper() == "CLARABEL" else "cvxpy"
        if backend not in ("daqp", "direct", "cvxpy"):
            raise ValueError(f"backend must be 'auto', 'daqp', 'direct' or 'cvxpy', got {backend!r}")
        if backend == "direct" and solver.upper() != "CLARABEL":
            raise ValueError("the direct backend uses Clarabel; pass solver='CLARABEL'")
        self.backend = backend
        self.solver = solver
        self.warm_start = warm_start
        self.feas_tol = float(feas_tol)
        self.events: list[dict] = []
        self.last_solve_seconds: float = float("nan")
        self.last_status: str = ""
        self.last_inputs: np.ndarray | None = None  # (Nc, m) planned inputs
        self.last_slack: np.ndarray | None = None  # (n_slack,)
        self._step = 0
        self._u_last: np.ndarray | None = None

        # Reference formulation in cvxpy (DPP: parameters enter affinely).
        qp = self.qp
        nz = qp.H.shape[0]
        self._z = cp.Variable(nz, name="z")
        self._r0 = cp.Parameter(n, name="r0")
        self._rss = cp.Parameter(n, name="r_ss")
        self._uss = cp.Parameter(m, name="u_ss")
        g = qp.G_r0 @ self._r0 + qp.G_rss @ self._rss + qp.G_uss @ self._uss + qp.g_const
        self._up = None
        if qp.G_up is not None:
            self._up = cp.Parameter(m, name="u_prev")
            g = g + qp.G_up @ self._up
        objective = cp.Minimize(0.5 * cp.quad_form(self._z, cp.psd_wrap(qp.H)) + g @ self._z)
        constraints = []
        if qp.A_ineq.shape[0]:
            constraints.append(qp.A_ineq @ self._z <= qp.b0 + qp.B_r0 @ self._r0)
        self.problem = cp.Problem(objective, constraints)

        self._clarabel = None
        self._H_chol = None
        self.working_set = bool(working_set) and qp.n_output_rows > 0
        self._P_upper = sps.triu(sps.csc_matrix(qp.H)).tocsc()
        self._A_rows = qp.A_ineq.tocsr()  # row slicing for the working-set QPs
        self._out_rows = self._A_rows[qp.n_fixed_rows :]
        self._W = np.zeros(0, dtype=int)  # output rows to start the next solve with
        self._W_built: np.ndarray | None = None  # output rows of the current Clarabel solver
        self._solver_cache: dict[bytes, tuple] = {}  # W → (solver, rows, update allowed), LRU order
        self.last_iterations = 0  # Clarabel iterations of the last step (all rounds)
        self.last_rounds = 0  # Clarabel solves of the last step
        self.last_working_set = 0  # output rows in the final QP of the last step
        self._daqp = None  # DAQP workspace: set up on the first solve after a reset
        self._A_dense = np.ascontiguousarray(qp.A_ineq.toarray()) if backend == "daqp" else None
        if backend != "cvxpy" and not qp.A_ineq.shape[0]:  # unconstrained: the QP is a linear solve
            self._H_chol = sla.cho_factor(qp.H)
        elif backend == "direct":
            self._build_clarabel(self._initial_rows(), np.zeros(nz), qp.b0)

    def reset(self) -> None:
        """Forget the run: empty ``events``, step counter 0, no previous input, empty working set
        and DAQP's active set (QP data and Clarabel solvers kept), so that a run does not depend
        on the runs before it."""
        self.events = []
        self._step = 0
        self._u_last = None
        self._W = np.zeros(0, dtype=int)
        self._daqp = None
        self.last_inputs, self.last_slack = None, None

    def is_dpp(self) -> bool:
        """Whether the cvxpy reference problem is DPP (compiled once, re-solved by Parameters)."""
        return bool(self.problem.is_dpp())

    def _initial_rows(self) -> np.ndarray:
        if self.working_set:
            return self._W
        return np.arange(self.qp.n_output_rows)

    def _build_clarabel(self, W: np.ndarray, q: np.ndarray, b: np.ndarray) -> None:
        """Set up Clarabel on the fixed rows plus output rows W (b: all rows of A_ineq)."""
        import clarabel

        settings = clarabel.DefaultSettings()
        for key, value in CLARABEL_SETTINGS.items():
            setattr(settings, key, value)
        rows = np.concatenate([np.arange(self.qp.n_fixed_rows), self.qp.n_fixed_rows + W])
        A = self._A_rows[rows].tocsc() if rows.size < self.qp.A_ineq.shape[0] else self.qp.A_ineq
        cones = [clarabel.NonnegativeConeT(rows.size)]
        self._clarabel = clarabel.DefaultSolver(self._P_upper, q, A, b[rows], cones, settings)
        self._clarabel_update = self._clarabel.is_data_update_allowed()
        self._W_built, self._rows_built = W, rows
        if self._clarabel_update:
            cache = self._solver_cache
            cache[W.tobytes()] = (self._clarabel, rows, W)
            while len(cache) > SOLVER_CACHE_SIZE:
                del cache[next(iter(cache))]

    def _clarabel_round(self, W: np.ndarray, g: np.ndarray, b: np.ndarray):
        """One Clarabel solve of the QP restricted to the fixed rows and output rows W.

        The current solver is updated (q, b) when W is its working set; otherwise a solver
        set up earlier for W is taken from the cache, else Clarabel is set up anew.
        """
        if self._W_built is None or not np.array_equal(W, self._W_built) or not self._clarabel_update:
            hit = self._solver_cache.pop(W.tobytes(), None) if self._clarabel_update else None
            if hit is None:
                self._build_clarabel(W, g, b)
            else:
                self._solver_cache[W.tobytes()] = hit  # most recently used last
                self._clarabel, self._rows_built, self._W_built = hit
                self._clarabel.update(q=g, b=b[self._rows_built])
        else:
            self._clarabel.update(q=g, b=b[self._rows_built])
        sol = self._clarabel.solve()
        self.last_rounds += 1
        self.last_iterations += int(getattr(sol, "iterations", 0))
        return sol

    def _solve_direct(self, g: np.ndarray, b: np.ndarray) -> tuple[np.ndarray | None, str]:
        """Direct Clarabel solve; with ``working_set`` the output rows are added lazily.

        Working set (constraint generation): solve with the fixed rows and the output rows W;
        add every output row the solution violates by more than ``feas_tol``·(1 + |b_k|) and
        re-solve, until none is violated. The relaxed optimum is then feasible for the full QP,
        hence its (unique, H ≻ 0) optimum. The next step starts from the rows of W with a
        positive multiplier (the active set). Each change of W sets Clarabel up anew
        (≈ 0.5 ms); at most n_output_rows + 1 rounds, the last being the full QP.
        """
        import clarabel

        self.last_iterations, self.last_rounds = 0, 0
        W = self._initial_rows()
        nf = self.qp.n_fixed_rows
        while True:
            sol = self._clarabel_round(W, g, b)
            status = sol.status
            if status not in (clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved):
                return None, str(status)
            x = np.asarray(sol.x)
            if not self.working_set:
                break
            excess = self._out_rows @ x - b[nf:]
            excess[W] = 0.0  # rows in the QP hold to the solver's tolerance
            violated = np.flatnonzero(excess > self.feas_tol * (1.0 + np.abs(b[nf:])))
            if not violated.size:
                duals = np.asarray(sol.z)[nf:]
                scale = max(1.0, float(np.max(np.asarray(sol.z), initial=0.0)))
                self._W = W[duals > 1e-7 * scale]
                break
            W = np.union1d(W, violated)
        self.last_working_set = int(W.size)
        if status == clarabel.SolverStatus.Solved:
            return x, "optimal"
        return x, "optimal_inaccurate"

    def _solve_daqp(self, g: np.ndarray, b: np.ndarray) -> tuple[np.ndarray | None, str]:
        """DAQP on the full QP, from the active set of the previous solve (set up on the first
        solve after :meth:`reset`, which factorizes H once)."""
        import daqp

        if self._daqp is None:
            model = daqp.Model()
            for key, value in DAQP_SETTINGS.items():
                model.settings[key] = value
            lower = np.full(b.size, -1e30)  # DAQP's "no lower bound"
            flag, _ = model.setup(self.qp.H, g, self._A_dense, b, lower, np.zeros(b.size, dtype=np.int32))
            if flag < 0:
                return None, f"DAQP setup failed (exit flag {flag})"
            self._daqp = model
        elif (flag := self._daqp.update(f=g, bupper=b)) < 0:
            return None, f"DAQP update failed (exit flag {flag})"
        x, _, exitflag, info = self._daqp.solve()
        self.last_iterations, self.last_rounds = int(info["iterations"]), 1
        lam = np.asarray(info["lam"])
        self.last_working_set = int(np.count_nonzero(lam[self.qp.n_fixed_rows :]))
        if exitflag not in _DAQP_OPTIMAL:
            return None, f"DAQP exit flag {exitflag}"
        return np.asarray(x, dtype=float), "optimal"

    def _solve_cvxpy(self, r0, r_ss, u_ss, u_prev) -> tuple[np.ndarray | None, str]:
        import cvxpy as cp

        self._r0.value = r0
        self._rss.value = r_ss
        self._uss.value = u_ss
        if self._up is not None:
            self._up.value = u_prev
        opts = CLARABEL_SETTINGS if self.solver.upper() == "CLARABEL" else {}
        self.problem.solve(solver=self.solver, warm_start=self.warm_start, **opts)
        status = self.problem.status
        if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and self._z.value is not None:
            return np.asarray(self._z.value), status
        return None, str(status)

    def solve(
        self,
        r0: np.ndarray,
        r_ss: np.ndarray | None = None,
        u_ss: np.ndarray | None = None,
        u_prev: np.ndarray | None = None,
    ) -> np.ndarray:
        """First optimal input u_0 (m,) for state r0 (n,), targets r_ss (n,), u_ss (m,).

        A previewed target (direct backend): r_ss (Np, n), the state target of each prediction
        step 1..Np (the terminal cost about the last), and u_ss (Nc, m), one per move block.
        ``u_prev`` (m,) enters only the rate penalty; default: the input returned by the
        previous call (u_ss on the first call). Each call advances the step counter.
        Without active constraints, Nc = Np and P∞ terminal cost, u_0 = u_ss − K∞ (r0 − r_ss)
        exactly, provided the targets are consistent (r_ss = Ad r_ss + Bd u_ss).
        """
        import scipy.linalg as sla

        t0 = time.perf_counter()
        n, m = self.n, self.m
        r0 = np.asarray(r0, dtype=float).reshape(n)
        r_ss = np.zeros(n) if r_ss is None else np.asarray(r_ss, dtype=float)
        u_ss = np.zeros(m) if u_ss is None else np.asarray(u_ss, dtype=float)
        previewed = r_ss.ndim == 2 or u_ss.ndim == 2
        if previewed and self.backend == "cvxpy":
            raise ValueError("a previewed target (r_ss (Np, n), u_ss (Nc, m)) needs the daqp or direct backend")
        r_ss = r_ss.reshape(self.Np * n if r_ss.ndim == 2 else n)
        u_ss = u_ss.reshape(self.Nc * m if u_ss.ndim == 2 else m)
        r_now, u_now = r_ss[:n], u_ss[:m]  # the targets of the first step (fallback, rate penalty)
        if u_prev is None:
            u_prev = u_now if self._u_last is None else self._u_last
        u_prev = np.asarray(u_prev, dtype=float).reshape(m)
        z, status, reason = None, "", ""
        try:
            if self.backend != "cvxpy":
                g = self.qp.linear_term(r0, r_ss, u_ss, u_prev)
                if self._H_chol is not None:  # no constraints: the QP is a linear solve
                    z, status = -sla.cho_solve(self._H_chol, g), "optimal"
                else:
                    solve = self._solve_daqp if self.backend == "daqp" else self._solve_direct
                    z, status = solve(g, self.qp.rhs(r0))
            else:
                z, status = self._solve_cvxpy(r0, r_ss, u_ss, u_prev)
            if z is not None and not np.all(np.isfinite(z)):
                z, status = None, f"non-finite solution ({status})"
            if z is None:
                reason = f"solver status {status}"
        except Exception as exc:  # noqa: BLE001 - any solver failure must fall back
            z, status, reason = None, "error", f"{type(exc).__name__}: {exc}"
        if z is None:
            u = u_now - self.K_fallback @ (r0 - r_now)
            if self.u_min is not None:
                u = np.maximum(u, self.u_min)
            if self.u_max is not None:
                u = np.minimum(u, self.u_max)
            self.events.append({"step": self._step, "kind": "fallback", "reason": reason})
            self.last_inputs, self.last_slack = None, None
        else:
            if status == "optimal_inaccurate":
                self.events.append(
                    {"step": self._step, "kind": "inaccurate", "reason": "solver status " + status}
                )
            nu = self.qp.n_inputs
            self.last_inputs = z[:nu].reshape(self.Nc, m)
            self.last_slack = z[nu:]
            u = self.last_inputs[0].copy()
        self.last_status = status
        self._u_last = u
        self._step += 1
        self.last_solve_seconds = time.perf_counter() - t0
        return u


class SharedSolver:
    """Mixin of a controller design that owns a :class:`LinearMPC`: built once per process by
    :meth:`make_solver` and handed to each policy as a shallow copy with its own event log and
    step counter, sharing the QP data and the solver workspace (the condensing, cvxpy problem and
    Clarabel set-up cost tens of ms), so policies must not step concurrently within one process.
    Not pickled: a copy of the design (cache, executor worker) rebuilds it on first use."""

    def make_solver(self) -> LinearMPC:
        raise NotImplementedError

    def solver(self) -> LinearMPC:
        cached = self.__dict__.get("_solver")
        if cached is None:
            cached = self._solver = self.make_solver()
        fresh = copy.copy(cached)
        fresh.reset()
        return fresh

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state.pop("_solver", None)
        return state
