"""``panda``: Franka Emika Panda with flexible links, a 7-DOF nonlinear manipulator benchmark.

The rigid arm is example-robot-data's ``panda.urdf`` without geometry, fingers locked at 0
(``buildReducedModel``; their and the hand's inertia merge into link 7). The paper's table
gives N = 42, m = 7, p = 14 but not where N comes from; **reading** used here: each of the 7
links is split at its mass centre by two passive elastic bending joints about orthogonal
axes (:mod:`aurora_flow.algorithms.robots.flexible`), 7 actuated + 14 bending DOF = 21 DOF,
N = 42. The bending stiffnesses are **chosen** (no published Panda link flexibility): clamped
frequencies from ``lowest_bending_hz`` (link 1) to ``highest_bending_hz`` (link 7),
geometric, with structural damping ratio ζ. Joint viscous damping is the slope at q̇ = 0 of
the friction model identified by Gaz et al. (IEEE RA-L 4(4), 2019), φ₁φ₂σ(1 − σ) with
σ = 1/(1 + exp(−φ₂φ₃)) (0.69–1.95 N·m·s/rad); the URDF's 0.003 is a simulator placeholder.

Inputs: the 7 joint torques minus the trim τ̄ that holds the nominal ("ready") pose
q̄ = (0, −π/4, 0, −3π/4, 0, π/2, π/4) with its static bending; limits from the URDF efforts
(87, 87, 87, 87, 12, 12, 12 N·m) shifted by τ̄. Outputs: the 7 joint angles and rates.
Parameters: ``mass`` and ``damping`` (see :mod:`aurora_flow_plugins.systems._arm_system`).
Sample time 1 ms (Franka's 1 kHz torque loop), stepped by RK4 (measured step limit 2.65 ms;
SDIRK2 when Ts exceeds half of it); pinocchio is imported at build time only.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from pydantic import Field

from aurora_flow.contracts import PluginParams, SystemOutline, SystemPlugin
from aurora_flow.hookspecs import hookimpl

JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
READY_POSE = (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4)
# Gaz et al. 2019 friction τ_f = φ₁/(1 + exp(−φ₂(q̇ + φ₃))) − φ₁/(1 + exp(−φ₂φ₃)), per joint
_PHI1 = (0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489)
_PHI2 = (5.1181, 9.0657, 10.136, 5.5903, 8.3469, 17.133, 10.336)
_PHI3 = (0.039533, 0.025882, -0.04607, 0.036194, 0.026226, -0.021047, 0.0035526)


def viscous_damping() -> tuple[float, ...]:
    """dτ_f/dq̇ at q̇ = 0 of the Gaz et al. friction model [N·m·s/rad], joints 1–7."""
    out = []
    for a, b, c in zip(_PHI1, _PHI2, _PHI3):
        s = 1.0 / (1.0 + math.exp(-b * c))
        out.append(a * b * s * (1.0 - s))
    return tuple(out)


class PandaParams(PluginParams):
    sample_time: float = Field(default=0.001, gt=0.0, description="seconds (Franka's 1 kHz torque loop)")
    lowest_bending_hz: float = Field(default=10.0, gt=0.0, description="clamped bending frequency of link 1 [Hz]")
    highest_bending_hz: float = Field(default=40.0, gt=0.0, description="clamped bending frequency of link 7 [Hz]")
    structural_damping_ratio: float = Field(default=0.02, ge=0.0, lt=1.0, description="ζ of every bending DOF")
    pose: tuple[float, ...] = Field(default=READY_POSE, min_length=7, max_length=7,
                                    description="nominal joint angles q̄ [rad] (the trim pose)")
    integrator: str = Field(default="auto", pattern="^(auto|rk4|sdirk2|ros2|mujoco)$",
                            description="auto: RK4 within half its measured step limit, else SDIRK2; mujoco: MuJoCo steps the same flexible model")
    substeps: int = Field(default=1, ge=1, le=1000, description="integration steps per sample")


def panda_spec() -> Any:
    """The :class:`~aurora_flow.algorithms.robots.rigid.RobotSpec` of the Panda benchmark."""
    from aurora_flow.algorithms.robots.rigid import RobotSpec

    return RobotSpec(robot="panda", locked_prefixes=("panda_finger_joint",), actuated=JOINTS, flexible=JOINTS,
                     nominal_pose=tuple(zip(JOINTS, READY_POSE)), damping=tuple(zip(JOINTS, viscous_damping())),
                     description="Franka Emika Panda, flexible links")


class Panda(SystemPlugin):
    name: ClassVar[str] = "panda"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = PandaParams
    description: ClassVar[str] = "Franka Panda 7-DOF arm with two elastic bending DOF per link (N = 42, Pinocchio)"

    def preflight(self, params: PluginParams, data_dir: str | None = None) -> None:
        from aurora_flow.algorithms.robots.urdf import urdf_path

        urdf_path("panda")

    def outline(self, params: PluginParams, data_dir: str | None = None) -> SystemOutline:
        return SystemOutline(parameters=("mass", "damping"))

    def build(self, params: PluginParams, data_dir: str | None = None) -> Any:
        assert isinstance(params, PandaParams)
        from aurora_flow_plugins.systems._arm_system import ArmOptions, build_flexible_arm

        if params.highest_bending_hz < params.lowest_bending_hz:
            raise ValueError("highest_bending_hz must not be below lowest_bending_hz")
        options = ArmOptions(name="panda", lowest_bending_hz=params.lowest_bending_hz,
                             highest_bending_hz=params.highest_bending_hz,
                             structural_damping_ratio=params.structural_damping_ratio,
                             sample_time=params.sample_time, method=params.integrator, substeps=params.substeps,
                             pose=tuple(params.pose))
        return build_flexible_arm(panda_spec(), options)


@hookimpl
def aurora_systems() -> list[SystemPlugin]:
    return [Panda()]

