"""Flexible links: each chosen link split at its centre of mass by two elastic bending joints.

Rule (a modelling reading, not a description shipped with the robot): the body of a flexible
joint j — its link with every fixed or locked child merged, spatial inertia Y = (m, c, I_c) —
becomes two halves ½Y, both centred at the link's mass centre c. The proximal half stays on
joint j; the distal half sits beyond two passive revolute joints through c whose axes b₁, b₂
are orthogonal to the link's beam direction e = c/|c| (joint origin → mass centre; for a mass
centre on the joint origin, the offset of the next joint), b₁ = e × a/|e × a| with a the
joint axis (or the least aligned frame axis when a ∥ e), b₂ = e × b₁. Every child of j is
re-attached to the distal half. A link whose beam is shorter than :data:`MIN_BEAM` (a wrist
cross) is refused: one of its bending axes would lie within millimetres of a parallel joint
axis, duplicating that joint with a tiny relative inertia. At zero bending angles the split model is the rigid one:
the halves sum to Y at the same point, so M(q), the gravity torques and ABA agree exactly on
the rigid coordinates. Two bending DOF per link (two orthogonal axes) make 7 + 14 = 21 DOF,
N = 42, for a 7-link arm.

Stiffness: bending DOF i gets kᵢ = (2π fᵢ)² Mᵢᵢ(q̄), so that fᵢ is its clamped frequency —
the frequency of that DOF alone with every other DOF held, at the nominal pose q̄ — and a
structural damping dᵢ = 2 ζ √(kᵢ Mᵢᵢ(q̄)). The coupled modes (:func:`clamped_modes`, all
rigid DOF held) spread around the declared fᵢ.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from aurora_flow.algorithms.robots.base import BASE_DOFS, BASE_JOINT

if TYPE_CHECKING:
    import pinocchio as pin

#: a mass centre closer than this [m] to its joint origin falls back to the next joint's offset
_MIN_LEVER = 1e-3
#: shortest beam [m] a link may have to be split: a bending axis nearer than this to a
#: parallel joint axis nearly duplicates that joint (M ill-conditioned, a spurious stiff mode)
MIN_BEAM = 0.01


@dataclass(frozen=True)
class FlexibleLayout:
    """Where the rigid and the bending coordinates sit in the split model's velocity vector.

    Attributes:
        rigid_v: (nv_rigid,) index in the split model of each rigid velocity coordinate.
        elastic_v: (2·n_links,) indices of the bending DOF, two per flexible link (b₁, b₂).
        elastic_link: (2·n_links,) the rigid joint name each bending DOF belongs to.
        axes: (2·n_links, 3) bending axes in the link frame.
        centres: (n_links, 3) split points (mass centres) in the link frame.
    """

    rigid_v: np.ndarray
    elastic_v: np.ndarray
    elastic_link: tuple[str, ...]
    axes: np.ndarray
    centres: np.ndarray

    @property
    def nv(self) -> int:
        return int(self.rigid_v.size + self.elastic_v.size)

    def embed(self, q_rigid: np.ndarray, q_elastic: np.ndarray | None = None) -> np.ndarray:
        """Split-model coordinates from rigid ones (bending angles 0 unless given)."""
        q = np.zeros(self.nv)
        q[self.rigid_v] = q_rigid
        if q_elastic is not None:
            q[self.elastic_v] = q_elastic
        return q


def _bending_axes(beam: np.ndarray, joint_axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e = beam / np.linalg.norm(beam)
    ref = joint_axis if np.linalg.norm(np.cross(e, joint_axis)) > 1e-3 else np.eye(3)[int(np.argmin(np.abs(e)))]
    b1 = np.cross(e, ref)
    b1 /= np.linalg.norm(b1)
    return b1, np.cross(e, b1)


def joint_motion(model: pin.Model, jid: int) -> tuple[bool, np.ndarray]:
    """(revolute?, unit axis in the joint frame) of joint ``jid``, read from its motion subspace S
    (6×1, linear part first): a revolute joint moves along a pure rotation, a prismatic one along
    a pure translation. Anything else is refused (ValueError)."""
    import pinocchio as pin

    joint = model.joints[jid]
    data = model.createData()
    pin.computeJointJacobians(model, data, pin.neutral(model))
    S = np.asarray(data.joints[jid].S).reshape(6, -1)
    lin, ang = S[:3, 0], S[3:, 0]
    if joint.nq != 1 or joint.nv != 1 or (np.linalg.norm(ang) == 0.0) == (np.linalg.norm(lin) == 0.0):
        raise ValueError(f"joint {model.names[jid]!r} ({joint.shortname()}) is not a 1-DOF revolute or prismatic joint")
    revolute = bool(np.linalg.norm(ang) > 0.0)
    axis = ang if revolute else lin
    return revolute, axis / np.linalg.norm(axis)


def _copy_joint(model: pin.Model, rigid: pin.Model, jid: int, parent: int, placement: pin.SE3) -> int:
    """Add rigid joint ``jid`` under ``parent`` with its limits and damping; a composite joint
    is expanded into its single-DOF factors chained by massless bodies (Pinocchio's ABA
    derivatives of a composite PX∘PY∘RZ are wrong in the yaw direction, those of the factors
    are not). Returns the id of the (last) added joint."""
    import pinocchio as pin

    name = rigid.names[jid]
    iq, iv = int(rigid.idx_qs[jid]), int(rigid.idx_vs[jid])
    joint = rigid.joints[jid]
    if joint.shortname() == "JointModelComposite":
        composite = joint.extract()
        parts, places = list(composite.joints), list(composite.jointPlacements)
        names = list(BASE_DOFS) if name == BASE_JOINT and len(parts) == 3 else [f"{name}_{k}" for k in range(len(parts))]
    else:
        parts, places, names = [joint], [pin.SE3.Identity()], [name]
    new = parent
    for k, (part, place) in enumerate(zip(parts, places)):
        nq, nv = part.nq, part.nv
        new = model.addJoint(new, part, placement * place, names[k],
                             rigid.lowerEffortLimit[iv:iv + nv], rigid.upperEffortLimit[iv:iv + nv],
                             rigid.lowerVelocityLimit[iv:iv + nv], rigid.upperVelocityLimit[iv:iv + nv],
                             rigid.lowerPositionLimit[iq:iq + nq], rigid.upperPositionLimit[iq:iq + nq],
                             rigid.lowerDryFrictionLimit[iv:iv + nv], rigid.upperDryFrictionLimit[iv:iv + nv],
                             rigid.damping[iv:iv + nv])
        if k + 1 < len(parts):
            model.appendBodyToJoint(new, pin.Inertia.Zero(), pin.SE3.Identity())
        placement = pin.SE3.Identity()
        iq, iv = iq + nq, iv + nv
    return new


def split_links(rigid: pin.Model, flexible: Sequence[str], suffix: str = "_flexible") -> tuple[pin.Model, FlexibleLayout]:
    """The rigid model with each joint in ``flexible`` split as in the module docstring.

    Joint limits, efforts and URDF damping of the rigid joints are copied; the bending joints
    are named ``<joint>_bend_a`` / ``<joint>_bend_b``; composite joints are expanded
    (:func:`_copy_joint`), so ``split_links(model, ())`` is a composite-free copy. Cost: O(njoints).
    """
    import pinocchio as pin

    names = list(rigid.names)
    wanted = set(flexible)
    unknown = wanted - set(names)
    if unknown:
        raise KeyError(f"no joints {sorted(unknown)} in model {rigid.name!r}")
    model = pin.Model()
    model.name = f"{rigid.name}{suffix}"
    model.gravity = rigid.gravity
    distal = {0: 0}  # rigid joint id → joint id in the split model that carries its children
    offset = {0: np.zeros(3)}  # rigid joint id → split point the children are re-based from
    rigid_v: list[int] = []
    elastic_v: list[int] = []
    elastic_link: list[str] = []
    axes: list[np.ndarray] = []
    centres: list[np.ndarray] = []
    for jid in range(1, rigid.njoints):
        parent = int(rigid.parents[jid])
        placement = pin.SE3(np.eye(3), -offset[parent]) * rigid.jointPlacements[jid]
        new = _copy_joint(model, rigid, jid, distal[parent], placement)
        nv = rigid.nvs[jid]
        rigid_v.extend(range(model.idx_vs[new] + 1 - nv, model.idx_vs[new] + 1))
        Y = rigid.inertias[jid]
        if names[jid] not in wanted:
            model.appendBodyToJoint(new, Y, pin.SE3.Identity())
            distal[jid], offset[jid] = new, np.zeros(3)
            continue
        if nv != 1:
            raise ValueError(f"flexible joint {names[jid]!r} must have one DOF, has {nv}")
        c = np.array(Y.lever)
        beam = c
        if np.linalg.norm(beam) < _MIN_LEVER:
            children = [k for k in range(jid + 1, rigid.njoints) if rigid.parents[k] == jid]
            beam = np.array(rigid.jointPlacements[children[0]].translation) if children else np.zeros(3)
            if np.linalg.norm(beam) < _MIN_LEVER:
                raise ValueError(f"link of {names[jid]!r} has no beam direction (mass centre and child on the axis)")
        if np.linalg.norm(beam) < MIN_BEAM:
            raise ValueError(f"link of {names[jid]!r} is {1e3 * np.linalg.norm(beam):.1f} mm from its joint to its mass "
                             f"centre (< {1e3 * MIN_BEAM:g} mm): too short to split, keep it rigid")
        b1, b2 = _bending_axes(beam, joint_motion(rigid, jid)[1])
        half = pin.Inertia(0.5 * Y.mass, c, 0.5 * np.array(Y.inertia))
        model.appendBodyToJoint(new, half, pin.SE3.Identity())
        zeros = np.zeros(1)
        big = np.full(1, np.pi)
        ea = model.addJoint(new, pin.JointModelRevoluteUnaligned(b1), pin.SE3(np.eye(3), c), f"{names[jid]}_bend_a",
                            zeros, zeros, zeros, zeros, -big, big, zeros, zeros, zeros)
        eb = model.addJoint(ea, pin.JointModelRevoluteUnaligned(b2), pin.SE3.Identity(), f"{names[jid]}_bend_b",
                            zeros, zeros, zeros, zeros, -big, big, zeros, zeros, zeros)
        model.appendBodyToJoint(ea, pin.Inertia.Zero(), pin.SE3.Identity())
        model.appendBodyToJoint(eb, pin.Inertia(0.5 * Y.mass, np.zeros(3), 0.5 * np.array(Y.inertia)), pin.SE3.Identity())
        elastic_v.extend([int(model.idx_vs[ea]), int(model.idx_vs[eb])])
        elastic_link.extend([names[jid], names[jid]])
        axes.extend([b1, b2])
        centres.append(c)
        distal[jid], offset[jid] = eb, c
    layout = FlexibleLayout(np.array(rigid_v, dtype=int), np.array(elastic_v, dtype=int), tuple(elastic_link),
                            np.array(axes).reshape(-1, 3), np.array(centres).reshape(-1, 3))
    return model, layout


def log_spaced_frequencies(n_links: int, lowest: float, highest: float) -> np.ndarray:
    """Clamped bending frequencies [Hz] per link, geometric from ``lowest`` (first link) to
    ``highest`` (last), the same for both axes of a link: (2·n_links,)."""
    per_link = np.geomspace(lowest, highest, n_links) if n_links > 1 else np.array([lowest])
    return np.repeat(per_link, 2)


def design_stiffness(model: pin.Model, q_nominal: np.ndarray, elastic_v: np.ndarray, frequencies_hz: np.ndarray,
                     damping_ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """(k, d) of the bending DOF: kᵢ = (2π fᵢ)² Mᵢᵢ(q̄), dᵢ = 2 ζ √(kᵢ Mᵢᵢ(q̄)) (module docstring)."""
    import pinocchio as pin

    M = pin.crba(model, model.createData(), q_nominal)
    Mii = np.diag(M)[elastic_v]
    k = (2.0 * np.pi * np.asarray(frequencies_hz, dtype=float)) ** 2 * Mii
    return k, 2.0 * damping_ratio * np.sqrt(k * Mii)


def clamped_modes(model: pin.Model, q: np.ndarray, elastic_v: np.ndarray, stiffness: np.ndarray,
                  include_gravity: bool = True) -> np.ndarray:
    """Undamped frequencies [Hz] of the bending DOF with every rigid DOF held at q: the roots
    of det(K + G − ω² M_ee) = 0, M_ee the bending block of M(q), G = ∂g_e/∂q_e the gravity
    (geometric) stiffness when ``include_gravity``. Sorted ascending."""
    import pinocchio as pin
    from scipy.linalg import eigh

    data = model.createData()
    M = pin.crba(model, data, q)[np.ix_(elastic_v, elastic_v)]
    K = np.diag(stiffness)
    if include_gravity:
        G = pin.computeGeneralizedGravityDerivatives(model, data, q)[np.ix_(elastic_v, elastic_v)]
        K = K + 0.5 * (G + G.T)
    w2 = eigh(K, M, eigvals_only=True)
    return np.sqrt(np.maximum(w2, 0.0)) / (2.0 * np.pi)
