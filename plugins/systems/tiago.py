"""``tiago``: PAL TIAGo mobile manipulator with flexible torso and arm links.

The rigid robot is example-robot-data's ``tiago.urdf`` (Hey5 hand) without geometry, with a
planar base root joint PX∘PY∘RZ (x, y, ψ) and the wheels, head and every hand joint locked
at 0 (``buildReducedModel``; their inertia merges into base, torso and link 7): base 3 +
torso lift 1 + arm 7 = 11 rigid DOF. **Reading** (as for ``panda``): the torso-lift link and
arm links 1–5 and 7 are each split at their mass centre by two elastic bending joints, 7 × 2
= 14 bending DOF, 25 DOF, **N = 50**. Arm link 6, the wrist cross, stays rigid: its mass
centre is 5.3 mm from its joint origin, too short a beam to split (a bending axis there nearly
duplicates joint 6 and adds a spurious mode at λ ≈ −1.6e4 s⁻¹). The paper's N = 156 (78
DOF) would need parts the robot description does not have (e.g. wheel/caster suspension or
a finer link discretization); none are invented here.

m = 8: the torso-lift force and the 7 arm joint torques (TIAGo's manipulation chain), minus
the trim that holds the nominal pose; p = 14:
the arm's 7 joint angles and rates (as the paper's p = 14 suggests; base and torso are not
measured). The base is not driven: the wheel drives are idle and the planar base is resisted
by viscous damping c = M_b/τ_b per axis, M_b the base's diagonal inertia at q̄ (mass, yaw
inertia) and τ_b = ``base_time_constant`` (a **chosen** value; it moves by reaction to the
arm). Damping of torso and arm joints: the URDF's ``<dynamics damping>`` (1000 N·s/m and
1 N·m·s/rad). Nominal pose: torso 0.15 m, arm (0.20, −1.34, −0.20, 1.94, −1.57, 1.37, 0)
rad (PAL's "home"). The two 1 mg antenna links have a non-positive-definite inertia as
shipped; their products of inertia are dropped (:mod:`aurora_flow.algorithms.robots.urdf`).
Sample time 1 ms: RK4 within half its measured step limit (2.06 ms).
"""

from __future__ import annotations

from typing import Any, ClassVar

from pydantic import Field

from aurora_flow.contracts import PluginParams, SystemOutline, SystemPlugin
from aurora_flow.hookspecs import hookimpl

ARM = tuple(f"arm_{i}_joint" for i in range(1, 8))
ACTUATED = ("torso_lift_joint", *ARM)
#: arm_6_link is the wrist cross: mass centre 5.3 mm from its joint origin, too short to split
FLEXIBLE = tuple(j for j in ACTUATED if j != "arm_6_joint")
HOME_POSE = (0.15, 0.20, -1.34, -0.20, 1.94, -1.57, 1.37, 0.0)


class TiagoParams(PluginParams):
    sample_time: float = Field(default=0.001, gt=0.0, description="seconds (RK4 stays within half its limit)")
    lowest_bending_hz: float = Field(default=10.0, gt=0.0, description="clamped bending frequency of the torso link [Hz]")
    highest_bending_hz: float = Field(default=40.0, gt=0.0, description="clamped bending frequency of arm link 7 [Hz]")
    structural_damping_ratio: float = Field(default=0.02, ge=0.0, lt=1.0, description="ζ of every bending DOF")
    base_time_constant: float = Field(default=1.0, gt=0.0, description="τ_b [s] of the idle base's viscous damping")
    pose: tuple[float, ...] = Field(default=HOME_POSE, min_length=8, max_length=8,
                                    description="nominal torso [m] and arm [rad] positions (the trim pose)")
    integrator: str = Field(default="auto", pattern="^(auto|rk4|sdirk2|ros2|mujoco)$",
                            description="auto: RK4 within half its measured step limit, else SDIRK2; mujoco: MuJoCo steps the same flexible model")
    substeps: int = Field(default=1, ge=1, le=1000, description="integration steps per sample")


def tiago_spec() -> Any:
    """The :class:`~aurora_flow.algorithms.robots.rigid.RobotSpec` of the TIAGo benchmark."""
    from aurora_flow.algorithms.robots.rigid import RobotSpec

    return RobotSpec(robot="tiago", locked_prefixes=("wheel_", "head_", "hand_"), actuated=ACTUATED,
                     flexible=FLEXIBLE, nominal_pose=tuple(zip(ACTUATED, HOME_POSE)), planar_base=True, measured=ARM,
                     description="PAL TIAGo (planar base, torso, 7-DOF arm), flexible links")


def base_damping(spec: Any, base_time_constant: float) -> tuple[float, float, float]:
    """c = M_b/τ_b for x, y, ψ at the nominal pose of the rigid model."""
    import numpy as np
    import pinocchio as pin

    from aurora_flow.algorithms.robots.rigid import base_indices, pose_vector, rigid_model

    rigid = rigid_model(spec)
    M = pin.crba(rigid, rigid.createData(), pose_vector(rigid, dict(spec.nominal_pose)))
    diag = np.diag(M)[base_indices(rigid)]
    return tuple(float(c) for c in diag / base_time_constant)  # type: ignore[return-value]


class Tiago(SystemPlugin):
    name: ClassVar[str] = "tiago"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = TiagoParams
    description: ClassVar[str] = "PAL TIAGo: planar base, torso, 7-DOF arm, two bending DOF per link but the wrist (N = 50)"

    def preflight(self, params: PluginParams, data_dir: str | None = None) -> None:
        from aurora_flow.algorithms.robots.urdf import urdf_path

        urdf_path("tiago")

    def outline(self, params: PluginParams, data_dir: str | None = None) -> SystemOutline:
        return SystemOutline(parameters=("mass", "damping"))

    def build(self, params: PluginParams, data_dir: str | None = None) -> Any:
        assert isinstance(params, TiagoParams)
        from aurora_flow_plugins.systems._arm_system import ArmOptions, build_flexible_arm

        if params.highest_bending_hz < params.lowest_bending_hz:
            raise ValueError("highest_bending_hz must not be below lowest_bending_hz")
        spec = tiago_spec()
        options = ArmOptions(name="tiago", lowest_bending_hz=params.lowest_bending_hz,
                             highest_bending_hz=params.highest_bending_hz,
                             structural_damping_ratio=params.structural_damping_ratio,
                             sample_time=params.sample_time, method=params.integrator, substeps=params.substeps,
                             base_damping=base_damping(spec, params.base_time_constant), pose=tuple(params.pose))
        return build_flexible_arm(spec, options)


@hookimpl
def aurora_systems() -> list[SystemPlugin]:
    return [Tiago()]
