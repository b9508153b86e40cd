"""``second_order_galerkin``: structure-preserving Lagrangian Galerkin ROM of a flexible arm.

Rule (:mod:`aurora_flow.algorithms.robots.lagrangian`): keep every rigid coordinate and the
``elastic_modes`` lowest clamped bending modes, q = q̄ + T ξ, q̇ = T ξ̇, and take the reduced
Lagrangian's equations

    Tᵀ M(q̄ + Tξ) T ξ̈ = Tᵀ[S(τ̄ + u) − D T ξ̇ − K(q̄ + Tξ) − h(q̄ + Tξ, Tξ̇)],

evaluated by Pinocchio on the lifted configuration (with ``elastic_modes = 0`` by one ABA on
the arm with its bending joints locked at the trim deflection). Why: the ROM is a mechanical
system again (symmetric positive definite M_r, the energy balance of the full model, the
rigid-body nonlinearity exact), so it keeps the large-motion dynamics a linear projection
loses, and dropping the stiff bending modes the excitation does not reach costs only their
quasi-static deflection. State r = [ξ; ξ̇] (2k), lifting x = x̄ + diag(T, T) r, projection
ξ = T⁺(q − q̄), ξ̇ = Ψ_vᵀ q̇ with Ψ_v = M̄T(TᵀM̄T)⁻¹ the kinetic-energy projection at the trim
(with it the ROM's Jacobian at the trim *is* the projected full Jacobian Ψᵀ(∂f/∂x)Φ).
Stepping (``integrator``): RK4 with the fewest substeps keeping h·ρ(∂ż/∂z at the trim) ≤ 2.5,
or Heun's second-order method (two evaluations instead of four) with h·ρ ≤ 1 (its real
stability interval is [−2, 0]): the truncated model has no stiff mode left, so at a sample
time chosen for the full model (h·ρ ≈ 0.1 here) the cheaper scheme is accurate. Linearization: ∂ż/∂z, ∂ż/∂u by central differences of the reduced rhs; A_d, B_d those
of the step.

Needs a flexible-arm model (``panda``, ``tiago``: a :class:`NonlinearSystem` with
``dynamics`` (:class:`~aurora_flow.algorithms.robots.arm.ArmDynamics`), ``bench.layout`` and
``q_bar``); ``requires = "lagrangian"``. ``elastic_modes`` has no default (how much flexibility
to keep is the modelling choice), so :mod:`aurora_flow.testing` skips its behavioural ROM checks,
whose tiny fixtures (a heat rod) have no Lagrangian structure; they run on the Panda in
``tests/plugins/test_robot_roms.py``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field

from aurora_flow.algorithms.integrators import HEUN_STABLE, heun, rk4, rk4_substeps, step_jacobians
from aurora_flow.algorithms.projection import affine_lift, affine_project
from aurora_flow.contracts import (
    Dataset,
    LinearROM,
    PluginParams,
    ROMMethodPlugin,
    System,
)
from aurora_flow.hookspecs import hookimpl


class SecondOrderGalerkinParams(PluginParams):
    elastic_modes: int = Field(ge=0, le=100, description=(
        "clamped bending modes kept beside the rigid coordinates (0: the rigid arm with the trim deflection frozen); "
        "required: how much flexibility to keep is the modelling choice"))
    integrator: Literal["rk4", "heun"] = Field(default="rk4", description=(
        "rk4 (four evaluations per substep) or heun (two; second order)"))


@dataclass(frozen=True, eq=False)
class SecondOrderGalerkinROM:
    """The Lagrangian Galerkin ROM (module docstring); a :class:`~aurora_flow.contracts.ReducedModel`."""

    method: str
    galerkin: Any  # aurora_flow.algorithms.robots.lagrangian.LagrangianGalerkin
    basis: np.ndarray
    left_basis: np.ndarray
    x_bar: np.ndarray
    C: np.ndarray
    sample_time: float
    substeps: int
    integrator: str = "rk4"
    info: Mapping[str, Any] = field(default_factory=dict)
    #: (mass, damping) scales of this ROM's model relative to the one it was reduced from
    scales: tuple[float, float] = (1.0, 1.0)
    parameter_names: ClassVar[tuple[str, ...]] = ("mass", "damping")

    @property
    def order(self) -> int:
        return int(self.basis.shape[1])

    def rhs(self, r: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.galerkin.rhs(r, u)

    def step(self, r: np.ndarray, u: np.ndarray) -> np.ndarray:
        scheme = heun if self.integrator == "heun" else rk4
        return scheme(self.galerkin.rhs, np.asarray(r, dtype=float), np.asarray(u, dtype=float), self.sample_time,
                      self.substeps)

    def output(self, r: Any) -> Any:
        from aurora_flow.algorithms.robots.symbolic import is_symbolic

        if is_symbolic(r):  # an NMPC's expression
            import casadi as ca

            return ca.DM(self.C @ self.x_bar) + ca.DM(self.C @ self.basis) @ r
        return self.C @ self.lift(r)

    @property
    def parameters(self) -> np.ndarray:
        """θ = (mass, damping) scales (:class:`~aurora_flow.contracts.LinearInParameters`)."""
        return np.array(self.scales, dtype=float)

    def parameter_regression(self, r0: np.ndarray, u0: np.ndarray, r1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Φ, y) with Φ θ = y for the step r0 → r1 under u0 (the reduced inverse dynamics,
        :meth:`~aurora_flow.algorithms.robots.lagrangian.LagrangianGalerkin.parameter_regression`),
        θ the scales relative to the model this ROM was reduced from."""
        Phi, y = self.galerkin.parameter_regression(r0, u0, r1, self.sample_time)
        return Phi / np.asarray(self.scales), y

    def with_parameters(self, theta: np.ndarray, info: Mapping[str, Any]) -> SecondOrderGalerkinROM:
        """The ROM of the model at θ = (mass, damping) scales (bases, trim and stepping kept)."""
        mass, damping = (float(t) for t in theta)
        if not (mass > 0 and damping > 0):
            raise ValueError(f"mass and damping scales must be positive, got {mass!r}, {damping!r}")
        galerkin = self.galerkin.scaled(mass / self.scales[0], damping / self.scales[1])
        return replace(self, galerkin=galerkin, scales=(mass, damping),
                       info={**self.info, **info, "scales": {"mass": mass, "damping": damping}})

    def project(self, x: np.ndarray) -> np.ndarray:
        return affine_project(self.left_basis, self.x_bar, x)

    def lift(self, r: np.ndarray) -> np.ndarray:
        return affine_lift(self.basis, self.x_bar, r)

    def rigid_body(self) -> Any:
        """The rigid robot this ROM keeps, with where its coordinates are measured
        (:class:`~aurora_flow.algorithms.robots.lagrangian.RigidBody`); ValueError when a rigid
        coordinate's angle or rate is not among the outputs."""
        from aurora_flow.algorithms.robots.lagrangian import RigidBody

        g = self.galerkin
        rigid_v, nv = np.asarray(g.rigid_v, dtype=int), g.T.shape[0]
        rows = []
        for offset in (0, nv):
            found = []
            for v in rigid_v:
                hit = np.flatnonzero((np.abs(self.C[:, offset + v] - 1.0) < 1e-12)
                                     & (np.count_nonzero(self.C, axis=1) == 1))
                if not hit.size:
                    what = "angle" if offset == 0 else "rate"
                    raise ValueError(f"rigid coordinate {int(v)}'s {what} is not a measured output; a model-based "
                                     "law on the rigid robot needs every rigid angle and rate measured")
                found.append(int(hit[0]))
            rows.append(np.array(found))
        coordinate = {int(v): i for i, v in enumerate(rigid_v)}
        if not all(int(a) in coordinate for a in g.actuated):
            raise ValueError("an actuated joint is not a rigid coordinate of this ROM")
        actuated = np.array([coordinate[int(a)] for a in g.actuated])
        return RigidBody(g.rigid_model(), g.q_bar[rigid_v], actuated, np.asarray(g.trim, dtype=float),
                         np.asarray(g.damping, dtype=float)[rigid_v], rows[0], rows[1])

    def linearize(self, r0: np.ndarray, u0: np.ndarray) -> LinearROM:
        r0, u0 = np.asarray(r0, dtype=float), np.asarray(u0, dtype=float)
        Ar, Br = self.galerkin.jacobian(r0, u0)
        Ad, Bd = step_jacobians(self.step, r0, u0)
        Cr = self.C @ self.basis
        return LinearROM(method=f"{self.method} (linearized)", basis=self.basis, left_basis=self.left_basis,
                         Ar=Ar, Br=Br, Cr=Cr, Dr=np.zeros((Cr.shape[0], u0.size)), Ad=Ad, Bd=Bd,
                         sample_time=self.sample_time, info={"operating_point": {"r": r0.tolist(), "u": u0.tolist()}})


def arm_parts(system: System) -> tuple[Any, Any, np.ndarray]:
    """(ArmDynamics, FlexibleLayout, q̄) of a flexible-arm model, or TypeError."""
    dynamics, bench, q_bar = (getattr(system, a, None) for a in ("dynamics", "bench", "q_bar"))
    layout = getattr(bench, "layout", None)
    if dynamics is None or layout is None or q_bar is None or not hasattr(dynamics, "model"):
        raise TypeError(f"second_order_galerkin needs a flexible-arm model with a Pinocchio model, rigid/elastic "
                        f"layout and trim (panda, tiago); system {system.metadata.name!r} has none")
    return dynamics, layout, np.asarray(q_bar, dtype=float)


class SecondOrderGalerkin(ROMMethodPlugin):
    name: ClassVar[str] = "second_order_galerkin"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = SecondOrderGalerkinParams
    description: ClassVar[str] = ("Lagrangian Galerkin ROM of a flexible arm: rigid coordinates + clamped bending "
                                  "modes, M_r = TᵀM(Tξ)T by Pinocchio")
    preferred_excitation: ClassVar[str] = "smooth_multisine"
    requires: ClassVar[str] = "lagrangian"

    def reduce(self, system: System, data: Dataset, params: PluginParams, sample_time: float) -> SecondOrderGalerkinROM:
        assert isinstance(params, SecondOrderGalerkinParams)
        from aurora_flow.algorithms.robots.lagrangian import (
            build_galerkin,
            kinetic_left_inverse,
        )

        dyn, layout, q_bar = arm_parts(system)
        galerkin, hz = build_galerkin(dyn.model, q_bar, layout.rigid_v, layout.elastic_v, dyn.actuated, dyn.trim,
                                      dyn.stiffness, dyn.damping, params.elastic_modes)
        T, nv = galerkin.T, dyn.nv
        k = T.shape[1]
        Phi = np.zeros((2 * nv, 2 * k))
        Phi[:nv, :k] = T
        Phi[nv:, k:] = T
        Psi = np.zeros_like(Phi)
        Psi[:nv, :k] = T @ np.linalg.inv(T.T @ T)
        Psi[nv:, k:] = kinetic_left_inverse(dyn.mass_matrix(q_bar), T)
        x_bar = np.concatenate([q_bar, np.zeros(nv)])
        Jz, _ = galerkin.jacobian(np.zeros(2 * k), np.zeros(dyn.m))
        rho = float(np.max(np.abs(np.linalg.eigvals(Jz))))
        substeps = (rk4_substeps(rho, sample_time) if params.integrator == "rk4"
                    else max(1, math.ceil(sample_time * rho / HEUN_STABLE)))
        info = {"rigid_coordinates": int(layout.rigid_v.size), "elastic_modes": int(k - layout.rigid_v.size),
                "elastic_modes_hz": hz.tolist(), "truncated_elastic_dof": int(layout.elastic_v.size - hz.size),
                "evaluation": "locked-model ABA" if galerkin.locked is not None else "lifted CRBA + RNEA",
                "integrator": params.integrator, "substeps": substeps, "jacobian_spectral_radius": rho}
        return SecondOrderGalerkinROM(self.name, galerkin, Phi, Psi, x_bar, np.asarray(system.C, dtype=float),
                                      sample_time, substeps, params.integrator, info)


@hookimpl
def aurora_rom_methods() -> list[ROMMethodPlugin]:
    return [SecondOrderGalerkin()]
