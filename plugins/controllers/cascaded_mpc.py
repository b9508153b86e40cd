"""``cascaded_mpc``: a joint-level inner loop at the plant rate under a linear MPC planner at a
slower outer rate, both on the ROM linearized at the operating point (the paper's mobile-
manipulator expert, "nonlinear POD with cascaded MPC").

**Inner loop** (every sample T_s): a joint-space PD on the measured position/rate pairs
(``SystemMetadata.output_rates``: output i is the rate of output j), decoupled by the ROM's
instantaneous input-to-acceleration map G = C_v B_d / T_s (the inverse inertia M⁻¹ seen at the
joints, for a mechanical ROM):

    u = F (ω² (q_c − q) − 2ζω q̇),   F = G⁺,   ω = 2π·``inner_bandwidth_hz``,

in deviations from the operating point, clipped to the actuator limits. It is the joint
servo of an industrial arm: it holds the joints at the planner's command q_c, rejects what
happens between two plans, and damps.

**Outer planner** (every D samples, T_o = D·T_s = ``outer_period``): the ROM closed with the inner
loop, r⁺ = A_cl r + B_cl q_c (A_cl = A_d − B_d F (ω² C_q + 2ζω C_v), B_cl = ω² B_d F), in the
coordinates z = Zᵀ r of its quotient by the frozen modes (continuous rates below
``frozen_rate``: :func:`~aurora_flow.algorithms.lqr.without_frozen_modes`; a free base's
position, an integrator the joints barely see through a POD basis, would otherwise make every
Riccati equation singular), lifted to T_o with q_c held (A_o = A_zᴰ, B_o = Σ_{k<D} A_zᵏ B_z),
plans q_c with the condensed QP of :class:`~aurora_flow.algorithms.mpc.LinearMPC` over
``horizon`` outer steps: outputs weighted as ``lqr``'s ``state_weight: output``
(C_rᵀ diag(1/Var y) C_r plus a floor of the snapshot-variance weight), commands by
ρ diag(1/Var q), terminal cost and fallback gain from the DARE of (A_o, B_o), the command box
``command_limit`` hard. The base of a mobile manipulator has no drive here (``tiago``): it is not
planned but predicted, since the ROM carries its reaction to the arm.

**Offset-free tracking** (Pannocchia & Rawlings, AIChE J. 49 (2003)): a constant disturbance d
on the joint accelerations, z⁺ = A_z z + B_z q_c + Zᵀ B_d F d (a wrong mass or trim is a torque
error at the joints; a force on the unmeasured torso would not be detectable), estimated with
z by a steady-state Kalman filter on the lifted model at every planner sample (noise sized from
the training data as for ``lqr``, per sample, times D; d's random walk ``disturbance_noise`` ×
the RMS joint acceleration G u of the training inputs). Equilibrium targets meet the joint
positions exactly, z_eq = N_x y + S_z d̂, q_c,eq = N_u y + S_q d̂
(:func:`~aurora_flow.algorithms.lqr.equilibrium_targets` weighted on the positions; at rest a
target that is no equilibrium would make the finite-horizon plan differ from the LQR law its
verification describes).

**Preview**: the reference is extrapolated over the horizon along its own rate outputs,
ρ_i = y_ref + i T_o ẏ_ref on the positions (a robot's rate references are the derivatives of its
angle references); the state target of step i is z_eq(ρ_i) moved to the nearest state that
also meets ρ_i's rates in diag(1/Var y), and each move block's command target leads by the
joint PD's ramp lag, q_c = q_c,eq(ρ_j) + (2ζ/ω) q̇_ref (per-step targets of
:meth:`~aurora_flow.algorithms.mpc.LinearMPC.solve`): without it the planner chases the current
reference and lags a moving one by its own time constant.

**Verification** (the paper's proxy for a nonlinear design, exact for the sampled cascade): the
loop is time-invariant over T_o — the filter and the planner act at its samples, the joint PD
every T_s in between — so its matrices are over T_o (``loop_period`` = D samples):
``closed_loop_matrix`` is the planner's unconstrained law q_c = q_c,eq − K_o (ẑ − z_eq), K_o
from the DARE of the lifted model, on the whole lifted ROM, A_clᴰ − B_o K_o Zᵀ (frozen modes
included, so its radius is theirs when they are slowest); ``loop_state_space`` adds the filter,
broken at q_c (the input of the plant the planner acts on); ``compensator_state_space`` maps the
planner-rate y to q_c, and :meth:`inner_loop` is the PD the full-order check closes around the
full model before lifting it. A proxy at T_s (a law applied every sample) is not used: it
misdescribes a loop whose command is held for T_o, in either direction (docs/notes.md,
"Cascaded MPC on TIAGo").

Why a cascade: the QP runs at T_o, not at the 5 kHz the flexible arm is integrated at, so the
planner handles the command box and a long horizon (0.3 s at the default 30 × 10 ms) that an
MPC at T_s could not (N = 1500); the inner PD needs no solver and no model beyond G.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from pydantic import Field

from aurora_flow.algorithms.discretization import held_over
from aurora_flow.algorithms.estimation import kalman_noise, steady_state_kalman
from aurora_flow.algorithms.lqr import (
    dlqr,
    equilibrium_targets,
    state_weight_from_snapshots,
    without_frozen_modes,
)
from aurora_flow.algorithms.margins import filter_loop_state_space
from aurora_flow.algorithms.metrics import solve_stats
from aurora_flow.algorithms.mpc import LinearMPC, SharedSolver
from aurora_flow.contracts import (
    Controller,
    ControllerPlugin,
    Dataset,
    PluginParams,
    ReducedModel,
    SystemMetadata,
)
from aurora_flow.hookspecs import hookimpl

#: default planner period [s] before rounding to a multiple of the sample time
DEFAULT_OUTER_PERIOD = 0.01


class CascadedMPCParams(PluginParams):
    inner_bandwidth_hz: float = Field(default=2.0, gt=0.0, description=(
        "bandwidth f of the joint PD (ω = 2πf); keep it well below the lowest bending mode"))
    inner_damping_ratio: float = Field(default=1.0, gt=0.0, description="ζ of the joint PD")
    outer_period: float | None = Field(default=None, gt=0.0, description=(
        "planner period T_o, a multiple of the sample time; default the multiple nearest 10 ms"))
    horizon: int = Field(default=30, ge=1, description="prediction horizon in planner steps")
    control_horizon: int | None = Field(default=None, ge=1, description="Nc ≤ horizon; default ⌈horizon/3⌉")
    rho: float = Field(default=1.0, gt=0.0, description="command weight R = ρ diag(1/Var q)")
    state_weight_floor: float = Field(default=1e-3, ge=0.0, description=(
        "multiple of the snapshot-variance weight added to the output weight (detectability)"))
    command_limit: float | None = Field(default=None, gt=0.0, description=(
        "hard bound |q_c − q̄| on the joint commands (units of the position outputs)"))
    frozen_rate: float = Field(default=1e-3, gt=0.0, description=(
        "modes whose continuous rate is below this (1/s) are left out of the planner's model"))
    process_noise: float = Field(default=0.1, gt=0.0)
    measurement_noise: float = Field(default=0.1, gt=0.0)
    disturbance_noise: float = Field(default=0.1, gt=0.0, description=(
        "std of d's random walk per sample, × the RMS joint acceleration of the training inputs"))


def joint_pairs(system: SystemMetadata) -> tuple[np.ndarray, np.ndarray]:
    """(position outputs, rate outputs) of the pairs ``output_rates`` declares (i the rate of j)."""
    if not system.output_rates:
        raise ValueError(f"cascaded_mpc needs joint position/rate output pairs; system {system.name!r} declares "
                         "none (SystemMetadata.output_rates)")
    rates, positions = (np.array(side, dtype=int) for side in zip(*system.output_rates))
    return positions, rates


def output_variances(Y: np.ndarray, scale: float) -> np.ndarray | None:
    """Var(y_i) of the training outputs (K×p) as deviations, floored at 1e-12 of the largest;
    None when no output moved beyond rounding (spread ≤ 1e-12·``scale``, the outputs' size): a
    design from the trim alone, whose weights are then in the outputs' own units."""
    var = Y.var(axis=0)
    top = float(var.max()) if var.size else 0.0
    return None if top <= (1e-12 * max(scale, 1.0)) ** 2 else np.maximum(var, 1e-12 * top)


def outer_decimation(outer_period: float | None, Ts: float) -> int:
    """D = T_o / T_s: an integer (ValueError otherwise); by default the one nearest 10 ms."""
    if outer_period is None:
        return max(1, round(DEFAULT_OUTER_PERIOD / Ts))
    ratio = outer_period / Ts
    if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * ratio:
        raise ValueError(f"outer_period {outer_period:g} s is not a multiple of the ROM's sample time {Ts:g} s")
    return round(ratio)


@dataclass(frozen=True)
class PlannerModel:
    """The planner's model in the quotient coordinates z = Zᵀ r with the disturbance d:
    s = [z; d], s⁺ = A_lifted s + B_lifted q_c over T_o, y = C s, and the equilibrium targets
    z_eq = T_z y_ref + S_z d̂, q_c,eq = T_q y_ref + S_q d̂ (module docstring)."""

    Z: np.ndarray
    C: np.ndarray
    A_lifted: np.ndarray
    B_lifted: np.ndarray
    T_z: np.ndarray
    S_z: np.ndarray
    T_q: np.ndarray
    S_q: np.ndarray

    @property
    def order(self) -> int:
        return int(self.Z.shape[1])


def planner_model(A_cl: np.ndarray, B_cl: np.ndarray, B_dist: np.ndarray, Cr: np.ndarray, Z: np.ndarray, D: int,
                  positions: np.ndarray) -> PlannerModel:
    """:class:`PlannerModel` of the inner-closed ROM (A_cl, B_cl, C_r) with the disturbance
    entering through ``B_dist``, in the coordinates Z, lifted over D samples."""
    A_z, B_z, Bd_z, C_z = Z.T @ A_cl @ Z, Z.T @ B_cl, Z.T @ B_dist, Cr @ Z
    k, n_q, n_d, p = A_z.shape[0], B_z.shape[1], Bd_z.shape[1], Cr.shape[0]
    weight = np.zeros(p)
    weight[positions] = 1.0
    Nx, Nu = equilibrium_targets(A_z, B_z, C_z, weight)
    X, X_d = np.linalg.solve(np.eye(k) - A_z, B_z), np.linalg.solve(np.eye(k) - A_z, Bd_z)
    S_q = -Nu @ C_z @ X_d
    A_o, B_both = held_over(A_z, np.hstack([B_z, Bd_z]), D)
    hold = np.block([[np.zeros((n_d, k)), np.eye(n_d)]])
    return PlannerModel(
        Z=Z, C=np.hstack([C_z, np.zeros((p, n_d))]), A_lifted=np.vstack([np.hstack([A_o, B_both[:, n_q:]]), hold]),
        B_lifted=np.vstack([B_both[:, :n_q], np.zeros((n_d, n_q))]), T_z=Nx, S_z=X @ S_q + X_d, T_q=Nu, S_q=S_q)


class CascadedMPCController(SharedSolver, Controller):
    """The designed cascade (picklable); :meth:`policy` gives the runtime state, each with the
    planner's QP (:class:`SharedSolver`)."""

    name = "cascaded_mpc"

    def __init__(self, *, sample_time: float, decimation: int, y_op: np.ndarray, positions: np.ndarray,
                 rates: np.ndarray, F_ref: np.ndarray, F_y: np.ndarray, Cr: np.ndarray, A_cl: np.ndarray,
                 B_cl: np.ndarray, model: PlannerModel, output_fit: np.ndarray,
                 Q: np.ndarray, R: np.ndarray, M: np.ndarray,
                 u_limits: tuple[np.ndarray, np.ndarray] | None, params: CascadedMPCParams) -> None:
        self.sample_time, self.decimation = sample_time, decimation
        self.positions, self.rates, self.output_fit = positions, rates, output_fit
        self.y_op, self.F_ref, self.F_y = y_op, F_ref, F_y
        self.Cr = Cr
        self.A_cl, self.B_cl, self.model = A_cl, B_cl, model
        self.Q, self.R, self.M = Q, R, M
        self.u_limits, self.command_limit = u_limits, params.command_limit
        self.params = params
        self.Nc = params.control_horizon or -(-params.horizon // 3)
        k = model.order
        planner = dlqr(model.A_lifted[:k, :k], model.B_lifted[:k], Q, R)
        self.K_outer, self.P_outer = planner.K, planner.P

    def make_solver(self) -> LinearMPC:
        """The planner's QP on the lifted model with the constant disturbance (weight zero on it)."""
        from scipy.linalg import block_diag

        g = self.model
        n_d, n_q = g.A_lifted.shape[0] - g.order, g.B_lifted.shape[1]
        box = None if self.command_limit is None else np.full(n_q, self.command_limit)
        return LinearMPC(
            g.A_lifted, g.B_lifted, block_diag(self.Q, np.zeros((n_d, n_d))), self.R, Np=self.params.horizon,
            Nc=self.Nc, u_min=None if box is None else -box, u_max=box,
            P_terminal=block_diag(self.P_outer, np.zeros((n_d, n_d))),
            K_fallback=np.hstack([self.K_outer, np.zeros((n_q, n_d))]),
        )

    def policy(self) -> CascadedMPCPolicy:
        return CascadedMPCPolicy(self)

    def targets(self, y_ref: np.ndarray, d_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Previewed targets in deviations (module docstring, Preview): the planner's state
        targets [z_ss,i; d̂] (Np, k + n_q) of steps 1..Np and command targets (Nc, n_q) of its
        move blocks, for the reference y_ref now and the estimate d̂."""
        g, p = self.model, self.params
        T_o = self.decimation * self.sample_time
        ramp = np.zeros_like(y_ref)
        ramp[self.positions] = y_ref[self.rates]
        rho = y_ref[None, :] + (T_o * np.arange(1, p.horizon + 1))[:, None] * ramp[None, :]
        z_eq = rho @ g.T_z.T + g.S_z @ d_hat
        z_ss = z_eq + (rho - z_eq @ g.C[:, :g.order].T) @ self.output_fit.T
        lead = 2.0 * p.inner_damping_ratio / (2.0 * math.pi * p.inner_bandwidth_hz) * y_ref[self.rates]
        rho_u = y_ref[None, :] + (T_o * np.arange(self.Nc))[:, None] * ramp[None, :]
        q_ss = rho_u @ g.T_q.T + g.S_q @ d_hat + lead
        return np.hstack([z_ss, np.tile(d_hat, (p.horizon, 1))]), q_ss

    @property
    def loop_period(self) -> int:
        """The loop matrices below are over D samples (the planner's period T_o)."""
        return self.decimation

    def inner_loop(self) -> tuple[np.ndarray, np.ndarray]:
        """(F_ref, F_y) of the joint PD u = F_ref q_c − F_y y that runs every sample: what the
        verification closes around a plant before lifting it over T_o."""
        return self.F_ref, self.F_y

    def proxy_gain(self) -> np.ndarray:
        """K_a with q_c = −K_a ŝ: the law q_c,eq − K_o (ẑ − z_eq) for y_ref = 0."""
        g = self.model
        return np.hstack([self.K_outer, -(g.S_q + self.K_outer @ g.S_z)])

    def lifted_rom(self) -> tuple[np.ndarray, np.ndarray]:
        """(A_clᴰ, Σ_{j<D} A_clʲ B_cl): the whole inner-closed ROM over T_o with q_c held."""
        return held_over(self.A_cl, self.B_cl, self.decimation)

    def closed_loop_matrix(self) -> np.ndarray:
        """A_clᴰ − B_o K_o Zᵀ over T_o on the whole ROM (module docstring, Verification)."""
        A_o, B_o = self.lifted_rom()
        return A_o - B_o @ self.K_outer @ self.model.Z.T

    def compensator_state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A_K, B_K, C_K, D_K) from y (at the planner's samples) to q_c for y_ref = 0, state the
        filter's prior ξ: ŝ = (I − M C_a) ξ + M y, q_c = −K_a ŝ, ξ⁺ = (A_a − B_a K_a) ŝ over T_o."""
        g, K = self.model, self.proxy_gain()
        I_MC = np.eye(g.A_lifted.shape[0]) - self.M @ g.C
        Acl_e = g.A_lifted - g.B_lifted @ K
        return Acl_e @ I_MC, Acl_e @ self.M, -K @ I_MC, -K @ self.M

    def loop_state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The lifted inner-closed ROM in series with the compensator, broken at the planner's
        command q_c (the input of the plant the planner acts on), over T_o."""
        A_o, B_o = self.lifted_rom()
        g = self.model
        return filter_loop_state_space(A_o, B_o, self.Cr, self.proxy_gain(), self.M, A_est=g.A_lifted,
                                       B_est=g.B_lifted, C_est=g.C)

    def summary(self) -> dict[str, Any]:
        p = self.params
        return {
            "inner_bandwidth_hz": p.inner_bandwidth_hz, "inner_damping_ratio": p.inner_damping_ratio,
            "outer_period": self.decimation * self.sample_time, "horizon": p.horizon, "control_horizon": self.Nc,
            "horizon_seconds": p.horizon * self.decimation * self.sample_time, "rho": p.rho,
            "command_limit": self.command_limit, "order": int(self.A_cl.shape[0]),
            "planner_order": self.model.order, "frozen_modes": int(self.A_cl.shape[0] - self.model.order),
            "joint_pairs": int(self.F_ref.shape[1]),
            "inner_loop_spectral_radius": float(max(abs(np.linalg.eigvals(self.A_cl)))),
            "planner_gain_norm": float(np.linalg.norm(self.K_outer, 2)),
        }


class CascadedMPCPolicy:
    """Runtime state: the filter's prior (for the next planner sample), the held command q_c, the
    planner's QP and its timings."""

    def __init__(self, design: CascadedMPCController) -> None:
        self.d = design
        self.mpc = design.solver()
        self.solve_seconds: list[float] = []
        self.reset(np.zeros(design.Cr.shape[0]))

    @property
    def events(self) -> list[dict]:
        return self.mpc.events

    def reset(self, y0: np.ndarray, x0: np.ndarray | None = None) -> None:
        self.prior = np.zeros(self.d.model.A_lifted.shape[0])
        self.s_hat = self.prior.copy()
        self.q_c = np.zeros(self.d.B_cl.shape[1])
        self.u_command = np.zeros(self.d.F_ref.shape[0])
        self.k = 0

    @property
    def state_estimate(self) -> np.ndarray:
        """r̂ = Z ẑ (the frozen modes' part is not estimated)."""
        g = self.d.model
        return g.Z @ self.s_hat[: g.order]

    def step(self, y: np.ndarray, y_ref: np.ndarray, x: np.ndarray | None = None, *, t: float = 0.0) -> np.ndarray:
        d, g = self.d, self.d.model
        dy = np.asarray(y, dtype=float) - d.y_op
        if self.k % d.decimation == 0:
            self.s_hat = self.prior + d.M @ (dy - g.C @ self.prior)
            s_ss, q_ss = d.targets(np.asarray(y_ref, dtype=float) - d.y_op, self.s_hat[g.order:])
            self.q_c = self.mpc.solve(self.s_hat, s_ss, q_ss)
            self.u_command = d.F_ref @ self.q_c  # held until the next plan
            self.solve_seconds.append(self.mpc.last_solve_seconds)
            self.prior = g.A_lifted @ self.s_hat + g.B_lifted @ self.q_c
        self.k += 1
        u = self.u_command - d.F_y @ dy
        if d.u_limits is not None:
            u = np.minimum(np.maximum(u, d.u_limits[0]), d.u_limits[1])
        return u

    def stats(self) -> dict[str, Any]:
        """The planner's solve time (median, p95, ms) and fallbacks, for the run report."""
        return solve_stats(self.solve_seconds, len(self.events))


class CascadedMPC(ControllerPlugin):
    name: ClassVar[str] = "cascaded_mpc"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = CascadedMPCParams
    description: ClassVar[str] = "joint PD at the plant rate under a linear MPC planner at a slower rate, on the " \
                                 "ROM linearized at the operating point"
    requires: ClassVar[str] = "lagrangian"  # a mechanical fixture: joint position/rate output pairs

    def design(self, rom: ReducedModel, data: Dataset, system: SystemMetadata, params: PluginParams) -> Controller:
        from scipy.linalg import block_diag

        assert isinstance(params, CascadedMPCParams)
        positions, rates = joint_pairs(system)
        Ts = rom.sample_time
        D = outer_decimation(params.outer_period, Ts)
        x_op = np.asarray(data.train.X[:, 0], dtype=float)
        r_op = np.asarray(rom.project(x_op), dtype=float)
        m = data.train.U.shape[1]
        lin = rom.linearize(r_op, np.zeros(m))
        y_op = np.asarray(rom.output(r_op), dtype=float)
        Ad, Bd, Cr = lin.Ad, lin.Bd, lin.Cr
        p = Cr.shape[0]

        omega = 2.0 * math.pi * params.inner_bandwidth_hz
        G = Cr[rates] @ Bd / Ts  # joint accelerations per unit input
        F = np.linalg.pinv(G)
        S_q, S_v = np.eye(p)[positions], np.eye(p)[rates]
        F_ref = omega**2 * F
        F_y = F @ (omega**2 * S_q + 2.0 * params.inner_damping_ratio * omega * S_v)
        A_cl, B_cl = Ad - Bd @ F_y @ Cr, Bd @ F_ref
        Z = without_frozen_modes(A_cl, Ts, params.frozen_rate)
        model = planner_model(A_cl, B_cl, Bd @ F, Cr, Z, D, positions)

        Y = data.train.Y - y_op
        var_y = output_variances(Y, float(np.abs(data.train.Y).max()))
        still = var_y is None
        var_y = np.ones(p) if still else var_y
        basis = getattr(lin, "basis", None)
        Q_r = Cr.T @ Cr if still or basis is None else state_weight_from_snapshots(data.train.X, basis)
        Q_r = Cr.T @ np.diag(1.0 / var_y) @ Cr + params.state_weight_floor * Q_r
        Q = Z.T @ (0.5 * (Q_r + Q_r.T)) @ Z
        R = params.rho * np.diag(1.0 / var_y[positions])
        n_q = positions.size
        if still:
            Qw, Rv = params.process_noise**2 * np.eye(model.order), params.measurement_noise**2 * np.eye(p)
            Qd = params.disturbance_noise**2 * np.eye(n_q)
        else:
            coords = Z.T @ (np.asarray(rom.project(data.train.X), dtype=float) - r_op[:, None])
            noise = kalman_noise(coords, Y, process=params.process_noise, measurement=params.measurement_noise)
            Qw, Rv = noise.Qw, noise.Rv
            rms_a = np.sqrt(np.mean((np.asarray(data.train.U, dtype=float) @ G.T) ** 2, axis=0))
            Qd = np.diag(np.maximum((params.disturbance_noise * rms_a) ** 2, 1e-300))
        # the random walks' variances over the T_o between two planner samples
        M = steady_state_kalman(model.A_lifted, model.C, D * block_diag(Qw, Qd), Rv).M
        w = np.sqrt(1.0 / var_y)
        output_fit = np.linalg.pinv(w[:, None] * (Cr @ Z)) * w[None, :]  # z ↦ nearest C_z z in diag(1/Var y)
        return CascadedMPCController(
            sample_time=Ts, decimation=D, y_op=y_op, positions=positions, rates=rates, output_fit=output_fit,
            F_ref=F_ref, F_y=F_y, Cr=Cr, A_cl=A_cl,
            B_cl=B_cl, model=model, Q=Q, R=R, M=M, u_limits=system.input_bounds(), params=params)


@hookimpl
def aurora_controllers() -> list[ControllerPlugin]:
    return [CascadedMPC()]
