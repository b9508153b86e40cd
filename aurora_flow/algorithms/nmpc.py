"""Nonlinear MPC by multiple shooting on a discrete (reduced) model: RTI or IPOPT.

Problem (multiple shooting, Bock & Plitt, IFAC World Congress 1984; Rawlings, Mayne & Diehl,
*Model Predictive Control*, 2nd ed., ch. 8), for a model r_{k+1} = F(r_k, u_k), y_k = h(r_k):

    min_{r, u, ε}  Σ_{k=0}^{N-1} (y_k − y_ref)ᵀQ(y_k − y_ref) + (u_k − u_ref)ᵀR(u_k − u_ref)
                   + Δu_kᵀ S Δu_k + (r_N − r_ref)ᵀP(r_N − r_ref) + ρ εᵀε + ρ₁ 1ᵀε
    s.t.           r_0 = r̂ (current estimate),  r_{k+1} = F(r_k, u_k),  k = 0..N−1,
                   u_min ≤ u_k ≤ u_max                               (hard),
                   y_min − ε ≤ h(r_k) ≤ y_max + ε,  k = 1..N,  ε ≥ 0  (soft),

Δu_0 = u_0 − u_prev. As in :mod:`aurora_flow.algorithms.mpc`, one slack per softly bounded
output is shared over the horizon (an L∞ exact penalty: the L1 term makes the bounds hold
whenever they can, the quadratic term keeps ε unique), so the problem is feasible whenever the
input box is non-empty; P is the caller's terminal weight, e.g. the DARE solution of the
linearization at the target. The states stay decision variables (multiple shooting): an
unstable or stiff F does not blow up a single-shooting prediction, and the point the problem is
linearized at need not satisfy the dynamics.

Modes. ``"ipopt"``: the NLP with IPOPT, exact Hessian (CasADi's second derivatives), started
from the shifted previous plan (primal only) — the reference. ``"rti"``: real-time iteration
(Diehl, Bock & Schlöder, SIAM J. Control Optim. 43 (2005) 1714–1736): per sample one
Gauss–Newton SQP step at the shifted plan (r̄, ū), F and h linearized by CasADi Jacobians
(A_k, B_k, C_k) evaluated numerically. With Δr_0 = r̂ − r̄_0 and the defects
d_k = F(r̄_k, ū_k) − r̄_{k+1}, the QP's dynamics Δr_{k+1} = A_kΔr_k + B_kΔu_k + d_k are
eliminated (condensing): Δr_k = G_k ΔU + φ_k, so the QP is dense in z = [ΔU; ε] (N·m + q_s),

    min ½ zᵀHz + gᵀz,   H = 2 (Σ G_kᵀC_kᵀQC_kG_k + R̄ + DᵀS̄D + G_NᵀPG_N) ⊕ 2ρI,

the Gauss–Newton Hessian (the outputs enter through C_k only: positive semidefinite without
second derivatives of F or h). Iterated (``sqp_iterations`` > 1) the step converges to a KKT
point of the same NLP as IPOPT: Gauss–Newton changes the Hessian, not the fixed point.

QP solver: DAQP (Arnström, Bemporad & Axehill, IEEE TAC 67 (2022) 4362–4369), a dual
active-set method for small dense QPs, through CasADi's ``conic`` (a plugin of the PyPI wheel).
Condensed and dense because at MPC sizes (tens of inputs, a horizon of tens) condensing plus a
dense active-set solve beat the structure-exploiting interior point on the sparse QP, whose
stage state grows by the shared slack and the u_{k−1} copies. ``qp_solver`` selects any CasADi
conic plugin that takes dense data. Cost: benchmarks/bench_nmpc_rti.py (figures in
docs/notes.md).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "IPOPT_OPTIONS",
    "DiscreteModel",
    "NMPCPlan",
    "NMPCSolution",
    "NonlinearMPC",
    "quadratic_model",
    "shift_plan",
]

#: IPOPT options of ``mode="ipopt"`` (CasADi ``nlpsol`` keys); ``ipopt_options`` overrides them.
IPOPT_OPTIONS: dict = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
                       "ipopt.tol": 1e-10, "ipopt.hessian_approximation": "exact"}  # fmt: skip


@dataclass(frozen=True)
class DiscreteModel:
    """Discrete model r_{k+1} = step(r_k, u_k), y_k = output(r_k) with its sizes.

    The callables must accept CasADi symbols (MX or SX column vectors (n, 1), (m, 1)) and
    return expressions of shape (n, 1) / (p, 1): write them with +, −, *, @ (a numpy matrix
    times a CasADi symbol is a CasADi expression) and functions CasADi overloads; numpy-only
    calls (np.kron, np.einsum, in-place assignment) fail on symbols. Written that way the same
    callables also simulate the model on numpy arrays (n,), (m,).
    """

    step: Callable[[Any, Any], Any]
    output: Callable[[Any], Any]
    n_states: int
    n_inputs: int
    n_outputs: int


def _kron(a: Any, b: Any) -> Any:
    """a ⊗ b for numpy vectors (np.kron) and CasADi column vectors (casadi.kron)."""
    if isinstance(a, np.ndarray) and isinstance(b, np.ndarray):
        return np.kron(a, b)
    import casadi as ca

    return ca.kron(a, b)


def quadratic_model(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    H: np.ndarray | None = None,
    c: np.ndarray | None = None,
) -> DiscreteModel:
    """DiscreteModel of F(r, u) = A r + B u + H (r ⊗ r) + c, h(r) = C r.

    The shape of a POD(-DEIM) Galerkin ROM with a quadratic nonlinearity (e.g. Burgers).
    Shapes: A (n, n), B (n, m), C (p, n), H (n, n²) or None, c (n,) or None.
    Cost of one step: O(n³ + n m) with H, O(n² + n m) without.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    B = np.asarray(B, dtype=float).reshape(n, -1)
    C = np.asarray(C, dtype=float).reshape(-1, n)
    Hq = None if H is None else np.asarray(H, dtype=float).reshape(n, n * n)
    cv = None if c is None else np.asarray(c, dtype=float).reshape(n)

    def step(r: Any, u: Any) -> Any:
        rn = A @ r + B @ u
        if Hq is not None:
            rn = rn + Hq @ _kron(r, r)
        if cv is not None:
            rn = rn + (cv if isinstance(rn, np.ndarray) and rn.ndim == 1 else cv.reshape(n, 1))
        return rn

    def output(r: Any) -> Any:
        return C @ r

    return DiscreteModel(step, output, n, B.shape[1], C.shape[0])


@dataclass(frozen=True)
class NMPCPlan:
    """Planned trajectories: inputs U (N, m), states R (N+1, n) with R[0] = r̂, slack (q_s,)."""

    U: np.ndarray
    R: np.ndarray
    slack: np.ndarray


@dataclass(frozen=True)
class NMPCSolution:
    """Result of :meth:`NonlinearMPC.solve`.

    ``u0`` (m,): the input to apply; ``plan``: the optimized trajectories (on failure the
    shifted previous plan, the warm start); ``status``: the solver's status text;
    ``iterations``: IPOPT iterations, or Gauss–Newton (SQP) steps for RTI (1 per sample for RTI
    proper); ``qp_iterations``: QP-solver iterations summed over those steps (RTI; −1 per QP
    where the plugin reports none, as DAQP does; 0 for IPOPT); ``solve_seconds``: wall time of
    the call; ``converged``: the solver reported success (IPOPT's success flag; RTI: every QP
    solved and, when more than one step is allowed, the last step ‖Δ‖∞ ≤ ``sqp_tol``; if not,
    ``status`` says so and, as for any failure, ``u0`` comes from the warm start).
    """

    u0: np.ndarray
    plan: NMPCPlan
    status: str
    iterations: int
    qp_iterations: int
    solve_seconds: float
    converged: bool


def shift_plan(plan: NMPCPlan, step: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> NMPCPlan:
    """Warm start for the next sample: drop the first stage, repeat the last input.

    U' = [u_1, …, u_{N−1}, u_{N−1}],  R' = [r_1, …, r_N, F(r_N, u_{N−1})],  ε' = ε: the shifted
    plan meets the dynamics wherever the plan did. ``step`` evaluates F on numpy arrays
    (n,), (m,) → (n,). Shapes as :class:`NMPCPlan`. Cost: one evaluation of F.
    """
    r_next = np.asarray(step(plan.R[-1], plan.U[-1]), dtype=float).reshape(-1)
    U = np.vstack([plan.U[1:], plan.U[-1:]])
    R = np.vstack([plan.R[1:], r_next[None, :]])
    return NMPCPlan(U=U, R=R, slack=plan.slack.copy())


def _box(bounds: tuple | None, size: int, name: str) -> tuple[np.ndarray, np.ndarray]:
    if bounds is None:
        return np.full(size, -np.inf), np.full(size, np.inf)
    lo, hi = (np.broadcast_to(np.asarray(b, dtype=float), (size,)).copy() for b in bounds)
    if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi):
        raise ValueError(f"{name}: need lower <= upper in every channel, got {lo}, {hi}")
    return lo, hi


def _weight(M: np.ndarray | None, size: int, name: str) -> np.ndarray:
    if M is None:
        return np.zeros((size, size))
    W = np.atleast_2d(np.asarray(M, dtype=float))
    if W.shape != (size, size):
        raise ValueError(f"{name} must be ({size}, {size}), got {W.shape}")
    return 0.5 * (W + W.T)


class _Buffered:
    """Zero-copy evaluation of a CasADi Function on numpy arrays (``Function.buffer``).

    Arguments are given in CasADi's shapes and flattened column-major (a view for the
    transpose of a C-contiguous array); results land in preallocated arrays ``out[name]`` of
    CasADi's shapes (Fortran-ordered views, overwritten by the next call). Why: converting a
    dense 160 × 84 matrix to or from a DM costs ≈ 0.5 ms each way, more than the QP solve.
    Outputs must be dense.
    """

    def __init__(self, fn: Any) -> None:
        self.fn = fn
        self.buf, self.trigger = fn.buffer()
        self.out: dict[str, np.ndarray] = {}
        self._args: dict[str, np.ndarray] = {}
        for i, name in enumerate(fn.name_out()):
            rows, cols = fn.size_out(i)
            flat = np.zeros(rows * cols)
            self.buf.set_res(i, memoryview(flat))
            self.out[name] = flat.reshape(cols, rows).T

    def __call__(self, **args: np.ndarray) -> dict[str, np.ndarray]:
        for name, value in args.items():
            flat = np.ravel(np.asarray(value, dtype=float), order="F")
            self._args[name] = flat  # the buffer holds a pointer: keep the array alive
            self.buf.set_arg(self.fn.index_in(name), memoryview(flat))
        self.trigger()
        return self.out

    def stats(self) -> dict:
        return self.buf.stats()


class NonlinearMPC:
    """Nonlinear MPC of the module-level problem, ``mode="rti"`` or ``"ipopt"``.

    Built once: CasADi Functions of F and h from the model's callables (``symbolic`` "MX":
    matrix products stay matrix operations, fast for dense ROM matrices; "SX": scalar
    expressions, faster for small scalar models), the stage linearization
    (F, ∂F/∂r, ∂F/∂u, h, ∂h/∂r) mapped over the N+1 stages, and the QP solver (RTI) or the
    NLP solver (IPOPT).

    Shapes: Q (p, p), R (m, m), P (n, n), S (m, m) or None (no rate term); ``u_bounds``,
    ``y_bounds``: pairs (lower, upper) broadcastable to (m,) / (p,), entries may be ±inf (an
    output is soft-constrained when one of its bounds is finite). ``rho``, ``rho_l1``: slack
    weights ρ, ρ₁. ``sqp_iterations``: Gauss–Newton steps per RTI ``solve`` (1: RTI proper),
    stopping early once ‖Δ‖∞ ≤ ``sqp_tol``. ``qp_solver``, ``qp_options``: CasADi conic
    plugin and its options; ``ipopt_options``: CasADi ``nlpsol`` options over
    :data:`IPOPT_OPTIONS` (e.g. ``{"ipopt.max_iter": 50}``).
    """

    def __init__(
        self,
        model: DiscreteModel,
        horizon: int,
        Q: np.ndarray,
        R: np.ndarray,
        P: np.ndarray,
        S: np.ndarray | None = None,
        u_bounds: tuple | None = None,
        y_bounds: tuple | None = None,
        mode: str = "rti",
        *,
        rho: float = 1e4,
        rho_l1: float = 1e4,
        sqp_iterations: int = 1,
        sqp_tol: float = 1e-9,
        symbolic: str = "MX",
        qp_solver: str = "daqp",
        qp_options: dict | None = None,
        ipopt_options: dict | None = None,
    ) -> None:
        import casadi as ca

        if mode not in ("rti", "ipopt"):
            raise ValueError(f"mode must be 'rti' or 'ipopt', got {mode!r}")
        if symbolic not in ("SX", "MX"):
            raise ValueError(f"symbolic must be 'SX' or 'MX', got {symbolic!r}")
        n, m, p = model.n_states, model.n_inputs, model.n_outputs
        N = int(horizon)
        if N < 1 or int(sqp_iterations) < 1:
            raise ValueError(f"need horizon, sqp_iterations >= 1, got {horizon}, {sqp_iterations}")
        self.model, self.mode, self.N = model, mode, N
        self.n, self.m, self.p = n, m, p
        self.sqp_iterations, self.sqp_tol = int(sqp_iterations), float(sqp_tol)
        self.Q, self.R, self.P = _weight(Q, p, "Q"), _weight(R, m, "R"), _weight(P, n, "P")
        self.S = _weight(S, m, "S")
        self.rho, self.rho_l1 = float(rho), float(rho_l1)
        self.u_min, self.u_max = _box(u_bounds, m, "u_bounds")
        self.y_min, self.y_max = _box(y_bounds, p, "y_bounds")
        self.soft_outputs = np.flatnonzero(np.isfinite(self.y_min) | np.isfinite(self.y_max))
        self._qs = self.soft_outputs.size

        Sym = getattr(ca, symbolic)
        r_s, u_s = Sym.sym("r", n), Sym.sym("u", m)
        f_r, h_r = model.step(r_s, u_s), model.output(r_s)
        if f_r.shape != (n, 1) or h_r.shape != (p, 1):
            raise ValueError(f"step/output must give ({n}, 1), ({p}, 1): {f_r.shape}, {h_r.shape}")
        self._F = ca.Function("F", [r_s, u_s], [f_r])
        self._h = ca.Function("h", [r_s], [h_r])
        self.qp_solver = qp_solver
        self._qp_options = {"error_on_fail": False, **(qp_options or {})}
        if mode == "rti":
            self._setup_rti(r_s, u_s, f_r, h_r)
        else:
            self._nlp = self._make_nlp(Sym, ipopt_options)
        self._plan: NMPCPlan | None = None
        self._u_last: np.ndarray | None = None

    def _setup_rti(self, r_s: Any, u_s: Any, f_r: Any, h_r: Any) -> None:
        """Stage linearization mapped over the N+1 stages, condensing constants, QP solver."""
        import casadi as ca

        N, m, qs = self.N, self.m, self.soft_outputs.size
        lin = ca.Function(
            "lin", [r_s, u_s],
            [ca.densify(e) for e in (f_r, ca.jacobian(f_r, r_s), ca.jacobian(f_r, u_s), h_r,
                                     ca.jacobian(h_r, r_s))],
            ["r", "u"], ["f", "A", "B", "h", "C"],
        )  # fmt: skip
        self._lin = _Buffered(lin.map(N + 1))
        # R̄ = I⊗R, the difference map D (Δu = D U − E0 u_prev), and the soft rows' slack
        # selectors (rows step-major over k = 1..N; upper-bound rows, then lower-bound rows).
        I_N = np.eye(N)
        self._D = np.kron(I_N - np.eye(N, k=-1), np.eye(m))
        self._Rbar = np.kron(I_N, self.R)
        self._SD = np.kron(I_N, self.S) @ self._D
        self._H_const = self._Rbar + self._D.T @ self._SD
        slot = {int(j): i for i, j in enumerate(self.soft_outputs)}
        self._up = np.flatnonzero(np.isfinite(self.y_max))
        self._lo = np.flatnonzero(np.isfinite(self.y_min))
        E_up = np.zeros((self._up.size, qs))
        E_up[np.arange(self._up.size), [slot[int(j)] for j in self._up]] = 1.0
        E_lo = np.zeros((self._lo.size, qs))
        E_lo[np.arange(self._lo.size), [slot[int(j)] for j in self._lo]] = 1.0
        self._E_up, self._E_lo = np.tile(-E_up, (N, 1)), np.tile(E_lo, (N, 1))
        self._qp = self._make_qp()

    def _make_qp(self) -> Any:
        """CasADi conic on the dense sparsity of the condensed QP (z = [ΔU; ε]), buffered."""
        import casadi as ca

        nz = self.N * self.m + self._qs
        na = self.N * (self._up.size + self._lo.size)
        sp = {"h": ca.Sparsity.dense(nz, nz), "a": ca.Sparsity.dense(na, nz)}
        return _Buffered(ca.conic("nmpc_rti_qp", self.qp_solver, sp, self._qp_options))

    def _make_nlp(self, Sym: Any, ipopt_options: dict | None) -> Any:
        """IPOPT on the multiple-shooting NLP in w = [vec R (n(N+1)); vec U (mN); ε (q_s)]."""
        import casadi as ca

        n, m, p, N, qs = self.n, self.m, self.p, self.N, self._qs
        w = Sym.sym("w", n * (N + 1) + m * N + qs)
        Rm = ca.reshape(w[: n * (N + 1)], n, N + 1)
        Um = ca.reshape(w[n * (N + 1) : n * (N + 1) + m * N], m, N)
        eps = w[n * (N + 1) + m * N :]
        u_prev, y_ref = Sym.sym("u_prev", m), Sym.sym("y_ref", p * N)  # stage-major
        u_ref, r_ref = Sym.sym("u_ref", m), Sym.sym("r_ref", n)
        Y = self._h.map(N + 1)(Rm)
        Ey = Y[:, :N] - ca.reshape(y_ref, p, N)
        Eu = Um - ca.repmat(u_ref, 1, N)
        dU = Um - ca.horzcat(u_prev, Um[:, : N - 1])
        eN = Rm[:, N] - r_ref
        f = (ca.dot(Ey, ca.mtimes(self.Q, Ey)) + ca.dot(Eu, ca.mtimes(self.R, Eu))
             + ca.dot(dU, ca.mtimes(self.S, dU)) + ca.dot(eN, ca.mtimes(self.P, eN)))  # fmt: skip
        g = [ca.vertcat(*[self._F(Rm[:, k], Um[:, k]) - Rm[:, k + 1] for k in range(N)])]
        lbg, ubg = [np.zeros(n * N)], [np.zeros(n * N)]
        if qs:  # y − ε ≤ y_max and y + ε ≥ y_min at k = 1..N, step-major
            f = f + self.rho * ca.dot(eps, eps) + self.rho_l1 * ca.sum1(eps)
            Ys, Ee = Y[self.soft_outputs.tolist(), 1:], ca.repmat(eps, 1, N)
            g += [ca.vec(Ys - Ee), ca.vec(Ys + Ee)]
            lbg += [np.full(qs * N, -np.inf), np.tile(self.y_min[self.soft_outputs], N)]
            ubg += [np.tile(self.y_max[self.soft_outputs], N), np.full(qs * N, np.inf)]
        self._lbg, self._ubg = np.concatenate(lbg), np.concatenate(ubg)
        nlp = {"x": w, "p": ca.vertcat(u_prev, y_ref, u_ref, r_ref), "f": f, "g": ca.vertcat(*g)}
        opts = {**IPOPT_OPTIONS, "error_on_fail": False, **(ipopt_options or {})}
        return ca.nlpsol("nmpc_ipopt", "ipopt", nlp, opts)

    def set_input_bounds(self, lower: np.ndarray, upper: np.ndarray) -> None:
        """The input box of the next solves (both modes read it per solve; e.g. the actuator box
        shifted by an estimated input disturbance, when the model's input is u + d̂)."""
        self.u_min, self.u_max = _box((lower, upper), self.m, "u_bounds")

    def reset(self) -> None:
        """Forget the plan and the previous input: the next solve starts at :meth:`initial_plan`."""
        self._plan, self._u_last = None, None

    @property
    def plan(self) -> NMPCPlan | None:
        """Plan of the last solve (shifted, the warm start of the next one)."""
        return self._plan

    def step(self, r: np.ndarray, u: np.ndarray) -> np.ndarray:
        """F(r, u) evaluated numerically through the CasADi Function, shapes (n,), (m,) → (n,)."""
        return np.asarray(self._F(r, u), dtype=float).reshape(-1)

    def initial_plan(self, r0: np.ndarray, u_ref: np.ndarray) -> NMPCPlan:
        """Start without a previous plan: u_k = clip(u_ref, u_min, u_max) held, r rolled out
        from r0 by F, ε = 0. Cost: N evaluations of F."""
        u = np.clip(u_ref, self.u_min, self.u_max)
        R = np.empty((self.N + 1, self.n))
        R[0] = r0
        for k in range(self.N):
            R[k + 1] = self.step(R[k], u)
        return NMPCPlan(U=np.tile(u, (self.N, 1)), R=R, slack=np.zeros(self._qs))

    def solve(
        self,
        r0: np.ndarray,
        y_ref: np.ndarray,
        u_ref: np.ndarray | None = None,
        r_ref: np.ndarray | None = None,
        *,
        u_prev: np.ndarray | None = None,
        warm_start: NMPCPlan | None = None,
    ) -> NMPCSolution:
        """One NMPC sample at the state estimate r0 (n,) for the targets y_ref (p,) — or one per
        stage k = 0..N−1, (N, p), a previewed trajectory — u_ref (m,), r_ref (n,) (defaults 0;
        consistent targets F(r_ref, u_ref) = r_ref, h(r_ref) = y_ref avoid an offset).

        ``warm_start``: the plan to linearize at (RTI) or start from (IPOPT), used as given;
        default the previous plan shifted by :func:`shift_plan`, or :meth:`initial_plan` on the
        first call and after :meth:`reset`. ``u_prev`` (m,) enters only Δu_0; default the u0
        returned by the previous call (u_ref on the first). If the solver does not report
        success, raises, or returns non-finite values, the result has ``converged=False``, ``u0``
        is the first input of the warm start (the shifted previous plan) and that plan is kept
        for the next call; any further fallback is the caller's. Inputs of a converged plan are
        projected onto the input box (removing the solvers' bound tolerance).

        Cost: RTI — per Gauss–Newton step one mapped evaluation of the stage Jacobians,
        condensing O(N² n² m + N² m² p) and one dense QP; IPOPT — an interior-point NLP solve.
        """
        t0 = time.perf_counter()
        n, m, p = self.n, self.m, self.p
        r0 = np.asarray(r0, dtype=float).reshape(n)
        y_ref = np.asarray(y_ref, dtype=float)
        y_ref = np.broadcast_to(y_ref.reshape(p) if y_ref.ndim < 2 else y_ref.reshape(self.N, p), (self.N, p))
        u_ref = np.zeros(m) if u_ref is None else np.asarray(u_ref, dtype=float).reshape(m)
        r_ref = np.zeros(n) if r_ref is None else np.asarray(r_ref, dtype=float).reshape(n)
        if u_prev is None:
            u_prev = u_ref if self._u_last is None else self._u_last
        u_prev = np.asarray(u_prev, dtype=float).reshape(m)
        if warm_start is not None:
            start = warm_start
        elif self._plan is None:
            start = self.initial_plan(r0, u_ref)
        else:
            start = shift_plan(self._plan, self.step)
        refs = (u_prev, y_ref, u_ref, r_ref)
        try:
            solver = self._solve_ipopt if self.mode == "ipopt" else self._solve_rti
            plan, status, iters, qp_iters, ok = solver(start, r0, refs)
        except RuntimeError as exc:  # CasADi evaluation errors
            plan, status, iters, qp_iters, ok = None, f"error: {exc}", 0, 0, False
        if ok and not (np.all(np.isfinite(plan.U)) and np.all(np.isfinite(plan.R))):
            ok, status = False, f"non-finite solution ({status})"
        if ok:
            plan = NMPCPlan(U=np.clip(plan.U, self.u_min, self.u_max), R=plan.R, slack=plan.slack)
        else:
            plan = start
            if self.mode == "rti":  # a solver keeping state across calls starts afresh
                self._qp = self._make_qp()
        self._plan = plan
        u0 = plan.U[0].copy()
        self._u_last = u0
        return NMPCSolution(u0=u0, plan=plan, status=status, iterations=iters,
                            qp_iterations=qp_iters, solve_seconds=time.perf_counter() - t0,
                            converged=ok)  # fmt: skip

    def _solve_ipopt(self, start: NMPCPlan, r0: np.ndarray, refs: tuple):
        n, m, N = self.n, self.m, self.N
        qs, nr = self._qs, n * (N + 1)
        w0 = np.concatenate([start.R.ravel(), start.U.ravel(), start.slack])
        free = np.full(n * N, np.inf)
        lbw = np.concatenate([r0, -free, np.tile(self.u_min, N), np.zeros(qs)])
        ubw = np.concatenate([r0, free, np.tile(self.u_max, N), np.full(qs, np.inf)])
        u_prev, y_ref, u_ref, r_ref = refs
        params = np.concatenate([u_prev, y_ref.ravel(), u_ref, r_ref])
        sol = self._nlp(x0=w0, p=params, lbx=lbw, ubx=ubw, lbg=self._lbg, ubg=self._ubg)
        st = self._nlp.stats()
        w = np.asarray(sol["x"], dtype=float).reshape(-1)
        plan = NMPCPlan(U=w[nr : nr + m * N].reshape(N, m), R=w[:nr].reshape(N + 1, n),
                        slack=w[nr + m * N :])  # fmt: skip
        return plan, str(st["return_status"]), int(st.get("iter_count", 0)), 0, bool(st["success"])

    def _solve_rti(self, start: NMPCPlan, r0: np.ndarray, refs: tuple):
        plan, qp_iters, status = start, 0, ""
        nu = self.N * self.m
        for it in range(1, self.sqp_iterations + 1):
            qp = self._condensed_qp(plan, r0, refs)
            if qp is None:
                return None, "non-finite QP data", it, qp_iters, False
            H, g, A, lba, uba, lbx, ubx, G, phi = qp
            z = self._qp(h=H, g=g, a=A, lba=lba, uba=uba, lbx=lbx, ubx=ubx)["x"][:, 0].copy()
            st = self._qp.stats()
            qp_iters += int(st.get("iter_count", 0))
            status = str(st.get("return_status", ""))
            if not st["success"]:
                return None, status, it, qp_iters, False
            dU, dR = z[:nu], G @ z[:nu] + phi
            new = NMPCPlan(U=plan.U + dU.reshape(self.N, self.m), R=plan.R + dR, slack=z[nu:])
            change = max(np.abs(dU).max(), np.abs(dR).max(),
                         np.abs(new.slack - plan.slack).max(initial=0.0))  # fmt: skip
            plan = new
            if self.sqp_iterations > 1 and change <= self.sqp_tol:
                return plan, status, it, qp_iters, True
        if self.sqp_iterations == 1:
            return plan, status, 1, qp_iters, True
        status = (f"{status}; Gauss-Newton not converged in {self.sqp_iterations} steps "
                  f"(last step {change:.2e} > sqp_tol)")  # fmt: skip
        return plan, status, self.sqp_iterations, qp_iters, False

    def _condensed_qp(self, plan: NMPCPlan, r0: np.ndarray, refs: tuple):
        """Gauss–Newton QP at ``plan`` condensed in z = [ΔU; ε] (module docstring).

        Returns (H, g, A, lba, uba, lbx, ubx, G, φ) with G (N+1, n, N·m), φ (N+1, n) the
        prediction Δr_k = G_k ΔU + φ_k, or None when the data are not finite (a NaN estimate,
        an overflowing linearization).
        Cost: one mapped stage evaluation, O(N² n² m) for G, O(N² m² (p + N)) for H.
        """
        N, n, m, p, qs = self.N, self.n, self.m, self.p, self._qs
        u_prev, y_ref, u_ref, r_ref = refs
        Ub, Rb = plan.U, plan.R
        out = self._lin(r=Rb.T, u=np.vstack([Ub, Ub[-1:]]).T)
        if not all(np.all(np.isfinite(o)) for o in out.values()):
            return None
        Fv = out["f"].T  # (N+1, n); blocks k of the stage Jacobians as (N+1, ·, ·) views:
        Ak = out["A"].T.reshape(N + 1, n, n).transpose(0, 2, 1)
        Bk = out["B"].T.reshape(N + 1, m, n).transpose(0, 2, 1)
        hv = out["h"].T
        Ck = out["C"].T.reshape(N + 1, n, p).transpose(0, 2, 1)
        d = Fv[:N] - Rb[1:]
        nu = N * m
        G = np.zeros((N + 1, n, nu))
        phi = np.empty((N + 1, n))
        phi[0] = r0 - Rb[0]
        for k in range(N):
            c = k * m
            G[k + 1, :, :c] = Ak[k] @ G[k, :, :c]
            G[k + 1, :, c : c + m] = Bk[k]
            phi[k + 1] = Ak[k] @ phi[k] + d[k]
        Gy = Ck @ G  # (N+1, p, N m)
        y_lin = hv + (Ck @ phi[:, :, None])[:, :, 0]  # outputs of the prediction at ΔU = 0
        QG = (self.Q @ Gy[:N]).reshape(N * p, nu)
        Gs = Gy[:N].reshape(N * p, nu)
        PG = self.P @ G[N]
        Hu = Gs.T @ QG + self._H_const + G[N].T @ PG
        du_bar = self._D @ Ub.ravel()
        du_bar[:m] -= u_prev
        gu = (QG.T @ (y_lin[:N] - y_ref).ravel() + self._Rbar @ (Ub - u_ref).ravel()
              + self._SD.T @ du_bar + PG.T @ (Rb[N] + phi[N] - r_ref))  # fmt: skip
        H = np.zeros((nu + qs, nu + qs))
        H[:nu, :nu] = 2.0 * Hu
        H[nu:, nu:] = 2.0 * self.rho * np.eye(qs)
        H = 0.5 * (H + H.T)
        g = np.concatenate([2.0 * gu, np.full(qs, self.rho_l1)])
        up, lo = self._up, self._lo
        A = np.vstack([np.hstack([Gy[1:, up].reshape(-1, nu), self._E_up]),
                       np.hstack([Gy[1:, lo].reshape(-1, nu), self._E_lo])])  # fmt: skip
        lba = np.concatenate([np.full(N * up.size, -np.inf),
                              (self.y_min[lo] - y_lin[1:, lo]).ravel()])  # fmt: skip
        uba = np.concatenate([(self.y_max[up] - y_lin[1:, up]).ravel(),
                              np.full(N * lo.size, np.inf)])  # fmt: skip
        lbx = np.concatenate([(self.u_min - Ub).ravel(), np.zeros(qs)])
        ubx = np.concatenate([(self.u_max - Ub).ravel(), np.full(qs, np.inf)])
        if not (np.all(np.isfinite(g)) and np.all(np.isfinite(A))
                and not any(np.isnan(b).any() for b in (lba, uba, lbx, ubx))):  # fmt: skip
            return None
        return H, g, A, lba, uba, lbx, ubx, G, phi
