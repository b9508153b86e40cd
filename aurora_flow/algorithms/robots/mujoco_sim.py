"""MuJoCo as an independent simulator of the rigid arms (a cross-check and an evaluation plant).

:func:`build_mujoco_model` compiles the same shipped URDF with MuJoCo's own parser: geometry
stripped and the locked joints turned ``fixed`` in the XML (:mod:`.urdf`; MuJoCo fuses the
fixed children into their parents as Pinocchio's ``buildReducedModel`` merges their
inertias), the planar base added as slide-x, slide-y and hinge-z joints on the root body.
Constraints (joint limits, contacts) are disabled and frictionloss and armature zeroed, so
MuJoCo's forward dynamics solve the same M(q) q̈ = τ − c(q, v) − g(q) − D v as Pinocchio's
ABA: :func:`forward_dynamics_gap` measures the difference (≈1e-14 relative for Panda,
≈1e-13 for TIAGo with MuJoCo 4.1; MuJoCo 3.2 parses the same URDF to within 3e-7, 3.3.7 to
a mass matrix 0.14 off, hence ``mujoco>=4.1``). The URDF damping MuJoCo imports is
replaced by the damping asked for.

:class:`MujocoStepper` steps the rigid model with MuJoCo's RK4 under held efforts, with the
state x = [q; v] in the Pinocchio rigid model's coordinate order and inputs u the deviations
of the actuated efforts from a trim τ̄ (the convention of :mod:`.arm`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from aurora_flow.algorithms.robots.base import BASE_DOFS, BASE_JOINT
from aurora_flow.algorithms.robots.rigid import RobotSpec

if TYPE_CHECKING:
    import mujoco
    import pinocchio as pin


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


def dof_permutation(mj_model: mujoco.MjModel, rigid: pin.Model) -> np.ndarray:
    """p with MuJoCo dof ``p[i]`` = Pinocchio velocity index i (matched by joint name)."""
    import mujoco

    names = list(rigid.names)
    out = np.empty(rigid.nv, dtype=int)
    by_name = {mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, j): int(mj_model.jnt_dofadr[j])
               for j in range(mj_model.njnt)}
    for jid in range(1, rigid.njoints):
        start = int(rigid.idx_vs[jid])
        if names[jid] == BASE_JOINT:
            for k, base in enumerate(BASE_DOFS):
                out[start + k] = by_name[base]
        else:
            out[start] = by_name[names[jid]]
    if mj_model.nv != rigid.nv or sorted(out.tolist()) != list(range(rigid.nv)):
        raise ValueError(f"MuJoCo has {mj_model.nv} dofs, Pinocchio {rigid.nv}: the models do not match")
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
    """Rigid-model plant stepped by MuJoCo (RK4, ``substeps`` steps per sample).

    Args:
        spec: the robot.
        rigid: its Pinocchio rigid model (fixes the state order).
        actuated: (m,) Pinocchio velocity indices driven by u.
        trim: (m,) τ̄ added to u.
        damping: (nv,) viscous damping in Pinocchio order.
        sample_time: Ts; substeps: MuJoCo steps per sample.

    Attributes ``n = 2 nv``, ``m``, ``Ts``, ``method = "mujoco_rk4"``.
    """

    method = "mujoco_rk4"

    def __init__(self, spec: RobotSpec, rigid: pin.Model, actuated: np.ndarray, trim: np.ndarray,
                 damping: np.ndarray, sample_time: float, substeps: int = 1) -> None:
        import mujoco

        if not sample_time > 0 or substeps < 1:
            raise ValueError(f"need sample_time > 0 and substeps ≥ 1, got {sample_time!r}, {substeps!r}")
        self.model = build_mujoco_model(spec)
        self.perm = dof_permutation(self.model, rigid)
        self.model.dof_damping[self.perm] = np.asarray(damping, dtype=float)
        self.model.opt.integrator = int(mujoco.mjtIntegrator.mjINT_RK4)
        self.model.opt.timestep = sample_time / substeps
        self.data = mujoco.MjData(self.model)
        self.nv = int(rigid.nv)
        self.n, self.m = 2 * self.nv, int(np.size(actuated))
        self.Ts, self.substeps = float(sample_time), int(substeps)
        self.actuated, self.trim = np.asarray(actuated, dtype=int), np.asarray(trim, dtype=float)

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
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[self.perm] = tau
        for _ in range(self.substeps):
            mujoco.mj_step(self.model, d)
        return np.concatenate([d.qpos[self.perm], d.qvel[self.perm]])
