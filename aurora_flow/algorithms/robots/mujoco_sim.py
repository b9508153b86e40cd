"""MuJoCo as an independent simulator of the arms: the rigid robot from its URDF, the flexible one
from its Pinocchio model (cross-checks and evaluation plants).

Rigid, :func:`build_mujoco_model`: MuJoCo's own parser compiles the same shipped URDF, geometry
stripped and the locked joints turned ``fixed`` in the XML (:mod:`.urdf`; MuJoCo fuses the
fixed children into their parents as Pinocchio's ``buildReducedModel`` merges their
inertias), the planar base added as slide-x, slide-y and hinge-z joints on the root body.
That checks the URDF reading itself: :func:`forward_dynamics_gap` measures ≈1e-14 relative
for Panda, ≈1e-13 for TIAGo with MuJoCo 4.1 (3.2 parses the same URDF to within 3e-7, 3.3.7
to a mass matrix 0.14 off, hence ``mujoco>=4.1``). The URDF damping MuJoCo imports is zeroed.

Flexible, :func:`mujoco_from_pinocchio`: the split model (:mod:`.flexible`) exists only in
Pinocchio, so it is written into an ``MjSpec`` joint by joint in Pinocchio's joint order —
body pose = ``jointPlacements[j]``, inertial = ``inertias[j]`` (mass, mass centre, rotational
inertia about it), a hinge or slide along the joint's motion subspace, spring −kᵢ qᵢ (rest at
q = 0) and damper −dᵢ q̇ᵢ as :mod:`.arm` has them. MuJoCo refuses moving bodies without mass,
so a massless Pinocchio body (between the two bending joints, between the base joints) lends
its joint to its only child body, re-expressed there: the same kinematic chain. That checks
MuJoCo's dynamics on the benchmark model itself, not a second reading of the URDF.

Both: constraints (joint limits, contacts) disabled, frictionloss and armature zero, gravity
(0, 0, −9.81) as in the Pinocchio models (the writer copies the model's), so MuJoCo solves
M(q) q̈ = τ − c(q, v) − g(q) − K q − D v as :mod:`.arm` does on ABA. :class:`MujocoStepper`
steps either with MuJoCo's RK4 under held efforts, state x = [q; v] in the Pinocchio model's
coordinate order, inputs u the deviations of the actuated efforts from a trim τ̄ (the
convention of :mod:`.arm`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from aurora_flow.algorithms.robots.base import BASE_DOFS, BASE_JOINT
from aurora_flow.algorithms.robots.flexible import joint_motion
from aurora_flow.algorithms.robots.rigid import RobotSpec

if TYPE_CHECKING:
    import mujoco
    import pinocchio as pin

#: MuJoCo's warnings for a state or acceleration it found non-finite or huge: mj_step then
#: silently resets the data to the reference pose, so a step that raised one is an error
_UNSTABLE = ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC")


def build_mujoco_model(spec: RobotSpec) -> mujoco.MjModel:
    """MuJoCo model of the rigid robot of ``spec`` (module docstring), damping zero."""
    import mujoco

    prepared = spec.prepared(for_mujoco=True)
    mjspec = mujoco.MjSpec.from_string(prepared.xml)
    if spec.planar_base:
        root = mjspec.worldbody.first_body()
        for name, kind, axis in ((BASE_DOFS[0], mujoco.mjtJoint.mjJNT_SLIDE, [1.0, 0.0, 0.0]),
                                 (BASE_DOFS[1], mujoco.mjtJoint.mjJNT_SLIDE, [0.0, 1.0, 0.0]),
                                 (BASE_DOFS[2], mujoco.mjtJoint.mjJNT_HINGE, [0.0, 0.0, 1.0])):
            joint = root.add_joint()
            joint.name, joint.type, joint.axis = name, kind, axis
    model = mjspec.compile()
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    model.opt.gravity[:] = (0.0, 0.0, -9.81)
    model.dof_damping[:] = 0.0
    model.dof_frictionloss[:] = 0.0
    model.dof_armature[:] = 0.0
    return model


def mujoco_from_pinocchio(model: pin.Model, stiffness: np.ndarray, damping: np.ndarray) -> mujoco.MjModel:
    """MuJoCo model of a Pinocchio tree of 1-DOF revolute/prismatic joints (module docstring):
    joint force −kᵢ qᵢ − dᵢ q̇ᵢ on velocity index i (``stiffness``, ``damping`` (nv,)), springs at
    rest at q = 0. Its dofs follow Pinocchio's velocity order wherever the joints were added
    depth-first (:func:`dof_permutation` matches them by name in any case). Cost: O(njoints)."""
    import mujoco
    import pinocchio as pin

    k, d = np.asarray(stiffness, dtype=float), np.asarray(damping, dtype=float)
    if k.shape != (model.nv,) or d.shape != (model.nv,):
        raise ValueError(f"stiffness and damping need shape ({model.nv},), got {k.shape} and {d.shape}")
    spec = mujoco.MjSpec()
    spec.option.gravity = np.array(model.gravity.linear)
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    children = np.bincount(np.asarray(model.parents[1:], dtype=int), minlength=model.njoints)
    # joint id → (MuJoCo body its children hang from, SE3 of the joint frame in that body's
    # frame, joints of massless ancestors still to place, each (name, type, axis, anchor, v)
    # in the joint frame)
    carrier: dict[int, tuple[Any, Any, list[tuple[str, Any, np.ndarray, np.ndarray, int]]]] = {
        0: (spec.worldbody, pin.SE3.Identity(), [])}
    for jid in range(1, model.njoints):
        revolute, axis = joint_motion(model, jid)
        body, X, pending = carrier[int(model.parents[jid])]
        P = model.jointPlacements[jid]
        R, t = np.asarray(P.rotation), np.asarray(P.translation)
        joints = [(name, jtype, R.T @ a, R.T @ (p - t), v) for name, jtype, a, p, v in pending]
        jtype = mujoco.mjtJoint.mjJNT_HINGE if revolute else mujoco.mjtJoint.mjJNT_SLIDE
        joints.append((model.names[jid], jtype, axis, np.zeros(3), int(model.idx_vs[jid])))
        X = X * P
        Y = model.inertias[jid]
        inertia = np.asarray(Y.inertia)
        if Y.mass == 0.0 and not np.any(inertia):
            if children[jid] != 1:
                raise ValueError(f"massless body of joint {model.names[jid]!r} has {children[jid]} child joints: "
                                 "MuJoCo needs it merged into exactly one")
            carrier[jid] = (body, X, joints)
            continue
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(X.rotation).ravel())
        child = body.add_body(name=model.names[jid], pos=np.array(X.translation), quat=quat)
        child.explicitinertial = True
        child.mass = float(Y.mass)
        child.ipos = np.array(Y.lever)
        child.fullinertia = inertia[[0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]]
        for name, jtype, a, p, v in joints:
            child.add_joint(name=name, type=jtype, axis=a, pos=p, stiffness=[k[v], 0.0, 0.0], springref=0.0,
                            damping=[d[v], 0.0, 0.0], armature=0.0, frictionloss=0.0)
        carrier[jid] = (child, pin.SE3.Identity(), [])
    return spec.compile()


def dof_permutation(mj_model: mujoco.MjModel, model: pin.Model) -> np.ndarray:
    """p with MuJoCo dof ``p[i]`` = Pinocchio velocity index i (matched by joint name; a
    composite planar root joint by its three MuJoCo base joints)."""
    import mujoco

    names = list(model.names)
    out = np.empty(model.nv, dtype=int)
    by_name = {mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, j): int(mj_model.jnt_dofadr[j])
               for j in range(mj_model.njnt)}
    for jid in range(1, model.njoints):
        start = int(model.idx_vs[jid])
        if names[jid] == BASE_JOINT:
            for k, base in enumerate(BASE_DOFS):
                out[start + k] = by_name[base]
        else:
            out[start] = by_name[names[jid]]
    if mj_model.nv != model.nv or sorted(out.tolist()) != list(range(model.nv)):
        raise ValueError(f"MuJoCo has {mj_model.nv} dofs, Pinocchio {model.nv}: the models do not match")
    return out


def mujoco_acceleration(mj_model: mujoco.MjModel, mj_data: Any, perm: np.ndarray, q: np.ndarray, v: np.ndarray,
                        tau: np.ndarray) -> np.ndarray:
    """q̈ from MuJoCo's forward dynamics for (q, v, τ) in Pinocchio's order."""
    import mujoco

    mj_data.qpos[perm] = q
    mj_data.qvel[perm] = v
    mj_data.qfrc_applied[perm] = tau
    mujoco.mj_forward(mj_model, mj_data)
    return np.array(mj_data.qacc[perm])


def forward_dynamics_gap(spec: RobotSpec, rigid: pin.Model, samples: int = 50, seed: int = 0,
                         velocity_scale: float = 1.0, effort_scale: float = 5.0) -> float:
    """max over random (q, v, τ) of ‖q̈_MuJoCo − q̈_Pinocchio‖ / ‖q̈_Pinocchio‖.

    q is uniform within the joint limits (base x, y in ±1 m, ψ in ±π), v ~ N(0, velocity_scale²),
    τ ~ N(0, effort_scale²); gravity on, damping and contacts off."""
    import mujoco
    import pinocchio as pin

    mj_model = build_mujoco_model(spec)
    mj_data = mujoco.MjData(mj_model)
    perm = dof_permutation(mj_model, rigid)
    data = rigid.createData()
    lo = np.where(np.isfinite(rigid.lowerPositionLimit), rigid.lowerPositionLimit, -1.0)
    hi = np.where(np.isfinite(rigid.upperPositionLimit), rigid.upperPositionLimit, 1.0)
    lo, hi = np.maximum(lo, -np.pi), np.minimum(hi, np.pi)
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(samples):
        q = rng.uniform(lo, hi)
        v = velocity_scale * rng.standard_normal(rigid.nv)
        tau = effort_scale * rng.standard_normal(rigid.nv)
        a_pin = pin.aba(rigid, data, q, v, tau)
        a_mj = mujoco_acceleration(mj_model, mj_data, perm, q, v, tau)
        worst = max(worst, float(np.linalg.norm(a_mj - a_pin) / np.linalg.norm(a_pin)))
    return worst


class MujocoStepper:
    """A MuJoCo model stepped by MuJoCo's RK4, ``substeps`` steps per sample, efforts held.

    Args:
        mj_model: the plant (:func:`build_mujoco_model` with its damping set, or
            :func:`mujoco_from_pinocchio`); its integrator and time step are set here.
        order: Pinocchio model whose coordinate order x = [q; v] follows (:func:`dof_permutation`).
        actuated: (m,) Pinocchio velocity indices driven by u.
        trim: (m,) τ̄ added to u.
        sample_time: Ts; substeps: MuJoCo steps per sample (h = Ts/substeps).

    Attributes ``n = 2 nv``, ``m``, ``Ts``, ``substeps``, ``method = "mujoco"``. A step on which
    MuJoCo flags a non-finite or huge state or acceleration raises ``FloatingPointError``
    (MuJoCo itself would silently reset to the reference pose and go on).
    """

    method = "mujoco"

    def __init__(self, mj_model: mujoco.MjModel, order: pin.Model, actuated: np.ndarray, trim: np.ndarray,
                 sample_time: float, substeps: int = 1) -> None:
        import mujoco

        if not sample_time > 0 or substeps < 1:
            raise ValueError(f"need sample_time > 0 and substeps ≥ 1, got {sample_time!r}, {substeps!r}")
        self.model = mj_model
        self.perm = dof_permutation(mj_model, order)
        mj_model.opt.integrator = int(mujoco.mjtIntegrator.mjINT_RK4)
        mj_model.opt.timestep = sample_time / substeps
        self.data = mujoco.MjData(mj_model)
        self.nv = int(order.nv)
        self.n, self.m = 2 * self.nv, int(np.size(actuated))
        self.Ts, self.substeps = float(sample_time), int(substeps)
        self.actuated, self.trim = np.asarray(actuated, dtype=int), np.asarray(trim, dtype=float)
        self._unstable = tuple(int(getattr(mujoco.mjtWarning, w)) for w in _UNSTABLE)

    def reset(self) -> None:
        """MuJoCo's state is overwritten by every step: nothing to forget."""

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        import mujoco

        x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
        if x.shape != (self.n,) or u.shape != (self.m,):
            raise ValueError(f"step needs x ({self.n},) and u ({self.m},), got {x.shape} and {u.shape}")
        d = self.data
        d.time = 0.0
        d.qpos[self.perm] = x[:self.nv]
        d.qvel[self.perm] = x[self.nv:]
        tau = np.zeros(self.nv)
        tau[self.actuated] = self.trim + u
        d.qfrc_applied[self.perm] = tau
        for _ in range(self.substeps):
            mujoco.mj_step(self.model, d)
        flags = d.warning.number
        if any(flags[i] for i in self._unstable):
            flags[:] = 0
            raise FloatingPointError(f"MuJoCo found a non-finite or huge state or acceleration within "
                                     f"{self.Ts:g} s (step too large, or an unstable input?)")
        return np.concatenate([d.qpos[self.perm], d.qvel[self.perm]])
