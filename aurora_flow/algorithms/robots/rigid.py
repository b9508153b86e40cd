"""Rigid Pinocchio models of the arms: which URDF, which joints are locked, which are driven.

A :class:`RobotSpec` names everything the benchmarks take from a shipped robot description:
the URDF (:mod:`.urdf`), the joints locked at q = 0 with ``pinocchio.buildReducedModel``
(their links' inertias merge into the parent body: the fingers, wheels and head add mass but
no degrees of freedom), an optional planar base and the actuated joints in input order.
:func:`rigid_model` builds it without geometry (``buildModelFromXML`` on the stripped text).

The planar base is the root joint ``PX ∘ PY ∘ RZ``: q = (x, y, ψ) with q̇ = v, so states stay
vectors of dimension 2·nv and ∂/∂q is an ordinary partial derivative, which
``JointModelPlanar``'s (x, y, cos ψ, sin ψ) with body-frame velocities is not. The URDF is
parsed with a composite root joint and the model then copied with the composite expanded
into three joints ``base_x``, ``base_y``, ``base_yaw`` joined by massless bodies: Pinocchio's
ABA derivatives of the composite are wrong in the yaw direction (checked against finite
differences), those of the single joints are right.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from aurora_flow.algorithms.robots.base import BASE_DOFS, BASE_JOINT
from aurora_flow.algorithms.robots.flexible import split_links
from aurora_flow.algorithms.robots.urdf import PreparedURDF, joint_names, prepare_urdf, urdf_path

if TYPE_CHECKING:  # pinocchio is imported where a model is built
    import pinocchio as pin



@dataclass(frozen=True)
class RobotSpec:
    """What a benchmark takes from a shipped robot description.

    Attributes:
        robot: key of :data:`~aurora_flow.algorithms.robots.urdf.ROBOT_URDFS`.
        locked_prefixes: every movable URDF joint whose name starts with one of these is locked at 0.
        actuated: driven joints, in input order (torques, or a force for a prismatic joint).
        flexible: joints whose link gets the elastic bending joints (:mod:`.flexible`).
        nominal_pose: joint name → value of the operating point (others at 0).
        planar_base: root joint PX∘PY∘RZ instead of a fixed base.
        damping: joint name → viscous damping [N·m·s/rad or N·s/m]; joints not listed take
            the URDF's ``<dynamics damping>``.
        measured: joints whose position and rate are the outputs (default: the actuated ones).
        description: one line for the system metadata.
    """

    robot: str
    locked_prefixes: tuple[str, ...]
    actuated: tuple[str, ...]
    flexible: tuple[str, ...]
    nominal_pose: tuple[tuple[str, float], ...]
    planar_base: bool = False
    damping: tuple[tuple[str, float], ...] = ()
    measured: tuple[str, ...] = ()
    description: str = ""

    @property
    def outputs(self) -> tuple[str, ...]:
        return self.measured or self.actuated

    def prepared(self, for_mujoco: bool = False) -> PreparedURDF:
        """The stripped URDF; for MuJoCo the locked joints are turned ``fixed`` in the XML."""
        path = urdf_path(self.robot)
        if not for_mujoco:
            return prepare_urdf(path)
        return prepare_urdf(path, self.locked_joints(prepare_urdf(path).xml))

    def locked_joints(self, xml: str) -> list[str]:
        return [name for name in joint_names(xml) if name.startswith(self.locked_prefixes)]


def _root_joint() -> Any:
    import pinocchio as pin

    root = pin.JointModelComposite(3)
    root.addJoint(pin.JointModelPX())
    root.addJoint(pin.JointModelPY())
    root.addJoint(pin.JointModelRZ())
    return root


def rigid_model(spec: RobotSpec) -> pin.Model:
    """The rigid model of ``spec``: URDF without geometry, locked joints removed at q = 0.

    Velocity indices follow Pinocchio's depth-first joint order; :func:`dof_index` maps names.
    Raises ``KeyError`` when an actuated or flexible joint is missing after the reduction.
    """
    import pinocchio as pin

    prepared = spec.prepared()
    full = (pin.buildModelFromXML(prepared.xml, _root_joint()) if spec.planar_base
            else pin.buildModelFromXML(prepared.xml))
    locked = [full.getJointId(name) for name in spec.locked_joints(prepared.xml)]
    model = pin.buildReducedModel(full, locked, pin.neutral(full)) if locked else full
    model = split_links(model, (), suffix="")[0]  # composite base → base_x, base_y, base_yaw
    names = list(model.names)
    missing = [j for j in (*spec.actuated, *spec.flexible) if j not in names]
    if missing:
        raise KeyError(f"{spec.robot}: joints {missing} are not in the reduced model (joints: {names[1:]})")
    return model


def dof_index(model: pin.Model, joint: str) -> int:
    """Velocity index of the single-DOF joint ``joint``."""
    jid = model.getJointId(joint)
    if jid >= model.njoints or model.nvs[jid] != 1:
        raise KeyError(f"{joint!r} is not a single-DOF joint of model {model.name!r}")
    return int(model.idx_vs[jid])


def base_indices(model: pin.Model) -> np.ndarray:
    """Velocity indices (x, y, ψ) of the planar base, empty for a fixed base."""
    names = list(model.names)
    if BASE_JOINT in names:
        jid = names.index(BASE_JOINT)
        return np.arange(model.idx_vs[jid], model.idx_vs[jid] + model.nvs[jid])
    if all(dof in names for dof in BASE_DOFS):
        return np.array([int(model.idx_vs[names.index(dof)]) for dof in BASE_DOFS])
    return np.zeros(0, dtype=int)


def joint_damping(spec: RobotSpec, model: pin.Model, joints: tuple[str, ...]) -> np.ndarray:
    """Viscous damping of ``joints``: the spec's override, else the URDF's ``<dynamics damping>``."""
    override = dict(spec.damping)
    return np.array([override[j] if j in override else float(model.damping[dof_index(model, j)]) for j in joints])


def effort_limits(model: pin.Model, joints: tuple[str, ...]) -> np.ndarray:
    """URDF effort limits of ``joints`` (N·m or N)."""
    return np.array([float(model.effortLimit[dof_index(model, j)]) for j in joints])


def pose_vector(model: pin.Model, pose: dict[str, float]) -> np.ndarray:
    """q (nq = nv here) with the named joints at their values and the rest at 0."""
    q = np.zeros(model.nq)
    for name, value in pose.items():
        q[model.idx_qs[model.getJointId(name)]] = value
    return q
