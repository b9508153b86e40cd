"""The flexible arms as :class:`~aurora_flow.contracts.NonlinearSystem`: assembly, θ and trim.

:func:`build_flexible_arm` turns a :class:`aurora_flow.algorithms.robots.rigid.RobotSpec` into the benchmark model:
rigid model (:mod:`aurora_flow.algorithms.robots.rigid`) → links split (:mod:`aurora_flow.algorithms.robots.flexible`) → stiffness from the declared
clamped frequencies at the nominal pose → damping (joint, structural, base) → trim
(:func:`aurora_flow.algorithms.robots.arm.trim_torque`) → dynamics (:mod:`aurora_flow.algorithms.robots.arm`). Physical parameters, evaluated by
:meth:`FlexibleArmSystem.at` from the nominal model at absolute scales:

- ``mass``: every body's mass and rotational inertia × s (mass centres fixed), so M and g
  scale by s; the stiffness stays, so bending frequencies scale by 1/√s;
- ``damping``: the actuated joints' viscous damping × s (structural and base damping stay).

Input convention: u = efforts − τ̄(θ), τ̄(θ) the efforts that hold the nominal pose (with its
static bending) for the model's own θ, so u = 0 is the trim at every parameter value and
``equilibrium(0)`` is the statically deflected nominal pose: what an experiment on the model at
θ (identification, gain scheduling) starts from. The actuators of a running robot know only the
nominal trim, though: a heavier arm needs more effort from its controller. So a scenario drives
the perturbed plant through the nominal interface, efforts = τ̄(θ₀) + u, i.e. the model at θ
receives u − :meth:`FlexibleArmSystem.trim_shift` (:func:`aurora_flow.stages.plant.scenario_stepper`).
``equilibrium(u)`` for u ≠ 0 solves the statics from
there (:meth:`aurora_flow.algorithms.robots.arm.ArmDynamics.static_pose`). Outputs: q and q̇ of the measured joints
(default the actuated ones). Stepping: RK4 while Ts/substeps ≤ ½ of the RK4 step limit
measured from the Jacobian's spectrum at the trim, SDIRK2 beyond (:mod:`aurora_flow.algorithms.robots.integrators`);
``method="mujoco"``: the same flexible model simulated by MuJoCo instead
(:mod:`aurora_flow.algorithms.robots.mujoco_sim`), an independent full-order plant.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from aurora_flow.algorithms.robots.arm import ArmDynamics, scaled_inertias, trim_torque
from aurora_flow.algorithms.robots.flexible import (
    FlexibleLayout,
    clamped_modes,
    design_stiffness,
    log_spaced_frequencies,
    split_links,
)
from aurora_flow.algorithms.robots.integrators import METHODS, make_stepper
from aurora_flow.algorithms.robots.rigid import (
    RobotSpec,
    base_indices,
    dof_index,
    effort_limits,
    joint_damping,
    pose_vector,
    rigid_model,
)
from aurora_flow.algorithms.robots.spectrum import rk4_step_limit, time_scales
from aurora_flow.contracts import ExperimentFeedback, NonlinearSystem, PhysicalParameter, SystemMetadata

if TYPE_CHECKING:
    import pinocchio as pin

PARAMETERS = ("mass", "damping")
#: "auto" integrates with RK4 while one step per sample stays within this fraction of the
#: measured RK4 limit at the trim, with SDIRK2 beyond (margin for lighter configurations and
#: parameter changes: mass × 0.8 raises the bending frequencies by 12 %; at the full limit
#: RK4 is stable but its joint-rate error under a ±2 N·m PRBS reaches ≈ 40 %).
RK4_SAFETY = 0.5
#: the ``method`` values :meth:`FlexibleArmSystem.stepper` takes ("zoh", a linear model's
#: default, is read as "auto")
STEPPER_METHODS = ("auto", *METHODS, "mujoco")


@dataclass(frozen=True, eq=False)
class ArmBenchmark:
    """Everything :meth:`FlexibleArmSystem.at` re-evaluates from (nominal values)."""

    spec: RobotSpec
    rigid: pin.Model
    model: pin.Model
    layout: FlexibleLayout
    q_pose: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    actuated: np.ndarray
    joint_damping_v: np.ndarray
    static_free: np.ndarray
    bending_hz: np.ndarray
    effort: np.ndarray


@dataclass(frozen=True, eq=False)
class FlexibleArmSystem(NonlinearSystem):
    """ẋ = f(x, u; θ) of a flexible arm (module docstring); x = [q; v] in Pinocchio order."""

    dynamics: ArmDynamics
    bench: ArmBenchmark
    metadata: SystemMetadata
    C: np.ndarray  # type: ignore[assignment]
    q_bar: np.ndarray
    rk4_limit: float
    method: str = "auto"
    substeps: int = 1
    parameters: tuple[PhysicalParameter, ...] = ()
    scales: tuple[tuple[str, float], ...] = ()
    info: Mapping[str, Any] = field(default_factory=dict)
    nominal_trim: np.ndarray | None = None  # τ̄(θ₀); None: this model is the nominal one

    @property
    def n(self) -> int:
        return self.dynamics.n

    @property
    def _nominal_trim(self) -> np.ndarray:
        return self.dynamics.trim if self.nominal_trim is None else self.nominal_trim

    def trim_shift(self) -> np.ndarray:
        """τ̄(θ) − τ̄(θ₀): the input, in the nominal input coordinates, that holds this model's
        trim (0 at θ₀). The actuators know the nominal trim only: a perturbed plant in a scenario
        receives u − trim_shift() (module docstring)."""
        return self.dynamics.trim - self._nominal_trim

    @property
    def m(self) -> int:
        return self.dynamics.m

    def rhs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.dynamics.rhs(x, u)

    def jacobian(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.dynamics.jacobian(x, u)

    def input_jacobian(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.dynamics.input_jacobian(x, u)

    def equilibrium(self, u: np.ndarray) -> np.ndarray:
        """[q̄(u); 0]: the static pose for the held input u (u = 0: the deflected nominal pose)."""
        u = np.asarray(u, dtype=float)
        if u.shape != (self.m,):
            raise ValueError(f"input must have shape ({self.m},), got {u.shape}")
        q = self.q_bar.copy() if not np.any(u) else self.dynamics.static_pose(u, self.q_bar)
        return np.concatenate([q, np.zeros(self.dynamics.nv)])

    def integrator_for(self, sample_time: float, method: str = "auto") -> str:
        """The scheme ``stepper`` uses: ``"auto"`` → RK4 if Ts/substeps ≤ RK4_SAFETY·h*, else SDIRK2;
        ``"mujoco"`` → MuJoCo's RK4 on the same model (:meth:`stepper`). ``ValueError`` for any
        other name than :data:`STEPPER_METHODS`."""
        choice = self.method if method in ("auto", "zoh") else method
        if choice not in STEPPER_METHODS:
            raise ValueError(f"unknown integrator {method!r} for {self.metadata.name!r}; expected one of "
                             f"{', '.join(STEPPER_METHODS)}")
        if choice == "auto":
            return "rk4" if sample_time / self.substeps <= RK4_SAFETY * self.rk4_limit else "sdirk2"
        return choice

    def stepper(self, sample_time: float, method: str = "auto") -> Any:
        """One-step map at ``sample_time`` (:meth:`integrator_for`). ``"mujoco"``: MuJoCo plant of
        this flexible model at this θ — the MJCF written from the θ-scaled split model with its K
        and D (:func:`aurora_flow.algorithms.robots.mujoco_sim.mujoco_from_pinocchio`), inputs about
        this θ's trim, RK4 with max(substeps, ⌈Ts / (RK4_SAFETY·h*)⌉) steps per sample so that each
        stays within the safe fraction of the measured RK4 limit (implicitfast, MuJoCo's implicit
        choice, treats the springs explicitly and is first order: ≈190× RK4's joint-rate error on
        the Panda at 1 ms)."""
        scheme = self.integrator_for(sample_time, method)
        if scheme == "mujoco":
            from aurora_flow.algorithms.robots.mujoco_sim import MujocoStepper, mujoco_from_pinocchio

            dyn = self.dynamics
            substeps = max(self.substeps, math.ceil(sample_time / (RK4_SAFETY * self.rk4_limit)))
            plant = mujoco_from_pinocchio(dyn.model, dyn.stiffness, dyn.damping)
            return MujocoStepper(plant, dyn.model, dyn.actuated, dyn.trim, sample_time, substeps)
        return make_stepper(scheme, self.rhs, self.jacobian, self.n, self.m, sample_time, self.substeps)

    def bending_modes(self, include_gravity: bool = True) -> np.ndarray:
        """Clamped coupled bending frequencies [Hz] at the trim (:func:`aurora_flow.algorithms.robots.flexible.clamped_modes`)."""
        return clamped_modes(self.dynamics.model, self.q_bar, self.bench.layout.elastic_v,
                             self.dynamics.stiffness[self.bench.layout.elastic_v], include_gravity)

    def rigid_stepper(self, sample_time: float, substeps: int = 1) -> Any:
        """MuJoCo plant of the rigid robot at this θ's damping, with its own rigid trim at the
        nominal pose (:class:`aurora_flow.algorithms.robots.mujoco_sim.MujocoStepper`; state [q; v] of the rigid model)."""
        import pinocchio as pin

        from aurora_flow.algorithms.robots.mujoco_sim import MujocoStepper, build_mujoco_model, dof_permutation

        rigid = self.bench.rigid
        scale = dict(self.scales).get("mass", 1.0)
        if scale != 1.0:
            raise NotImplementedError("the MuJoCo plant is built from the shipped URDF masses (mass scale 1 only)")
        q_rigid = self.bench.q_pose[self.bench.layout.rigid_v]
        actuated = np.array([dof_index(rigid, j) for j in self.bench.spec.actuated])
        trim = np.array(pin.computeGeneralizedGravity(rigid, rigid.createData(), q_rigid))[actuated]
        plant = build_mujoco_model(self.bench.spec)
        plant.dof_damping[dof_permutation(plant, rigid)] = self.dynamics.damping[self.bench.layout.rigid_v]
        return MujocoStepper(plant, rigid, actuated, trim, sample_time, substeps)

    def experiment_feedback(self, bandwidth_hz: float, damping_ratio: float, sample_time: float) -> ExperimentFeedback:
        """PD on the actuated joints about the trim, scaled by their inertia at the nominal pose:
        u = sat(K_p (q_ref − q) + K_d (q̇_ref − q̇)), K_p = ω² M_aa(q̄), K_d = 2ζω M_aa(q̄),
        ω = 2π·``bandwidth_hz``; the reference channels are the actuated joints' offsets from q̄
        [rad or m]. ω must exceed the trim's gravity instability rate, and the loop sampled at
        ``sample_time`` must stay stable (the Data stage's ``stabilizer_radius`` check)."""
        if not (bandwidth_hz > 0 and damping_ratio > 0):
            raise ValueError(f"need bandwidth_hz > 0 and damping_ratio > 0, got {bandwidth_hz!r}, {damping_ratio!r}")
        a, nv = self.dynamics.actuated, self.dynamics.nv
        omega = 2.0 * np.pi * bandwidth_hz
        M_aa = self.dynamics.mass_matrix(self.q_bar)[np.ix_(a, a)]
        P = np.zeros((self.n, a.size))
        P[a, np.arange(a.size)] = 1.0
        V = np.zeros_like(P)
        V[nv + a, np.arange(a.size)] = 1.0
        K = (omega**2 * M_aa) @ P.T + (2.0 * damping_ratio * omega * M_aa) @ V.T
        lower, upper = (np.array(bound, dtype=float) for bound in zip(*self.metadata.input_limits))
        return ExperimentFeedback(K, self.equilibrium(np.zeros(self.m)), P, V, lower, upper, sample_time,
                                  f"PD on the actuated joints, K_p = ω²M_aa(q̄), K_d = 2ζωM_aa(q̄), "
                                  f"ω = 2π·{bandwidth_hz:g} Hz, ζ = {damping_ratio:g}")

    def at(self, scales: Mapping[str, float]) -> FlexibleArmSystem:
        current = dict(self.scales)
        for name, scale in scales.items():
            if name not in PARAMETERS:
                raise KeyError(f"system {self.metadata.name!r} has no parameter {name!r} (known: {', '.join(PARAMETERS)})")
            if not scale > 0:
                raise ValueError(f"parameter scale for {name!r} must be > 0, got {scale}")
            current[name] = float(scale)
        dyn, q_bar, limit = _evaluate(self.bench, current.get("mass", 1.0), current.get("damping", 1.0))
        return replace(self, dynamics=dyn, q_bar=q_bar, rk4_limit=limit, scales=tuple(sorted(current.items())),
                       nominal_trim=self._nominal_trim)


def _evaluate(bench: ArmBenchmark, mass: float, damping: float) -> tuple[ArmDynamics, np.ndarray, float]:
    model = bench.model if mass == 1.0 else scaled_inertias(bench.model, mass)
    d = bench.damping.copy()
    d[bench.joint_damping_v] *= damping
    m = bench.actuated.size
    dyn = ArmDynamics(model, bench.stiffness, d, bench.actuated, np.zeros(m), bench.static_free)
    q_bar, trim = trim_torque(dyn, bench.q_pose, bench.layout.rigid_v, bench.layout.elastic_v)
    dyn = ArmDynamics(model, bench.stiffness, d, bench.actuated, trim, bench.static_free)
    x_bar = np.concatenate([q_bar, np.zeros(dyn.nv)])
    eigs = np.linalg.eigvals(dyn.jacobian(x_bar, np.zeros(m)))
    return dyn, q_bar, rk4_step_limit(eigs)


@dataclass(frozen=True)
class ArmOptions:
    """Numbers of a flexible-arm benchmark that are choices, not URDF data (see the plugins)."""

    name: str
    lowest_bending_hz: float
    highest_bending_hz: float
    structural_damping_ratio: float
    sample_time: float
    method: str = "auto"
    substeps: int = 1
    base_damping: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pose: tuple[float, ...] | None = None


PRISMATIC_JOINTS = ("JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned")


def _prismatic(model: pin.Model, joint: str) -> bool:
    """Whether ``joint`` slides (its coordinate in metres) rather than turns (radians)."""
    return model.joints[model.getJointId(joint)].shortname() in PRISMATIC_JOINTS


def build_flexible_arm(spec: RobotSpec, options: ArmOptions) -> FlexibleArmSystem:
    """The benchmark model of ``spec`` (module docstring). Cost: tens of milliseconds."""
    rigid = rigid_model(spec)
    model, layout = split_links(rigid, spec.flexible)
    pose = dict(spec.nominal_pose)
    if options.pose is not None:
        if len(options.pose) != len(spec.actuated):
            raise ValueError(f"pose needs {len(spec.actuated)} values ({', '.join(spec.actuated)}), got {len(options.pose)}")
        pose.update(zip(spec.actuated, options.pose))
    q_pose = layout.embed(pose_vector(rigid, pose))
    bending_hz = log_spaced_frequencies(len(spec.flexible), options.lowest_bending_hz, options.highest_bending_hz)
    k_e, d_e = design_stiffness(model, q_pose, layout.elastic_v, bending_hz, options.structural_damping_ratio)
    stiffness = np.zeros(model.nv)
    stiffness[layout.elastic_v] = k_e
    damping = np.zeros(model.nv)
    damping[layout.elastic_v] = d_e
    actuated = np.array([dof_index(model, j) for j in spec.actuated])
    damping[actuated] = joint_damping(spec, rigid, spec.actuated)
    base = base_indices(model)
    if base.size:
        damping[base] = options.base_damping
    static_free = np.setdiff1d(np.arange(model.nv), base)
    effort = effort_limits(rigid, spec.actuated)
    bench = ArmBenchmark(spec, rigid, model, layout, q_pose, stiffness, damping, actuated, actuated.copy(),
                         static_free, bending_hz, effort)
    dyn, q_bar, limit = _evaluate(bench, 1.0, 1.0)
    x_bar = np.concatenate([q_bar, np.zeros(dyn.nv)])
    tau_dom, tau_fast = time_scales(np.linalg.eigvals(dyn.jacobian(x_bar, np.zeros(actuated.size))))
    m, nv = actuated.size, model.nv
    measured = np.array([dof_index(model, j) for j in spec.outputs])
    p = measured.size
    C = np.zeros((2 * p, 2 * nv))
    C[np.arange(p), measured] = 1.0
    C[p + np.arange(p), nv + measured] = 1.0
    limits = tuple((float(-e - t), float(e - t)) for e, t in zip(effort, dyn.trim))
    n_dof = nv
    meta = SystemMetadata(
        name=options.name, linear=False, origin="ODE", n_states=2 * nv, n_inputs=m, n_outputs=2 * p,
        descriptor=False, sample_time=options.sample_time, dominant_time_constant=tau_dom,
        fastest_time_constant=min(tau_fast, tau_dom), input_limits=limits, objective="regulation",
        description=(f"{spec.description}: {n_dof} DOF ({layout.rigid_v.size} rigid + {layout.elastic_v.size} "
                     f"bending), N = {2 * nv}, m = {m}, p = {2 * p}; clamped bending modes "
                     f"{options.lowest_bending_hz:g}–{options.highest_bending_hz:g} Hz; inputs are efforts minus "
                     "the trim that holds the nominal pose"),
        input_names=tuple(f"{j} effort − trim" for j in spec.actuated),
        output_names=tuple(f"q {j}" for j in spec.outputs) + tuple(f"dq {j}" for j in spec.outputs),
        input_units=tuple("N" if _prismatic(model, j) else "N·m" for j in spec.actuated),
        output_units=(tuple("m" if _prismatic(model, j) else "rad" for j in spec.outputs)
                      + tuple("m/s" if _prismatic(model, j) else "rad/s" for j in spec.outputs)),
        output_rates=tuple((p + i, i) for i in range(p)))
    parameters = (
        PhysicalParameter("mass", float(sum(Y.mass for Y in rigid.inertias)), "kg",
                          "total mass; every link mass and rotational inertia scales with it (M, g ∝ s)", ()),
        PhysicalParameter("damping", float(np.mean(damping[actuated])), "N·m·s/rad",
                          "actuated joints' viscous damping D (mean nominal value; all scale together)", ()),
    )
    info = {"repaired_links": spec.prepared().repaired_links, "rigid_dof": int(layout.rigid_v.size),
            "bending_dof": int(layout.elastic_v.size), "bending_hz": bending_hz.tolist()}
    return FlexibleArmSystem(dyn, bench, meta, C, q_bar, limit, options.method, options.substeps, parameters,
                             info=info)
