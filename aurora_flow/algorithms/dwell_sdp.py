"""Tight dwell-time certificate for one switch of Theorem 1, by semidefinite programming.

Rule. For the switch A_prev (r₀×r₀) → A_new (r₁×r₁) with switch map E (E = [I; 0] if r₁ ≥ r₀,
[I 0] if r₁ < r₀: the shared leading coordinates are kept), any P_prev, P_new ≻ 0 with

    A_iᵀ P_i A_i ⪯ λ̄² P_i                   (V_i = xᵀP_i x decays like λ̄^{2k} in loop i)
    Eᵀ P_new E ⪯ μ P_prev,   E P_prev Eᵀ ⪯ μ P_new

certify Theorem 1's dwell τ_d = ln μ / ln(1/λ̄), enforced as ⌊τ_d⌋ + 1 steps (the convention of
``aurora_flow.supervision.switching``; since V decays like λ̄^{2k}, μλ̄^{2τ} < 1 would already
suffice, so the paper's bound holds with a factor 2 to spare). The proof only uses the forward
inequality V_new ≤ μ V_prev, but with both matrices free it is degenerate: scaling P_new down
drives μ to 0 (then max(1, μ) = 1 for every pair). Only the scale-free two-sided (family)
condition V_p ≤ μ V_q for p, q ∈ {prev, new} (Hespanha & Morse 1999) bounds the growth over
repeated switching; it also covers a revert new → prev, and gives μ ≥ 1 without a clamp. The
certificate is per switch: P_new here and P_prev of the next switch are optimized separately.

Math. For fixed λ̄ the smallest μ is a generalized eigenvalue problem (μ multiplies a variable),
quasiconvex but not convex; bisection would need ~10 SDPs per λ̄. Instead Newton's method runs on
the margin s(μ) = max{s : the LMIs hold with μP_prev − EᵀP_newE ⪰ sI and μP_new − EP_prevEᵀ ⪰ sI,
tr P_prev + tr P_new = r₀ + r₁}, whose root is μ*(λ̄); ds/dμ and ds/dλ̄² are read off the dual
matrices (envelope theorem). s is convex right of the root and concave left of it, so the iterates
approach it monotonically; 2–5 SDPs reach 1 % in ln μ. Every solve yields matrices whose exact
(λ̄, μ) are recomputed in numpy, so each is a certificate; the smallest τ_d wins. The rate is
λ̄ = ρ + θ(1 − ρ), ρ = max spectral radius; θ starts at 0.1 and moves by factors of 2 in the
direction of decreasing τ_d (sign of dτ_d/dθ from the same duals) while a move gains ≥ 0.5 %,
which finds the minimum of a unimodal τ_d(θ). A common
quadratic Lyapunov function (one P, μ = 1, τ_d = 0) is tested first.

Numerics. The SDPs are posed in the coordinates where the λ̄-scaled Lyapunov matrices
(A/λ̄)ᵀP(A/λ̄) − P = −I are the identity, so strongly non-normal loops with ρ ≈ 1 stay well
conditioned. Results are verified a posteriori in the original coordinates; today's certificate
(:func:`aurora_flow.algorithms.lqr.lyapunov_matrix`, μ = max(1, λ_max(P_new)/λ_min(P_prev)),
λ̄ = ρ) is returned instead whenever no SDP certificate with smaller τ_d and μ is found in time.
Cost: each SDP is O(r⁶) (interior point on r(r+1) unknowns); a handful are solved per switch.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, fields
from typing import Any, Literal

import numpy as np
import scipy.linalg as sla

from aurora_flow.algorithms.lqr import lyapunov_matrix

__all__ = ["TightDwell", "dwell_bound", "shared_lyapunov", "strict_steps", "tight_dwell", "verify_certificate"]

Method = Literal["sdp", "common_lyapunov", "lyapunov_fallback"]

_THETA_MIN, _THETA_MAX = 0.005, 0.9


@dataclass(frozen=True)
class TightDwell:
    """Dwell certificate of one switch (``steps`` is the enforced integer dwell ⌊τ_d⌋ + 1).

    ``lambda_bar``, ``mu``: the certified rate and jump factor of ``P_prev`` (r₀×r₀) and ``P_new``
    (r₁×r₁) (normalized λ_min(P_prev) = 1). ``baseline_*``: today's certificate for comparison.
    ``residual_rate`` = min_i λ_min(λ̄²P_i − A_iᵀP_iA_i)/‖P_i‖₂ and ``residual_mu`` = the same for
    μP_prev − EᵀP_newE and μP_new − EP_prevEᵀ (fallback: the forward one only); a certificate of
    method "sdp" or "common_lyapunov" has both ≥ −tol. ``solve_seconds`` excludes the one-time
    ``import cvxpy``.
    """

    lambda_bar: float
    mu: float
    tau_d: float
    steps: int
    P_prev: np.ndarray
    P_new: np.ndarray
    method: Method
    reason: str | None
    solve_seconds: float
    baseline_mu: float
    baseline_lambda_bar: float
    baseline_tau_d: float
    baseline_steps: int
    common_lyapunov: bool
    residual_rate: float
    residual_mu: float
    sdp_solves: int

    def to_dict(self) -> dict[str, Any]:
        """Scalar fields only (no matrices), JSON-ready: non-finite floats become None."""
        out: dict[str, Any] = {}
        for f in fields(self):
            if f.name in ("P_prev", "P_new"):
                continue
            v = getattr(self, f.name)
            if isinstance(v, (float, np.floating)):
                v = float(v) if math.isfinite(v) else None
            elif isinstance(v, (np.integer, np.bool_)):
                v = v.item()
            out[f.name] = v
        return out


# ----------------------------------------------------------------------------- small helpers
def strict_steps(bound: float) -> int:
    """The integer dwell enforced for τ_d > bound: ⌊bound⌋ + 1 (2⁶² for an infinite bound)."""
    return math.floor(bound) + 1 if math.isfinite(bound) else 2**62


def dwell_bound(mu: float, rate: float) -> float:
    """Theorem 1's τ_d = ln μ / ln(1/rate), with the limits μ = 1 → 0, rate = 0 → 0, rate ≥ 1 → ∞."""
    if mu <= 1.0 or rate <= 0.0:
        return 0.0
    if rate >= 1.0:
        return math.inf
    return math.log(mu) / math.log(1.0 / rate)


def _sym(M: np.ndarray) -> np.ndarray:
    return 0.5 * (M + M.T)


def _switch_map(r0: int, r1: int) -> np.ndarray:
    """E (r₁×r₀): new coordinates of an old state (the shared leading coordinates are kept)."""
    return np.eye(r1, r0)


def _scaled_lyapunov(A: np.ndarray, lam: float) -> np.ndarray:
    """P with (A/λ̄)ᵀP(A/λ̄) − P = −I, so AᵀPA = λ̄²(P − I) ⪯ λ̄²P (Bartels–Stewart after the
    bilinear transform; the Kronecker solve scipy uses below n = 10 fails for λ̄ ≈ ρ).

    Only the solve coordinates are built from it, so eigenvalues below the exact bound P ⪰ I
    (rounding, for extremely ill-conditioned A) are lifted to 1.
    """
    P = _sym(sla.solve_discrete_lyapunov((A / lam).T, np.eye(A.shape[0]), method="bilinear"))
    w, U = np.linalg.eigh(P)
    if w[0] < 1.0:
        P = _sym((U * np.maximum(w, 1.0)) @ U.T)
    return P


def _norm_in(M: np.ndarray, C_out: np.ndarray, C_in: np.ndarray) -> float:
    """‖C_outᵀ M C_in⁻ᵀ‖₂, i.e. sqrt(λ_max(MᵀX_out M, X_in)) for X = CCᵀ (Cholesky factors)."""
    N = sla.solve_triangular(C_in, (C_out.T @ M).T, lower=True).T
    return float(np.linalg.norm(N, 2))


def _geometric_mean(P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """P # Q = P^{1/2}(P^{-1/2} Q P^{-1/2})^{1/2}P^{1/2} (via the Cholesky factor of P)."""
    L = np.linalg.cholesky(P)
    M = _sym(sla.solve_triangular(L, sla.solve_triangular(L, Q, lower=True).T, lower=True))
    w, U = np.linalg.eigh(M)
    R = L @ U
    return _sym((R * np.sqrt(np.maximum(w, 0.0))) @ R.T)


def _min_eig_rel(M: np.ndarray, scale: np.ndarray) -> float:
    return float(np.linalg.eigvalsh(_sym(M))[0] / max(np.linalg.norm(scale, 2), np.finfo(float).tiny))


def verify_certificate(
    A_prev: np.ndarray, A_new: np.ndarray, P_prev: np.ndarray, P_new: np.ndarray,
    lambda_bar: float, mu: float, *, two_sided: bool = True,
) -> tuple[float, float]:
    """A-posteriori residuals of a dwell certificate in the given (original) coordinates.

    Returns (min_i λ_min(λ̄²P_i − A_iᵀP_iA_i)/‖P_i‖₂, min λ_min(μP_prev − EᵀP_newE)/‖μP_prev‖₂
    [and of μP_new − EP_prevEᵀ if ``two_sided``]); both ≥ −tol means verified. Cost: O(r³).
    """
    A0, A1 = np.asarray(A_prev, float), np.asarray(A_new, float)
    P0, P1 = np.asarray(P_prev, float), np.asarray(P_new, float)
    E = _switch_map(A0.shape[0], A1.shape[0])
    lam2 = lambda_bar**2
    res_rate = min(_min_eig_rel(lam2 * P - A.T @ P @ A, P) for A, P in ((A0, P0), (A1, P1)))
    res_mu = _min_eig_rel(mu * P0 - E.T @ P1 @ E, mu * P0)
    if two_sided:
        res_mu = min(res_mu, _min_eig_rel(mu * P1 - E @ P0 @ E.T, mu * P1))
    return res_rate, res_mu


def shared_lyapunov(A_prev: np.ndarray, A_new: np.ndarray, thetas: tuple[float, ...] = (0.05, 0.1, 0.2, 0.4, 0.7),
                    tol: float = 1e-9) -> tuple[np.ndarray, float] | None:
    """A common quadratic Lyapunov function without an SDP: for each loop A_i and
    λ̄ = ρ_i + θ(1 − ρ_i), the scaled Lyapunov matrix P (A_iᵀPA_i = λ̄²(P − I)) certifies any
    loop A at the rate ‖A‖_P = ‖Cᵀ A C⁻ᵀ‖₂ (P = CCᵀ). When both rates are below 1, P is common
    to the two loops: μ = 1 and every switching sequence decays at the larger rate. Redesigns are
    small changes of a loop, so one loop's matrix often serves the other. Returns (P, rate) with
    the smallest rate, verified (:func:`verify_certificate`), or None (different orders, or no
    try succeeds). Cost O(r³) per try, at any order."""
    A0, A1 = np.asarray(A_prev, dtype=float), np.asarray(A_new, dtype=float)
    if A0.shape != A1.shape:
        return None
    best: tuple[np.ndarray, float] | None = None
    for A in (A0, A1):
        rho = float(np.max(np.abs(np.linalg.eigvals(A))))
        if not rho < 1.0:
            return None
        for theta in thetas:
            P = _scaled_lyapunov(A, rho + theta * (1.0 - rho))
            try:
                C = np.linalg.cholesky(P)
            except np.linalg.LinAlgError:
                continue
            rate = max(_norm_in(A0, C, C), _norm_in(A1, C, C))
            if rate < 1.0 and (best is None or rate < best[1]):
                best = (P, rate)
    if best is None:
        return None
    P, rate = best
    rate = min(rate * (1.0 + 1e-12), np.nextafter(1.0, 0.0))
    res_rate, res_mu = verify_certificate(A0, A1, P, P, rate, 1.0)
    return (P, rate) if min(res_rate, res_mu) >= -tol else None


@dataclass(frozen=True)
class _Candidate:
    lam: float
    mu: float
    tau: float
    P0: np.ndarray
    P1: np.ndarray


class _Coordinates:
    """Loop i is solved in x = L_i⁻ᵀ x̃ (P_i = L_i X_i L_iᵀ); exact certificate evaluation there."""

    def __init__(self, A0: np.ndarray, A1: np.ndarray, L0: np.ndarray, L1: np.ndarray,
                 *, shared: bool = False) -> None:
        E = _switch_map(A0.shape[0], A1.shape[0])
        self.L0, self.L1 = L0, L1
        self.B0 = _norm_free(L0, A0)
        self.B1 = _norm_free(L1, A1)
        if shared:  # factors from _shared_factors: the maps below are E and Eᵀ exactly
            self.F, self.G = E, E.T.copy()
        else:  # F = L1ᵀ E L0⁻ᵀ (forward), G = L0ᵀ Eᵀ L1⁻ᵀ (reverse)
            self.F = sla.solve_triangular(L0, (L1.T @ E).T, lower=True).T
            self.G = sla.solve_triangular(L1, (L0.T @ E.T).T, lower=True).T

    def evaluate(self, X0: np.ndarray, X1: np.ndarray) -> _Candidate | None:
        """Exact (λ̄, μ, τ_d) of the pair (X0, X1) with the optimal relative scale, or None."""
        try:
            C0 = np.linalg.cholesky(_sym(X0))
            C1 = np.linalg.cholesky(_sym(X1))
        except np.linalg.LinAlgError:
            return None
        lam = max(_norm_in(self.B0, C0, C0), _norm_in(self.B1, C1, C1)) * (1.0 + 1e-12)
        m01 = _norm_in(self.F, C1, C0) ** 2  # λ_max(FᵀX1F, X0)
        m10 = _norm_in(self.G, C0, C1) ** 2  # λ_max(GᵀX0G, X1)
        if not (lam < 1.0 and m01 > 0 and m10 > 0 and math.isfinite(m01 * m10)):
            return None
        c = math.sqrt(m10 / m01)
        mu = max(1.0, math.sqrt(m01 * m10) * (1.0 + 1e-12))
        P0 = _sym(self.L0 @ X0 @ self.L0.T)
        P1 = _sym(c * (self.L1 @ X1 @ self.L1.T))
        s = float(np.linalg.eigvalsh(P0)[0])
        if not s > 0:
            return None
        return _Candidate(lam, mu, dwell_bound(mu, lam), P0 / s, P1 / s)


def _norm_free(L: np.ndarray, A: np.ndarray) -> np.ndarray:
    """Lᵀ A L⁻ᵀ."""
    return sla.solve_triangular(L, (L.T @ A).T, lower=True).T


class _Budget:
    def __init__(self, seconds: float) -> None:
        self.start = time.perf_counter()
        self.deadline = self.start + seconds
        self.last = 0.0  # duration of the last solve

    def remaining(self) -> float:
        return self.deadline - time.perf_counter()

    def allows_solve(self) -> bool:
        return self.remaining() > 0.6 * self.last

    def elapsed(self) -> float:
        return time.perf_counter() - self.start


class _Solver:
    """Runs cvxpy problems under the budget; Clarabel first, SCS as second choice."""

    _ACCEPT = ("optimal", "optimal_inaccurate")

    def __init__(self, cp: Any, solver: str, budget: _Budget) -> None:
        self.cp, self.budget = cp, budget
        installed = set(cp.installed_solvers())
        order = [solver] + [s for s in ("CLARABEL", "SCS") if s != solver]
        self.order = [s for s in order if s in installed]
        if not self.order:
            raise RuntimeError("neither CLARABEL nor SCS is installed for cvxpy")
        self.solves = 0
        self.errors: list[str] = []
        self.faer = True  # cleared if this Clarabel build lacks the faer solver

    def _options(self, name: str, seconds: float) -> dict[str, Any]:
        if name == "CLARABEL":
            # faer (supernodal LDLᵀ), one thread: 2–3× faster than the default on these dense KKT
            # systems; more threads only contend on a 2-core machine.
            extra = {"direct_solve_method": "faer", "max_threads": 1} if self.faer else {}
            return {"time_limit": max(seconds, 1e-3), **extra}
        return {"time_limit_secs": max(seconds, 1e-3), "eps_abs": 1e-7, "eps_rel": 1e-7,
                "max_iters": 100_000}

    def solve(self, problem: Any, *, first: str | None = None, cap: float = math.inf) -> bool:
        """True if solved (status optimal or optimal_inaccurate) within the budget.

        ``first``: solver to try before the configured order; ``cap``: seconds for this call.
        """
        order = self.order if first not in self.order else [first] + [n for n in self.order if n != first]
        stop = time.perf_counter() + cap
        for name in order:
            remaining = min(self.budget.remaining(), stop - time.perf_counter())
            if remaining <= 0:
                self.errors.append("time limit reached")
                return False
            t = time.perf_counter()
            try:
                with warnings.catch_warnings():  # "solution may be inaccurate": verified below
                    warnings.simplefilter("ignore")
                    try:
                        problem.solve(solver=name, **self._options(name, remaining))
                    except Exception:
                        if not (name == "CLARABEL" and self.faer):
                            raise
                        self.faer = False
                        problem.solve(solver=name, **self._options(name, self.budget.remaining()))
                ok = problem.status in self._ACCEPT
                if not ok:
                    self.errors.append(f"{name}: status {problem.status}")
            except Exception as exc:  # noqa: BLE001 - any solver failure: try the next solver
                ok = False
                self.errors.append(f"{name}: {type(exc).__name__}: {exc}")
            self.budget.last = time.perf_counter() - t
            self.solves += 1
            if ok:
                return True
        return False


# ----------------------------------------------------------------------------- SDPs
class _JointMargin:
    """max s s.t. aX_i − B_iᵀX_iB_i ⪰ 0, μX0 − FᵀX1F ⪰ sI, μX1 − GᵀX0G ⪰ sI, tr X0 + tr X1 = r₀ + r₁."""

    def __init__(self, cp: Any, co: _Coordinates) -> None:
        r0, r1 = co.B0.shape[0], co.B1.shape[0]
        self.X0 = cp.Variable((r0, r0), symmetric=True)
        self.X1 = cp.Variable((r1, r1), symmetric=True)
        self.s = cp.Variable()
        self.a = cp.Parameter(nonneg=True)
        self.mu = cp.Parameter(nonneg=True)
        X0, X1, s = self.X0, self.X1, self.s

        def sym(M):
            return (M + M.T) / 2

        self.cons = [
            sym(self.a * X0 - co.B0.T @ X0 @ co.B0) >> 0,
            sym(self.a * X1 - co.B1.T @ X1 @ co.B1) >> 0,
            sym(self.mu * X0 - co.F.T @ X1 @ co.F) - s * np.eye(r0) >> 0,
            sym(self.mu * X1 - co.G.T @ X0 @ co.G) - s * np.eye(r1) >> 0,
            cp.trace(X0) + cp.trace(X1) == r0 + r1,
        ]
        self.problem = cp.Problem(cp.Maximize(s), self.cons)

    def run(self, solver: _Solver, a: float, mu: float) -> tuple[float, float, float, np.ndarray, np.ndarray] | None:
        """(s, ds/da, ds/dμ, X0, X1) or None."""
        self.a.value, self.mu.value = a, mu
        if not solver.solve(self.problem) or self.s.value is None:
            return None
        X0, X1 = np.asarray(self.X0.value), np.asarray(self.X1.value)
        Z = [c.dual_value for c in self.cons[:4]]
        if any(z is None for z in Z):
            return None
        ds_da = float(np.sum(Z[0] * X0) + np.sum(Z[1] * X1))
        ds_dmu = float(np.sum(Z[2] * X0) + np.sum(Z[3] * X1))
        return float(self.s.value), ds_da, ds_dmu, X0, X1


def _shared_factors(S0: np.ndarray, S1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cholesky factors L0, L1 of the solve coordinates (P_i = L_i X_i L_iᵀ).

    The shared r_s = min(r₀, r₁) coordinates get one factor, that of the geometric mean of the
    surrogates' shared blocks (it balances the pair); the extra coordinates of the larger loop get
    the factor of its surrogate's trailing block. Then L1ᵀ E L0⁻ᵀ = E, so the switch map stays
    sparse, and μ = 1 means X_big = blkdiag(X_small, ·).
    """
    r0, r1 = S0.shape[0], S1.shape[0]
    rs = min(r0, r1)
    small, big = (S0, S1) if r0 <= r1 else (S1, S0)
    Ls = np.linalg.cholesky(_geometric_mean(small, big[:rs, :rs]))
    Lb = sla.block_diag(Ls, np.linalg.cholesky(big[rs:, rs:])) if big.shape[0] > rs else Ls
    return (Ls, Lb) if r0 <= r1 else (Lb, Ls)


def _no_common_lyapunov(A0: np.ndarray, A1: np.ndarray) -> bool:
    """Cheap proof that no P has ‖A0‖_P, ‖A1‖_P < 1 (equal orders only): the P-norm ball is convex
    and submultiplicative, so convex combinations and products would have ρ < 1."""
    if A0.shape != A1.shape:
        return False
    tests = [t * A0 + (1 - t) * A1 for t in (0.25, 0.5, 0.75)] + [A0 @ A1, A0 @ A0 @ A1, A0 @ A1 @ A1]
    return any(float(np.max(np.abs(np.linalg.eigvals(M)))) >= 1.0 for M in tests)


def _common_lyapunov(
    cp: Any, solver: _Solver, co: _Coordinates, a: float, *, first: str | None, cap: float,
) -> tuple[_Candidate | None, bool]:
    """max s s.t. aX − B_iᵀXB_i ⪰ sI for one X (blkdiag(X_small, C) on the larger loop when the
    orders differ: μ = 1 forces that structure), tr X = r.

    Returns (the evaluated certificate if s > 0, whether the SDP was solved at all).
    """
    r0, r1 = co.B0.shape[0], co.B1.shape[0]
    rs, rb = min(r0, r1), max(r0, r1)
    Xs = cp.Variable((rs, rs), symmetric=True)
    if rb > rs:
        C = cp.Variable((rb - rs, rb - rs), symmetric=True)
        Xb = cp.bmat([[Xs, np.zeros((rs, rb - rs))], [np.zeros((rb - rs, rs)), C]])
    else:
        Xb = Xs
    X0, X1 = (Xs, Xb) if r0 <= r1 else (Xb, Xs)
    s = cp.Variable()
    cons = []
    for X, B in ((X0, co.B0), (X1, co.B1)):
        M = a * X - B.T @ X @ B
        cons.append((M + M.T) / 2 - s * np.eye(X.shape[0]) >> 0)
    cons.append(cp.trace(Xb) == rb)
    problem = cp.Problem(cp.Maximize(s), cons)
    if not solver.solve(problem, first=first, cap=cap) or s.value is None:
        return None, False
    conclusive = problem.status == "optimal"  # a time-capped "inaccurate" s < 0 proves nothing
    if not s.value > 0:
        return None, conclusive
    return co.evaluate(np.asarray(X0.value), np.asarray(X1.value)), conclusive


# ----------------------------------------------------------------------------- public API
def tight_dwell(
    A_prev: np.ndarray,
    A_new: np.ndarray,
    *,
    time_limit: float = 1.0,
    solver: str = "CLARABEL",
    lambda_bar: float | None = None,
    P_prev: np.ndarray | None = None,
    P_new: np.ndarray | None = None,
    baseline_mu: float | None = None,
    baseline_lambda_bar: float | None = None,
    theta: float = 0.1,
    rtol: float = 0.01,
    tol: float = 1e-9,
) -> TightDwell:
    """Smallest Theorem-1 dwell τ_d = ln μ / ln(1/λ̄) over quadratic certificates of A_prev → A_new.

    Shapes: A_prev (r₀, r₀), A_new (r₁, r₁), both Schur stable; orders may differ (switch map E
    keeps the shared leading coordinates). ``P_prev``, ``P_new``, ``baseline_mu``,
    ``baseline_lambda_bar``: today's certificate (computed with ``lyapunov_matrix`` and ρ when not
    given), used for comparison and as the fallback. ``lambda_bar``: fix λ̄ instead of searching
    (must lie in (ρ, 1)). ``theta``: start of the search λ̄ = ρ + θ(1 − ρ). ``rtol``: stop the
    μ-iteration when the predicted gain in ln μ is below this fraction. ``tol``: verification
    tolerance of the residuals. ``time_limit``: wall-clock seconds for all SDPs (the last solve may
    overrun by one solver iteration); solver "CLARABEL" (default) or "SCS", the other is tried if
    it fails.

    Returns the certificate with the smallest τ_d found (method "common_lyapunov" or "sdp"), or
    today's (method "lyapunov_fallback", with the reason) if none with τ_d < today's and
    μ ≤ today's was found, verified, within the time limit.

    Raises:
        ValueError: if a loop is not Schur stable, ``lambda_bar`` ≥ 1, or the solver is unknown.
    """
    t_call = time.perf_counter()
    A0 = np.atleast_2d(np.asarray(A_prev, dtype=float))
    A1 = np.atleast_2d(np.asarray(A_new, dtype=float))
    for name, A in (("A_prev", A0), ("A_new", A1)):
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ValueError(f"{name} must be square, got shape {A.shape}")
    rho = max(float(np.max(np.abs(np.linalg.eigvals(A)))) for A in (A0, A1))
    if not rho < 1.0:
        raise ValueError(f"closed loops must be Schur stable, spectral radius {rho:.6g}")
    if lambda_bar is not None and not lambda_bar < 1.0:
        raise ValueError(f"lambda_bar must be < 1, got {lambda_bar}")
    if solver.upper() not in ("CLARABEL", "SCS"):
        raise ValueError(f"solver must be 'CLARABEL' or 'SCS', got {solver!r}")

    # today's certificate
    Pb0 = lyapunov_matrix(A0) if P_prev is None else np.asarray(P_prev, dtype=float)
    Pb1 = lyapunov_matrix(A1) if P_new is None else np.asarray(P_new, dtype=float)
    mu_b = (max(1.0, float(np.linalg.eigvalsh(Pb1)[-1] / np.linalg.eigvalsh(Pb0)[0]))
            if baseline_mu is None else float(baseline_mu))
    lam_b = rho if baseline_lambda_bar is None else float(baseline_lambda_bar)
    tau_b = dwell_bound(mu_b, lam_b)
    steps_b = strict_steps(tau_b)
    solves = 0

    def result(c: _Candidate, method: Method, reason: str | None, seconds: float) -> TightDwell:
        rr, rm = verify_certificate(A0, A1, c.P0, c.P1, c.lam, c.mu)
        return TightDwell(c.lam, c.mu, c.tau, strict_steps(c.tau), c.P0, c.P1, method, reason,
                          seconds, mu_b, lam_b, tau_b, steps_b, method == "common_lyapunov",
                          rr, rm, solves)

    def fallback(reason: str, seconds: float | None = None) -> TightDwell:
        rr, rm = verify_certificate(A0, A1, Pb0, Pb1, lam_b, mu_b, two_sided=False)
        secs = time.perf_counter() - t_call if seconds is None else seconds
        return TightDwell(lam_b, mu_b, tau_b, steps_b, Pb0, Pb1, "lyapunov_fallback", reason,
                          secs, mu_b, lam_b, tau_b, steps_b, False, rr, rm, solves)

    if lambda_bar is not None and not lambda_bar > rho:
        return fallback(f"lambda_bar = {lambda_bar:.10g} ≤ spectral radius {rho:.10g}: "
                        "no P satisfies AᵀPA ⪯ λ̄²P (‖A‖_P ≥ ρ(A) for every P)")
    if not time_limit > 0:
        return fallback(f"time_limit = {time_limit} leaves no time for an SDP")

    import cvxpy as cp  # slow import, kept out of module import and out of the time budget

    budget = _Budget(time_limit)
    try:
        sv = _Solver(cp, solver.upper(), budget)
    except RuntimeError as exc:
        return fallback(str(exc), budget.elapsed())

    def finish_fallback(reason: str) -> TightDwell:
        nonlocal solves
        solves = sv.solves
        return fallback(reason, budget.elapsed())

    def verified(c: _Candidate | None) -> bool:
        if c is None:
            return False
        rr, rm = verify_certificate(A0, A1, c.P0, c.P1, c.lam, c.mu)
        return rr >= -tol and rm >= -tol

    def search_rate(th: float) -> float:
        return rho + th * (1.0 - rho)

    lam0 = lambda_bar if lambda_bar is not None else search_rate(theta)
    try:
        S0, S1 = _scaled_lyapunov(A0, lam0), _scaled_lyapunov(A1, lam0)
        co = _Coordinates(A0, A1, *_shared_factors(S0, S1), shared=True)
    except (np.linalg.LinAlgError, ValueError) as exc:
        return finish_fallback(f"coordinate transform failed: {exc}")

    # 1) common quadratic Lyapunov function: μ = 1, τ_d = 0. SCS first, capped: away from the
    #    feasibility boundary (the usual case) it answers in ~100 iterations, several times
    #    faster than Clarabel; near it SCS stalls, and the test is repeated with Clarabel after
    #    the μ-search if time remains.
    a_c = 1.0 if lambda_bar is None else (lambda_bar * (1.0 - 1e-7)) ** 2
    common_pending = not _no_common_lyapunov(A0, A1)

    def common_test(first: str | None, cap: float) -> _Candidate | None:
        nonlocal common_pending
        c, conclusive = _common_lyapunov(cp, sv, co, a_c, first=first, cap=cap)
        common_pending = common_pending and not conclusive
        if c is None or c.mu > 1.0 + 1e-9:
            return None
        c = _Candidate(c.lam, 1.0, 0.0, c.P0, c.P1)
        ok = verified(c) and (lambda_bar is None or c.lam <= lambda_bar)
        return c if ok else None

    if common_pending and budget.allows_solve():
        c = common_test("SCS", 0.2 * time_limit)
        if c is not None:
            solves = sv.solves
            return result(c, "common_lyapunov", None, budget.elapsed())
    if tau_b == 0.0:  # nothing but a common Lyapunov function can match today's τ_d = 0
        c = common_test(None, math.inf) if common_pending and budget.allows_solve() else None
        if c is not None:
            solves = sv.solves
            return result(c, "common_lyapunov", None, budget.elapsed())
        return finish_fallback("today's μ is already 1 (τ_d = 0) and no common Lyapunov function "
                               "was certified")

    if not budget.allows_solve():
        return finish_fallback(f"no verified SDP certificate after {sv.solves} SDP solve(s): "
                               "time limit reached")

    # 2) μ-search from the surrogate pair (the λ̄-scaled Lyapunov matrices, an upper bound)
    surrogate = co.evaluate(np.linalg.solve(co.L0, np.linalg.solve(co.L0, S0).T),
                            np.linalg.solve(co.L1, np.linalg.solve(co.L1, S1).T))
    mu_hi0 = surrogate.mu if surrogate is not None else mu_b
    joint = _JointMargin(cp, co)

    best: _Candidate | None = None
    out_of_time = False
    rejected = 0  # solutions whose certificate failed the exact check

    def consider(c: _Candidate | None) -> None:
        nonlocal best, rejected
        if c is None or (lambda_bar is not None and c.lam > lambda_bar) or not verified(c):
            rejected += 1
        elif best is None or c.tau < best.tau:
            best = c

    def mu_search(th: float, mu_start: float, hi: float) -> tuple[float, tuple[float, float, float] | None]:
        """Newton on s(μ) at λ̄(θ). Returns (best ln μ certified at this λ̄, (ds/da, ds/dμ, |s|) of
        the solve closest to s = 0, for the λ̄ step)."""
        # a fixed λ̄ is solved for with a margin of 1e-7, above the solver's feasibility error
        lam = lambda_bar * (1.0 - 1e-7) if lambda_bar is not None else search_rate(th)
        a = lam * lam
        nonlocal out_of_time
        lo, t_hi = 0.0, math.log(hi) if math.isfinite(hi) else math.inf
        mu, slope = mu_start, None
        while True:
            if not budget.allows_solve():
                out_of_time = True
                break
            out = joint.run(sv, a, mu)
            if out is None:
                break
            s, ds_da, ds_dmu, X0, X1 = out
            c = co.evaluate(X0, X1)
            consider(c)
            if c is not None and c.lam <= lam * (1 + 1e-6):
                t_hi = min(t_hi, math.log(c.mu))
            if s > 0:
                t_hi = min(t_hi, math.log(mu))
            else:
                lo = max(lo, math.log(mu))
            if ds_dmu > 0 and (slope is None or abs(s) <= slope[2]):
                slope = (ds_da, ds_dmu, abs(s))  # from the solve closest to the boundary s = 0
            t_new = math.log(max(mu - s / ds_dmu, 1.0 + 1e-12)) if ds_dmu > 0 else math.nan
            if not lo < t_new < t_hi:
                t_new = 0.5 * (lo + t_hi) if math.isfinite(t_hi) else lo + max(lo, 0.1)
            if math.isfinite(t_hi) and t_hi - max(lo, t_new) <= rtol * t_hi:
                break
            mu = math.exp(t_new)
        return t_hi, slope

    # 3) μ-search at θ; then θ moves by factors of 2 in the direction of decreasing τ_d (sign of
    #    the first-order prediction from the duals) while each move gains ≥ 0.5 %
    th = theta
    t_hi, slope = mu_search(th, mu_hi0**0.03, mu_hi0)
    tau = t_hi / -math.log(search_rate(th))
    step = 0.0
    while lambda_bar is None and slope is not None and math.isfinite(t_hi) and not out_of_time:
        lam = search_rate(th)
        ell = -math.log(lam)
        dlnmu = -(slope[0] / slope[1]) * 2.0 * lam * (1.0 - rho) / math.exp(t_hi)
        if step == 0.0:
            dtau = dlnmu / ell + t_hi * (1.0 - rho) / (lam * ell * ell)
            step = 0.5 if dtau > 0 else 2.0
        th_new = min(max(th * step, _THETA_MIN), _THETA_MAX)
        if th_new == th:
            break
        t_pred = max(t_hi + dlnmu * (th_new - th), 1e-6)
        hi = math.exp(t_hi) if th_new > th else math.inf  # a certificate stays valid for larger λ̄
        t_new, slope_new = mu_search(th_new, math.exp(t_pred), hi)
        tau_new = t_new / -math.log(search_rate(th_new))
        if not tau_new < (1.0 - 0.005) * tau:
            break
        th, t_hi, slope, tau = th_new, t_new, slope_new, tau_new

    if common_pending and budget.remaining() > 1.5 * budget.last:
        c = common_test(None, math.inf)
        if c is not None:
            solves = sv.solves
            return result(c, "common_lyapunov", None, budget.elapsed())
    solves = sv.solves
    if best is None:
        why = list(dict.fromkeys(sv.errors))
        if rejected:
            why.append(f"{rejected} solution(s) failed the a-posteriori check")
        if out_of_time:
            why.append("time limit reached")
        return fallback(f"no verified SDP certificate after {sv.solves} SDP solve(s): "
                        + ("; ".join(why) or "none found"), budget.elapsed())
    if not (best.tau < tau_b and best.mu <= mu_b):
        return fallback(f"SDP certificate (μ = {best.mu:.6g}, λ̄ = {best.lam:.8g}, τ_d = {best.tau:.6g}) "
                        f"not better than today's (μ = {mu_b:.6g}, τ_d = {tau_b:.6g})", budget.elapsed())
    reason = "time limit reached: best certificate so far" if out_of_time else None
    return result(best, "sdp", reason, budget.elapsed())
