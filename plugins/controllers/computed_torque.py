"""``computed_torque``: inverse-dynamics tracking on the ROM's rigid robot (Pinocchio RNEA).

Rule: with the measured angles q and rates q̇ of the rigid coordinates and their references,

    a = q̈_ref + K_d (q̇_ref − q̇) + K_p (q_ref − q) [+ K_i z],   z⁺ = z + T_s (q_ref − q),
    τ = M(q) a + h(q, q̇) + D q̇_ref = rnea(q, q̇, a) + D q̇_ref,  u = τ_actuated − τ̄,

clipped to the actuator limits (z frozen while clipped: conditional integration). M and h are
those of the rigid robot the ROM keeps, bending locked at the trim deflection
(:meth:`~aurora_flow.algorithms.robots.lagrangian.LagrangianGalerkin.rigid_model`), so on that
model the tracking error obeys M ë + (M K_d + D) ė + M K_p e (+ M K_i ∫e) = 0. The joint
damping is compensated along the reference (D q̇_ref, a feedforward) rather than cancelled
(D q̇): cancelling it makes the law inject negative damping where D ≫ M K_d (the Panda's
wrist), which the loop's return difference shows as σ_min(I + L) ≈ 2ζ M ω / D ≈ 0.1. Gains from a
bandwidth ω = 2π f and damping ratio ζ: K_p = ω², K_d = 2ζω; with ``integral``, the triple pole
at −ω (K_p = 3ω², K_d = 3ω, K_i = ω³), which removes the steady error a wrong mass or the
unmodelled bending leaves under gravity. q̈_ref is the backward difference of q̇_ref (one sample
of lag). Why this law: it is the paper's 7-DOF expert baseline ("structure-preserving reduction
with computed torque"), and it needs the rigid-body structure a Lagrangian ROM keeps.

The verification's linear loop (the paper's proxy for nonlinear designs) is the law
differentiated at the trim (central differences of the law itself) with the integrator as the
compensator's state, closed with the ROM linearized at the trim.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from pydantic import Field

from aurora_flow.algorithms.interconnection import closed_loop, loop_at_input
from aurora_flow.contracts import Controller, ControllerPlugin, Dataset, PluginParams, ReducedModel, SystemMetadata
from aurora_flow.hookspecs import hookimpl


class ComputedTorqueParams(PluginParams):
    bandwidth_hz: float = Field(default=2.0, gt=0.0, description=(
        "error-dynamics bandwidth f (ω = 2πf); keep it well below the lowest bending mode"))
    damping_ratio: float = Field(default=1.0, gt=0.0, description="ζ of the error dynamics (without integral action)")
    integral: bool = Field(default=False, description="add integral action (triple pole at −ω)")


class ComputedTorqueController(Controller):
    """The designed law (picklable: Pinocchio's data is rebuilt by each policy)."""

    name = "computed_torque"

    def __init__(self, rom: ReducedModel, body: Any, params: ComputedTorqueParams, gains: tuple[float, float, float],
                 u_bounds: tuple[np.ndarray, np.ndarray] | None) -> None:
        self.rom, self.body, self.params = rom, body, params
        self.kp, self.kd, self.ki = gains
        self.u_bounds = u_bounds
        self.sample_time = rom.sample_time
        lin = rom.linearize(np.zeros(rom.order), np.zeros(body.trim.size))
        self.Ad, self.Bd, self.Cr = lin.Ad, lin.Bd, lin.Cr
        self.y_op = np.asarray(rom.output(np.zeros(rom.order)), dtype=float)
        self._data: Any = None

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_data": None}

    @property
    def n_integrators(self) -> int:
        return self.body.n if self.params.integral else 0

    def law(self, y: np.ndarray, y_ref: np.ndarray, z: np.ndarray, a_ref: np.ndarray) -> np.ndarray:
        """u before the limits (module docstring); z the integral of q_ref − q."""
        import pinocchio as pin

        if self._data is None:
            self._data = self.body.model.createData()
        b = self.body
        q, v = y[b.position_outputs], y[b.velocity_outputs]
        a = a_ref + self.kd * (y_ref[b.velocity_outputs] - v) + self.kp * (y_ref[b.position_outputs] - q)
        if self.params.integral:
            a = a + self.ki * z
        tau = np.asarray(pin.rnea(b.model, self._data, q, v, a)) + b.damping * y_ref[b.velocity_outputs]
        return tau[b.actuated] - b.trim

    def compensator_state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The law linearized at the trim (y = y_ref = ȳ, z = 0), y ↦ u: ξ = z, ξ⁺ = ξ − T_s S_q y,
        u = C_K ξ + D_K y, S_q the selection of the measured angles."""
        b, p, nz = self.body, self.y_op.size, self.n_integrators
        zero_a, z0 = np.zeros(b.n), np.zeros(nz)
        h = 1e-6

        def du(direction_y: np.ndarray, direction_z: np.ndarray) -> np.ndarray:
            plus = self.law(self.y_op + h * direction_y, self.y_op, z0 + h * direction_z, zero_a)
            minus = self.law(self.y_op - h * direction_y, self.y_op, z0 - h * direction_z, zero_a)
            return (plus - minus) / (2 * h)

        DK = np.column_stack([du(e, np.zeros(nz)) for e in np.eye(p)])
        CK = np.column_stack([du(np.zeros(p), e) for e in np.eye(nz)]) if nz else np.zeros((DK.shape[0], 0))
        AK = np.eye(nz)
        BK = np.zeros((nz, p))
        if nz:
            BK[np.arange(nz), b.position_outputs] = -self.sample_time
        return AK, BK, CK, DK

    def closed_loop_matrix(self) -> np.ndarray:
        return closed_loop(self.Ad, self.Bd, self.Cr, self.compensator_state_space())

    def loop_state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return loop_at_input(self.Ad, self.Bd, self.Cr, self.compensator_state_space())

    def policy(self) -> ComputedTorquePolicy:
        return ComputedTorquePolicy(self)

    def summary(self) -> dict[str, Any]:
        p = self.params
        return {"bandwidth_hz": p.bandwidth_hz, "damping_ratio": p.damping_ratio, "integral": p.integral,
                "gains": {"kp": self.kp, "kd": self.kd, "ki": self.ki}, "rigid_coordinates": self.body.n,
                "model": "rigid robot of the ROM (bending locked at the trim deflection), Pinocchio RNEA"}


class ComputedTorquePolicy:
    """Runtime state: the error integral and the previous rate reference (for q̈_ref).

    The integral is not named ``z``, so a supervisor's hand-over does not carry it to a new
    design (it carries an internal model's ``z``): it has integrated the error this design's
    model leaves (a wrong mass under gravity), and a redesigned model, e.g. at an RLS estimate
    of the mass, leaves a different one. Carried over, it adds the old correction to a model
    that no longer needs it."""

    def __init__(self, ctrl: ComputedTorqueController) -> None:
        self.c = ctrl
        self.reset(ctrl.y_op)

    def reset(self, y0: np.ndarray, x0: np.ndarray | None = None) -> None:
        self.error_integral = np.zeros(self.c.n_integrators)
        self.v_ref_prev: np.ndarray | None = None
        self.y = np.asarray(y0, dtype=float)

    @property
    def state_estimate(self) -> np.ndarray:
        """The ROM coordinates the measurement fixes: the rigid angles and rates about the trim."""
        b = self.c.body
        return np.concatenate([self.y[b.position_outputs] - b.q_bar, self.y[b.velocity_outputs]])

    def step(self, y: np.ndarray, y_ref: np.ndarray, x: np.ndarray | None = None, *, t: float = 0.0) -> np.ndarray:
        c, b = self.c, self.c.body
        self.y = y = np.asarray(y, dtype=float)
        y_ref = np.asarray(y_ref, dtype=float)
        v_ref = y_ref[b.velocity_outputs]
        a_ref = np.zeros(b.n) if self.v_ref_prev is None else (v_ref - self.v_ref_prev) / c.sample_time
        self.v_ref_prev = v_ref
        u = c.law(y, y_ref, self.error_integral, a_ref)
        clipped = u if c.u_bounds is None else np.clip(u, *c.u_bounds)
        if c.params.integral and np.array_equal(clipped, u):
            self.error_integral = self.error_integral + c.sample_time * (y_ref[b.position_outputs]
                                                                         - y[b.position_outputs])
        return clipped


class ComputedTorque(ControllerPlugin):
    name: ClassVar[str] = "computed_torque"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = ComputedTorqueParams
    description: ClassVar[str] = "computed torque (inverse dynamics, Pinocchio RNEA) on the ROM's rigid robot"
    requires: ClassVar[str] = "lagrangian"

    def design(self, rom: ReducedModel, data: Dataset, system: SystemMetadata, params: PluginParams) -> ComputedTorqueController:
        assert isinstance(params, ComputedTorqueParams)
        rigid_body = getattr(rom, "rigid_body", None)
        if rigid_body is None:
            raise TypeError(f"computed_torque needs a ROM that keeps a rigid-body model (rigid_body(): "
                            f"second_order_galerkin); {rom.method!r} has none")
        body = rigid_body()
        unactuated = np.setdiff1d(np.arange(body.n), body.actuated)
        if unactuated.size:
            raise ValueError(f"computed_torque needs every rigid coordinate actuated; coordinates "
                             f"{unactuated.tolist()} are not (an underactuated base needs another law)")
        omega = 2.0 * np.pi * params.bandwidth_hz
        gains = ((3 * omega**2, 3 * omega, omega**3) if params.integral
                 else (omega**2, 2 * params.damping_ratio * omega, 0.0))
        u_bounds = system.input_bounds()
        return ComputedTorqueController(rom, body, params, gains, u_bounds)


@hookimpl
def aurora_controllers() -> list[ControllerPlugin]:
    return [ComputedTorque()]
