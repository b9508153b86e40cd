"""``quadrotor``: a quadrotor carrying a payload on an elastic cord, N = 12 + 6·46 = 288.

Rigid body written by hand (:mod:`aurora_flow.algorithms.robots.quadrotor`): position,
rotation-vector attitude (valid short of a full turn about one axis, so flips are fine),
world velocity, body rates. Airframe: example-robot-data's ``iris.urdf`` (3DR Iris) — base,
IMU and rotor links composed into one rigid body of 1.535 kg — and the rotor constants of
that airframe's published PX4 SITL motor models (iris.sdf: motorConstant k_F = 5.84e-6
N/(rad/s)², momentConstant 0.06 m so k_M = 3.504e-7 N·m/(rad/s)², maxRotVelocity 1100 rad/s),
which the URDF does not carry. **Reading** of the paper's N = 288: 46 point masses of a
cord-suspended payload (45 cord lumps + the payload, 3 position + 3 velocity states each)
joined by axial spring-dampers; the cord (1 m, 20 g, EA = 500 N: an elastic cord stretching
0.4 % under the payload, axial damping ηA = 0.1 N·s) and the 0.2 kg payload are **chosen**
values, hung 0.055 m below the mass centre (the bottom of the 0.11 m body).

Inputs (m = 4): squared rotor speeds normalized by Ω_max², minus the hover trim ū(θ) of the
model's own parameters (u = 0 hovers at every θ; the motor range is −ū ≤ u ≤ 1 − ū): what an
experiment on the model at θ starts from. A scenario drives a perturbed vehicle through the
nominal interface (rotor command ū(θ₀) + u: a heavier payload or weaker rotors need more command
from the controller), i.e. the model at θ receives u − ``trim_shift()``. Outputs
(p = 6): position and rotation vector. Parameters: ``rotor_thrust`` (k_F), ``rotor_drag``
(k_M), ``payload_mass``. ``equilibrium(0)`` is hover at the origin with the cord hanging
straight; other constant inputs have no equilibrium (they accelerate or spin the vehicle).
The cord's axial modes are stiff (|λ| up to ≈3.6e4 s⁻¹, RK4 needs steps below 0.078 ms):
the default stepper is SDIRK2 with simplified Newton on the sparse analytical Jacobian
(:mod:`aurora_flow.algorithms.robots.integrators`); ROS2 is cheaper near hover but blows up
when the cord goes slack and snaps taut in a flip.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np
from pydantic import Field

from aurora_flow.contracts import (NonlinearSystem, PhysicalParameter, PluginParams, SystemMetadata,
                                   SystemOutline, SystemPlugin)
from aurora_flow.hookspecs import hookimpl

#: PX4 SITL iris.sdf motor model constants (the airframe of example-robot-data's iris.urdf)
IRIS_MOTOR_CONSTANT = 5.84e-6  # N/(rad/s)²
IRIS_MOMENT_CONSTANT = 0.06  # m
IRIS_MAX_ROT_VELOCITY = 1100.0  # rad/s
PARAMETERS = ("rotor_thrust", "rotor_drag", "payload_mass")


class QuadrotorParams(PluginParams):
    sample_time: float = Field(default=0.005, gt=0.0, description="seconds")
    nodes: int = Field(default=46, ge=1, le=500, description="cord point masses K (the last is the payload); N = 12 + 6K")
    cable_length: float = Field(default=1.0, gt=0.0, description="unstretched cord length L [m]")
    cable_mass: float = Field(default=0.02, gt=0.0, description="cord mass [kg], lumped on nodes 1..K−1")
    payload_mass: float = Field(default=0.2, gt=0.0, description="payload mass [kg] (node K)")
    axial_stiffness: float = Field(default=500.0, gt=0.0, description="cord EA [N]")
    axial_damping: float = Field(default=0.1, ge=0.0, description="cord axial damping ηA [N·s]")
    attachment_depth: float = Field(default=0.055, ge=0.0, description="cord attachment below the base origin [m]")
    integrator: str = Field(default="auto", pattern="^(auto|rk4|sdirk2|ros2)$",
                            description="auto: SDIRK2 (the cord is stiff); rk4 needs steps below 0.078 ms")
    substeps: int = Field(default=1, ge=1, le=10000, description="integration steps per sample")


@dataclass(frozen=True, eq=False)
class QuadrotorSystem(NonlinearSystem):
    """ẋ = f(x, u; θ) of the quadrotor and its cord (module docstring)."""

    model: Any  # aurora_flow.algorithms.robots.quadrotor.QuadrotorCable
    nominal: Any  # the same at nominal θ
    metadata: SystemMetadata
    C: np.ndarray  # type: ignore[assignment]
    method: str = "auto"
    substeps: int = 1
    parameters: tuple[PhysicalParameter, ...] = ()
    scales: tuple[tuple[str, float], ...] = ()

    @property
    def n(self) -> int:
        return self.model.n

    @property
    def m(self) -> int:
        return 4

    def rhs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.model.rhs(x, u)

    def jacobian(self, x: np.ndarray, u: np.ndarray) -> Any:
        return self.model.jacobian(x, u)

    def input_jacobian(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.model.input_jacobian(x, u)

    def trim_shift(self) -> np.ndarray:
        """ū(θ) − ū(θ₀): the rotor command, in the nominal input coordinates, that hovers this
        model (0 at θ₀). A scenario's perturbed plant receives u − trim_shift() (module docstring)."""
        return np.asarray(self.model.trim - self.nominal.trim, dtype=float)

    def equilibrium(self, u: np.ndarray) -> np.ndarray:
        """Hover (u = 0); any other constant input has no equilibrium (``ValueError``)."""
        u = np.asarray(u, dtype=float)
        if u.shape != (4,):
            raise ValueError(f"input must have shape (4,), got {u.shape}")
        if np.any(np.abs(u) > 1e-12):
            raise ValueError("a quadrotor is in equilibrium only at the hover trim u = 0: any other constant "
                             "rotor command changes thrust or torque and accelerates the vehicle")
        return self.model.hover()

    def stepper(self, sample_time: float, method: str = "auto") -> Any:
        from aurora_flow.algorithms.robots.integrators import make_stepper

        choice = self.method if method in ("auto", "zoh") else method
        scheme = "sdirk2" if choice == "auto" else choice
        return make_stepper(scheme, self.rhs, self.jacobian, self.n, 4, sample_time, self.substeps)

    def at(self, scales: Mapping[str, float]) -> QuadrotorSystem:
        current = dict(self.scales)
        for name, scale in scales.items():
            if name not in PARAMETERS:
                raise KeyError(f"system 'quadrotor' has no parameter {name!r} (known: {', '.join(PARAMETERS)})")
            if not scale > 0:
                raise ValueError(f"parameter scale for {name!r} must be > 0, got {scale}")
            current[name] = float(scale)
        base = self.nominal
        model = base.with_(k_thrust=base.k_thrust * current.get("rotor_thrust", 1.0),
                           k_drag=base.k_drag * current.get("rotor_drag", 1.0),
                           payload_mass=base.payload_mass * current.get("payload_mass", 1.0))
        return replace(self, model=model, scales=tuple(sorted(current.items())))


class Quadrotor(SystemPlugin):
    name: ClassVar[str] = "quadrotor"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = QuadrotorParams
    description: ClassVar[str] = "Iris quadrotor with a payload on an elastic cord of 46 point masses (N = 288)"

    def preflight(self, params: PluginParams, data_dir: str | None = None) -> None:
        from aurora_flow.algorithms.robots.urdf import urdf_path

        urdf_path("iris")

    def outline(self, params: PluginParams, data_dir: str | None = None) -> SystemOutline:
        assert isinstance(params, QuadrotorParams)
        return SystemOutline(n_states=12 + 6 * params.nodes, parameters=("rotor_thrust", "rotor_drag", "payload_mass"))

    def build(self, params: PluginParams, data_dir: str | None = None) -> QuadrotorSystem:
        assert isinstance(params, QuadrotorParams)
        from aurora_flow.algorithms.robots.quadrotor import QuadrotorCable, iris_airframe
        from aurora_flow.algorithms.robots.spectrum import time_scales
        from aurora_flow.algorithms.robots.urdf import urdf_path

        airframe = iris_airframe(urdf_path("iris"))
        attachment = np.array([0.0, 0.0, -params.attachment_depth]) - airframe.com_in_base
        model = QuadrotorCable(airframe, IRIS_MOTOR_CONSTANT, IRIS_MOMENT_CONSTANT * IRIS_MOTOR_CONSTANT,
                               IRIS_MAX_ROT_VELOCITY, params.nodes, params.cable_length, params.cable_mass,
                               params.payload_mass, params.axial_stiffness, params.axial_damping, attachment)
        x_bar = model.hover()
        eigs = np.linalg.eigvals(model.jacobian(x_bar, np.zeros(4)).toarray())
        tau_dom, tau_fast = time_scales(eigs)
        C = np.zeros((6, model.n))
        C[:, :6] = np.eye(6)
        limits = tuple((float(-t), float(1.0 - t)) for t in model.trim)
        meta = SystemMetadata(
            name="quadrotor", linear=False, origin="ODE", n_states=model.n, n_inputs=4, n_outputs=6,
            descriptor=False, sample_time=params.sample_time, dominant_time_constant=tau_dom,
            fastest_time_constant=min(tau_fast, tau_dom), input_limits=limits, objective="regulation",
            description=(f"Iris quadrotor ({airframe.mass:.3f} kg) with a {params.payload_mass:g} kg payload on a "
                         f"{params.cable_length:g} m elastic cord of {params.nodes} point masses: N = {model.n}, "
                         "m = 4 normalized squared rotor speeds minus hover, p = 6 (position, rotation vector)"),
            input_names=tuple(f"rotor {i} Ω²/Ω²max − hover" for i in range(4)),
            output_names=("x", "y", "z", "φx", "φy", "φz"),
            input_units=("1",) * 4, output_units=("m", "m", "m", "rad", "rad", "rad"))
        parameters = (
            PhysicalParameter("rotor_thrust", IRIS_MOTOR_CONSTANT, "N/(rad/s)^2", "rotor thrust constant k_F", ()),
            PhysicalParameter("rotor_drag", IRIS_MOMENT_CONSTANT * IRIS_MOTOR_CONSTANT, "N·m/(rad/s)^2",
                              "rotor drag-torque constant k_M", ()),
            PhysicalParameter("payload_mass", params.payload_mass, "kg", "payload (last cord node) mass", ()),
        )
        return QuadrotorSystem(model, model, meta, C, params.integrator, params.substeps, parameters)


@hookimpl
def aurora_systems() -> list[SystemPlugin]:
    return [Quadrotor()]
