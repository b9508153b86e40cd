"""``nonlinear_mpc``: nonlinear MPC on a (nonlinear) ROM, offset-free, with CasADi.

At each sample the policy estimates the ROM state and a constant output disturbance,
[r̂; d̂], with the nonlinear ROM as predictor and the steady-state Kalman gain of the ROM
linearized at the operating point (augmented with d: A_a = diag(A_d, I), C_a = [C_r, I]),
then solves the multiple-shooting NMPC of :mod:`aurora_flow.algorithms.nmpc` on the ROM step
for the target y_ref − d̂: stage cost (y − y_t)ᵀQ(y − y_t) + uᵀRu, hard input bounds, terminal
cost P from the DARE of the linearization (so that, unconstrained and near the operating
point, the finite horizon loses nothing against the infinite one). Q = diag(1/var y_train),
R = ρ diag(1/u_max²) (Bryson). Real-time iteration by default (one Gauss–Newton SQP step per
sample on a condensed QP, DAQP), IPOPT as the reference mode.

``output_weight: uniform`` takes Q = I/mean(var y_train) instead: every output in its own
unit, as J_track weighs the error. Bryson's rule weighs an output by how little the
experiments moved it, so an output they barely moved (a vehicle's yaw, excited to a few
hundredths of a radian) outweighs the others by orders of magnitude, and the MPC spends the
actuators' range on it — saturating two rotors to turn while the position it was asked to
reach drifts.

``disturbance: input`` estimates a constant input disturbance instead, r⁺ = F(r, u + d)
(A_a = [[A_d, B_d], [0, I]], C_a = [C_r, 0], Qd from the input spans): a plant with an
integrator in its outputs (a robot's base joint, a vehicle's position) makes a constant output
disturbance undetectable, and a wrong mass or friction *is* an input (torque) disturbance. The
NMPC then plans v = u + d̂ inside the box shifted by d̂ and applies v − d̂.

``control_period`` T_c = D·T_s (D an integer): the NMPC solves every D samples and holds its
input in between, predicting with D-sample stages — the ROM's continuous right-hand side
integrated by RK4 over T_c (substeps from its spectral radius) — while the estimator runs
every sample. For a robot sampled at kHz rates for its bending modes the optimization cannot
run at every sample. When the system declares rate outputs (``output_rates``) the horizon
previews the reference: stage k targets y_ref + k T_c ẏ_ref on the angles, the rates held.

A failed solve is an event of the policy (``nmpc_fallback``): it applies the first input of
the shifted previous plan (the solver's own fallback); without a finite one, the linearized
law. Per-step solve times and iterations are kept for the run report.

The linear-loop capability is the NMPC law *linearized* at the operating point — its
Jacobians ∂u₀/∂r̂ and ∂u₀/∂y_t taken from the solver itself by central differences (SQP
iterated to convergence) — closed with the estimator: the paper's proxy for nonlinear designs
(spectral radius of the linearized closed loop), and the loop transfer for σ_min(I + L). With
a control period above T_s the proxy applies the law at every sample (the hold is not in it).
"""

from __future__ import annotations

import time
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field

from aurora_flow.algorithms.estimation import kalman_noise, steady_state_kalman
from aurora_flow.algorithms.integrators import rk4, rk4_substeps, step_jacobians
from aurora_flow.algorithms.interconnection import closed_loop, loop_at_input
from aurora_flow.algorithms.lqr import dlqr
from aurora_flow.algorithms.metrics import solve_stats
from aurora_flow.contracts import (
    DIVERGENCE_LIMIT,
    Controller,
    ControllerPlugin,
    Dataset,
    Diverged,
    PluginParams,
    ReducedModel,
    SystemMetadata,
)
from aurora_flow.hookspecs import hookimpl


class NMPCParams(PluginParams):
    horizon: int = Field(default=20, ge=1, le=200, description="prediction horizon N (samples)")
    mode: str = Field(default="rti", pattern="^(rti|ipopt)$", description="real-time iteration or full NLP")
    sqp_iterations: int = Field(default=1, ge=1, le=50, description="Gauss–Newton steps per sample (rti)")
    rho: float = Field(default=1.0, gt=0.0, description="input weight scale (R = ρ diag(1/u_max²))")
    output_weight: Literal["training", "uniform"] = Field(default="training", description=(
        "Q: diag(1/var y_train) (Bryson on the experiments), or uniform: I/mean(var y_train), every output "
        "in its own unit as J_track weighs it"))
    process_noise: float = Field(default=0.1, gt=0.0, description="Kalman: state noise, relative to snapshot spread")
    disturbance_noise: float = Field(default=0.2, gt=0.0, description="Kalman: output-disturbance drift, relative")
    measurement_noise: float = Field(default=0.01, gt=0.0, description="Kalman: sensor noise, relative to RMS(y)")
    disturbance: Literal["output", "input"] = Field(default="output", description=(
        "the estimated constant disturbance: on the outputs (y = h(r) + d) or on the inputs (F(r, u + d))"))
    control_period: float | None = Field(default=None, gt=0.0, description=(
        "seconds between solves, a multiple of the ROM's sample time (default: that sample time)"))
    symbolic: Literal["MX", "SX"] = Field(default="MX", description=(
        "CasADi expression graph: MX keeps matrix products (dense ROM matrices), SX scalar expressions "
        "(a robot's rigid-body dynamics: several times faster there)"))


def output_disturbance_model(Ad: np.ndarray, Bd: np.ndarray, Cr: np.ndarray) -> tuple[np.ndarray, ...]:
    """(A_a, B_a, C_a) of [r; d] with a constant output disturbance d: A_a = diag(A_d, I),
    B_a = [B_d; 0], C_a = [C_r, I]."""
    n, p = Ad.shape[0], Cr.shape[0]
    Aa = np.block([[Ad, np.zeros((n, p))], [np.zeros((p, n)), np.eye(p)]])
    return Aa, np.vstack([Bd, np.zeros((p, Bd.shape[1]))]), np.hstack([Cr, np.eye(p)])


def input_disturbance_model(Ad: np.ndarray, Bd: np.ndarray, Cr: np.ndarray) -> tuple[np.ndarray, ...]:
    """(A_a, B_a, C_a) of [r; d] with a constant input disturbance d: A_a = [[A_d, B_d], [0, I]],
    B_a = [B_d; 0], C_a = [C_r, 0]."""
    n, m = Bd.shape
    Aa = np.block([[Ad, Bd], [np.zeros((m, n)), np.eye(m)]])
    return Aa, np.vstack([Bd, np.zeros((m, m))]), np.hstack([Cr, np.zeros((Cr.shape[0], m))])


def disturbance_model(kind: str, Ad: np.ndarray, Bd: np.ndarray, Cr: np.ndarray) -> tuple[np.ndarray, ...]:
    return (input_disturbance_model if kind == "input" else output_disturbance_model)(Ad, Bd, Cr)


class NMPCController(Controller):
    """The designed NMPC (picklable: the CasADi solver is built by each policy)."""

    name = "nonlinear_mpc"

    def __init__(self, rom: ReducedModel, params: NMPCParams, Q: np.ndarray, R: np.ndarray, P: np.ndarray,
                 u_bounds: tuple[np.ndarray, np.ndarray] | None, r_op: np.ndarray, M: np.ndarray,
                 lin: tuple[np.ndarray, np.ndarray, np.ndarray], targets: np.ndarray, decimation: int = 1,
                 substeps: int = 1, rates: tuple[tuple[int, int], ...] = ()) -> None:
        self.rom, self.params = rom, params
        self.Q, self.R, self.P, self.u_bounds = Q, R, P, u_bounds
        self.r_op, self.M = r_op, M
        self.Ad, self.Bd, self.Cr = lin
        self.sample_time = rom.sample_time
        self.decimation, self.substeps, self.rates = decimation, substeps, rates
        self.targets, self.y_op = targets, np.asarray(rom.output(r_op), dtype=float)
        self.input_disturbance = params.disturbance == "input"
        m, p = self.Bd.shape[1], self.Cr.shape[0]
        nd = m if self.input_disturbance else p
        self.F_u, self.G_r, self.G_y = np.zeros((m, rom.order + nd)), np.zeros((m, rom.order)), np.zeros((m, p))

    @property
    def control_period(self) -> float:
        return self.decimation * self.sample_time

    def predict(self, r: Any, u: Any) -> Any:
        """One prediction stage over the control period: the ROM's step, or RK4 of its rhs."""
        if self.decimation == 1:
            return self.rom.step(r, u)
        return rk4(self.rom.rhs, r, u, self.control_period, self.substeps)

    def solver(self, mode: str | None = None, sqp_iterations: int | None = None, sqp_tol: float = 1e-9) -> Any:
        """The CasADi NMPC on the prediction stage and the ROM's output (evaluated on symbols)."""
        from aurora_flow.algorithms.nmpc import DiscreteModel, NonlinearMPC

        p = self.params
        model = DiscreteModel(self.predict, self.rom.output, self.rom.order, self.Bd.shape[1], self.Cr.shape[0])
        return NonlinearMPC(model, p.horizon, self.Q, self.R, self.P, u_bounds=self.u_bounds,
                            mode=mode or p.mode, sqp_iterations=sqp_iterations or p.sqp_iterations, sqp_tol=sqp_tol,
                            symbolic=p.symbolic)

    def steady_target(self, y_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(r_s, u_s) of the linearization's steady state for the output target y_t (least
        squares: A r_s + B u_s = r_s, C r_s = y_t, about the operating point)."""
        n = self.rom.order
        delta = self.targets @ (np.asarray(y_t, dtype=float) - self.y_op)
        return self.r_op + delta[:n], delta[n:]

    def preview(self, y_ref: np.ndarray) -> np.ndarray:
        """Stage targets (N, p): y_ref, with each declared angle ramped by its rate reference."""
        N = self.params.horizon
        if not self.rates:
            return np.asarray(y_ref, dtype=float)
        slope = np.zeros_like(y_ref)
        for i, j in self.rates:
            slope[j] = y_ref[i]
        return y_ref[None, :] + (self.control_period * np.arange(N))[:, None] * slope[None, :]

    def linearize_law(self) -> None:
        """F_u = [∂u₀/∂r̂, ∂u₀/∂d̂] at (r_op, y_t = C_r r_op), central differences of converged solves
        (output disturbance: ∂u₀/∂d̂ = −∂u₀/∂y_t; input disturbance: −I, u = v − d̂)."""
        solver = self.solver("rti", 50, sqp_tol=1e-10)
        y_op = self.y_op
        n, p = self.rom.order, self.Cr.shape[0]

        def u0(r: np.ndarray, y: np.ndarray) -> np.ndarray:
            solver.reset()
            sol = solver.solve(r, y)
            if not sol.converged:
                raise RuntimeError(f"nonlinear_mpc: the SQP did not converge at the operating point ({sol.status}); "
                                   "the linearized loop cannot be taken")
            return sol.u0

        h = 1e-4 * max(1.0, float(np.linalg.norm(self.r_op)))
        G_r = np.column_stack([(u0(self.r_op + h * e, y_op) - u0(self.r_op - h * e, y_op)) / (2 * h) for e in np.eye(n)])
        G_y = np.column_stack([(u0(self.r_op, y_op + h * e) - u0(self.r_op, y_op - h * e)) / (2 * h) for e in np.eye(p)])
        G_d = -np.eye(self.Bd.shape[1]) if self.input_disturbance else -G_y
        self.F_u, self.G_r, self.G_y = np.hstack([G_r, G_d]), G_r, G_y

    def compensator_state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The linearized law with its estimator, y ↦ u (y_ref = 0): ξ = [r̂⁻; d̂⁻] prior,
        x̂ = (I − M C_a) ξ + M y, u = F_u x̂, ξ⁺ = A_a x̂ + B_a u."""
        Aa, Ba, Ca = disturbance_model(self.params.disturbance, self.Ad, self.Bd, self.Cr)
        I_MC = np.eye(Aa.shape[0]) - self.M @ Ca
        Acl = Aa + Ba @ self.F_u
        return Acl @ I_MC, Acl @ self.M, self.F_u @ I_MC, self.F_u @ self.M

    def closed_loop_matrix(self) -> np.ndarray:
        return closed_loop(self.Ad, self.Bd, self.Cr, self.compensator_state_space())

    def loop_state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return loop_at_input(self.Ad, self.Bd, self.Cr, self.compensator_state_space())

    def policy(self) -> NMPCPolicy:
        return NMPCPolicy(self)

    def summary(self) -> dict[str, Any]:
        p = self.params
        return {"horizon": p.horizon, "mode": p.mode, "sqp_iterations": p.sqp_iterations, "rho": p.rho,
                "order": self.rom.order, "linearized_gain_norm": float(np.linalg.norm(self.F_u, 2)),
                "control_period": self.control_period, "prediction_substeps": self.substeps,
                "reference_preview": bool(self.rates),
                "estimator": f"nonlinear ROM predictor + steady-state Kalman gain ({p.disturbance} disturbance)"}


class NMPCPolicy:
    """Runtime state: the estimate [r̂; d̂], the solver and its warm start, solve statistics."""

    def __init__(self, ctrl: NMPCController) -> None:
        self.c = ctrl
        self.solver = ctrl.solver()
        self.events: list[dict[str, Any]] = []
        self.solve_seconds: list[float] = []
        self.iterations: list[int] = []
        self.reset(np.zeros(ctrl.Cr.shape[0]))

    def reset(self, y0: np.ndarray, x0: np.ndarray | None = None) -> None:
        c = self.c
        self.r_prior = c.rom.project(x0) if x0 is not None else c.r_op.copy()
        if c.input_disturbance:
            self.d_prior = np.zeros(c.Bd.shape[1])
        else:
            self.d_prior = np.asarray(y0, dtype=float) - c.rom.output(self.r_prior)
        self.r_hat, self.d_hat = self.r_prior, self.d_prior
        self.k, self.u_hold = 0, None
        self.solver.reset()

    @property
    def state_estimate(self) -> np.ndarray:
        return self.r_hat

    def step(self, y: np.ndarray, y_ref: np.ndarray, x: np.ndarray | None = None, *, t: float = 0.0) -> np.ndarray:
        c = self.c
        n = c.rom.order
        offset = 0.0 if c.input_disturbance else self.d_prior
        innovation = np.asarray(y, dtype=float) - (c.rom.output(self.r_prior) + offset)
        correction = c.M @ innovation
        self.r_hat, self.d_hat = self.r_prior + correction[:n], self.d_prior + correction[n:]
        if not (np.all(np.abs(self.r_hat) < DIVERGENCE_LIMIT) and np.all(np.abs(self.d_hat) < DIVERGENCE_LIMIT)):
            raise Diverged(f"the {c.rom.method} estimate left ±{DIVERGENCE_LIMIT:g} (or is not finite)")
        if self.u_hold is None or self.k % c.decimation == 0:
            self.u_hold = self._solve(np.asarray(y_ref, dtype=float))
        self.k += 1
        self._predict(self.u_hold)
        return self.u_hold

    def _solve(self, y_ref: np.ndarray) -> np.ndarray:
        c = self.c
        shift = self.d_hat if c.input_disturbance else 0.0
        target = c.preview(y_ref if c.input_disturbance else y_ref - self.d_hat)
        if c.input_disturbance and c.u_bounds is not None:
            self.solver.set_input_bounds(c.u_bounds[0] + shift, c.u_bounds[1] + shift)
        r_s, u_s = c.steady_target(target if target.ndim == 1 else target[-1])
        t0 = time.perf_counter()
        sol = self.solver.solve(self.r_hat, target, u_s, r_s)
        self.solve_seconds.append(time.perf_counter() - t0)
        self.iterations.append(int(sol.iterations))
        u = sol.u0 - shift
        if not sol.converged:
            self.events.append({"kind": "nmpc_fallback", "status": str(sol.status)[:200]})
            if not np.all(np.isfinite(u)):  # the linearized law
                y_t = target if target.ndim == 1 else target[0]
                u = c.G_r @ (self.r_hat - c.r_op) + c.G_y @ (y_t - c.y_op) - shift
        if c.u_bounds is not None:
            u = np.clip(u, *c.u_bounds)
        return u

    def _predict(self, u: np.ndarray) -> None:
        c = self.c
        applied = u + self.d_hat if c.input_disturbance else u
        self.r_prior = np.asarray(c.rom.step(self.r_hat, applied), dtype=float)
        self.d_prior = self.d_hat

    def applied(self, u: np.ndarray) -> None:
        """The actuators applied ``u`` instead: predict with it."""
        self._predict(np.asarray(u, dtype=float))

    def stats(self) -> dict[str, Any]:
        """Solve time per step (median, p95, ms) and iterations, for the run report."""
        if not self.solve_seconds:
            return {}
        return {**solve_stats(self.solve_seconds, len(self.events)),
                "iterations_mean": float(np.mean(self.iterations)), "control_period": self.c.control_period}


class NonlinearMPC(ControllerPlugin):
    name: ClassVar[str] = "nonlinear_mpc"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = NMPCParams
    description: ClassVar[str] = "offset-free nonlinear MPC on the ROM (CasADi multiple shooting, RTI or IPOPT)"

    def design(self, rom: ReducedModel, data: Dataset, system: SystemMetadata, params: PluginParams) -> NMPCController:
        import scipy.linalg as sla

        assert isinstance(params, NMPCParams)
        r_op = rom.project(data.train.X[:, 0])
        m = data.train.U.shape[1]
        lin = rom.linearize(r_op, np.zeros(m))
        Ad, Bd, Cr = lin.Ad, lin.Bd, lin.Cr
        decimation, substeps = control_decimation(rom, lin, params.control_period)
        Y = data.train.Y
        var_y = np.maximum(Y.var(axis=0), 1e-12 * max(float(Y.var(axis=0).max()), 1e-300))
        Q = np.diag(1.0 / var_y) if params.output_weight == "training" else np.eye(var_y.size) / float(np.mean(var_y))
        span = (np.array([max(abs(lo), abs(hi)) for lo, hi in system.input_limits]) if system.input_limits
                else np.ones(m))
        R = params.rho * np.diag(1.0 / span**2)
        if decimation == 1:
            Ac, Bc = Ad, Bd
        else:
            Ac, Bc = step_jacobians(lambda r, u: rk4(rom.rhs, r, u, decimation * rom.sample_time, substeps),
                                    r_op, np.zeros(m))
        P = dlqr(Ac, Bc, Cr.T @ Q @ Cr + 1e-9 * np.eye(rom.order), R).P
        noise = kalman_noise(rom.project(data.train.X), Y, process=params.process_noise,
                             measurement=params.measurement_noise, disturbance=params.disturbance_noise)
        Aa, _, Ca = disturbance_model(params.disturbance, Ad, Bd, Cr)
        Qd = np.diag((params.disturbance_noise * span) ** 2) if params.disturbance == "input" else noise.Qd
        M = steady_state_kalman(Aa, Ca, sla.block_diag(noise.Qw, Qd), noise.Rv).M
        u_bounds = system.input_bounds()
        ctrl = NMPCController(rom, params, Q, R, P, u_bounds, r_op, M, (Ad, Bd, Cr), steady_state_map(Ad, Bd, Cr),
                              decimation, substeps, tuple(system.output_rates))
        ctrl.linearize_law()
        return ctrl


def steady_state_map(Ad: np.ndarray, Bd: np.ndarray, Cr: np.ndarray) -> np.ndarray:
    """T with [δr_s; u_s] = T δy: the least-squares steady state [[A − I, B], [C, 0]] [δr; u] =
    [0; δy] of the linearization (Muske & Rawlings' target calculation), (n + m) × p."""
    n, m = Bd.shape
    p = Cr.shape[0]
    K = np.block([[Ad - np.eye(n), Bd], [Cr, np.zeros((p, m))]])
    return np.linalg.pinv(K)[:, n:]


def control_decimation(rom: ReducedModel, lin: Any, control_period: float | None) -> tuple[int, int]:
    """(D, RK4 substeps over D·T_s): D = control_period / T_s (an integer, else ValueError), the
    substeps from the spectral radius of the ROM's continuous Jacobian at the operating point."""
    if control_period is None:
        return 1, 1
    ratio = control_period / rom.sample_time
    D = int(round(ratio))
    if D < 1 or abs(ratio - D) > 1e-6 * ratio:
        raise ValueError(f"control_period {control_period:g} s is not a multiple of the ROM's sample time "
                         f"{rom.sample_time:g} s")
    if D == 1:
        return 1, 1
    if not callable(getattr(rom, "rhs", None)) or lin.Ar is None or not np.size(lin.Ar):
        raise ValueError(f"control_period above the sample time needs a ROM with a continuous right-hand side "
                         f"(rhs); {rom.method!r} has none")
    rho = float(np.max(np.abs(np.linalg.eigvals(lin.Ar))))
    return D, rk4_substeps(rho, D * rom.sample_time)


@hookimpl
def aurora_controllers() -> list[ControllerPlugin]:
    return [NonlinearMPC()]
