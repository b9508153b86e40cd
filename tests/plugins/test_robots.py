"""Robot benchmarks ``panda``, ``tiago`` and ``quadrotor``: contract, physics and cross-checks.

What is compared, exactly:

- rigid vs flexible: at bending angles 0 the split model's generalized gravity torques and
  mass matrix on the rigid coordinates equal the rigid Pinocchio model's (same q, exact up
  to round-off); the trim torque is the split model's gravity at the *statically deflected*
  pose, which differs from the rigid torque only by the deflection;
- bending: each bending DOF's clamped frequency √(kᵢ/Mᵢᵢ(q̄))/2π equals the declared value,
  and the stiffness recovered from the system Jacobian at the trim (−M ∂q̈/∂q − ∂g/∂q)
  is the declared diagonal K;
- damping: dE/dt = −vᵀDv along f(·, 0) and ∂f/∂q̇ moves by −M⁻¹ΔD when D is scaled;
  MuJoCo with the same joint damping agrees with Pinocchio's ABA + (−D q̇);
- MuJoCo vs Pinocchio forward dynamics on random (q, v, τ), rigid, gravity on: ≤ 1e-8;
- the flexible model written to MuJoCo (``mujoco_from_pinocchio``) vs ``ArmDynamics.rhs`` with
  K and D on, nominal and perturbed θ: ≤ 1e-8; its MuJoCo RK4 plant vs Pinocchio's RK4 over
  0.2 s: ≤ 1e-9 of the excursion.
"""

from __future__ import annotations

import importlib.util
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from aurora_flow_plugins.systems.panda import Panda, PandaParams
from aurora_flow_plugins.systems.quadrotor import Quadrotor, QuadrotorParams
from aurora_flow_plugins.systems.tiago import Tiago, TiagoParams

from aurora_flow.testing import parametrize_with_checks


def _have(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


needs_pin = pytest.mark.skipif(not _have("pinocchio"), reason="pinocchio (PyPI 'pin') is not installed")
needs_mujoco = pytest.mark.skipif(not _have("mujoco"), reason="mujoco is not installed")


@parametrize_with_checks([Panda(), Tiago(), Quadrotor()])
def test_robot_plugin_contract(plugin, check):
    check(plugin)


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def panda():
    pytest.importorskip("pinocchio", reason="pinocchio (PyPI 'pin') is not installed")
    return Panda().build(PandaParams())


@pytest.fixture(scope="module")
def tiago():
    pytest.importorskip("pinocchio", reason="pinocchio (PyPI 'pin') is not installed")
    return Tiago().build(TiagoParams())


@pytest.fixture(scope="module")
def quad():
    try:
        return Quadrotor().build(QuadrotorParams())
    except ImportError as exc:  # example-robot-data missing
        pytest.skip(f"example-robot-data is not installed: {exc}")


@pytest.fixture(scope="module", params=["panda", "tiago"])
def arm(request):
    return request.getfixturevalue(request.param)


def _pose(system, seed: int) -> np.ndarray:
    """Random rigid pose within the joint limits, in split-model coordinates (bending 0)."""
    rigid = system.bench.rigid
    lo = np.where(np.isfinite(rigid.lowerPositionLimit), rigid.lowerPositionLimit, -1.0)
    hi = np.where(np.isfinite(rigid.upperPositionLimit), rigid.upperPositionLimit, 1.0)
    q = np.random.default_rng(seed).uniform(np.maximum(lo, -np.pi), np.minimum(hi, np.pi))
    return system.bench.layout.embed(q), q


# --------------------------------------------------------------------------- import hygiene


def test_plugin_modules_and_cli_help_do_not_import_pinocchio_or_mujoco():
    code = ("import sys\n"
            "import aurora_flow_plugins.systems.panda, aurora_flow_plugins.systems.tiago\n"
            "import aurora_flow_plugins.systems.quadrotor\n"
            "import aurora_flow_plugins.systems._arm_system, aurora_flow.algorithms.robots.mujoco_sim\n"
            "from aurora_flow.registry import default_registry\n"
            "default_registry().get('system', 'panda')\n"
            "sys.argv = ['aurora', '--help']\n"
            "from aurora_flow.cli import main\n"
            "try:\n    main()\nexcept SystemExit:\n    pass\n"
            "heavy = [m for m in ('pinocchio', 'mujoco') if m in sys.modules]\n"
            "assert not heavy, heavy\n")
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    out = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]


# --------------------------------------------------------------------------- sizes


def test_sizes_match_the_readings(panda, tiago, quad):
    assert (panda.n, panda.m, panda.p) == (42, 7, 14)
    assert (tiago.n, tiago.m, tiago.p) == (50, 8, 14)
    assert (quad.n, quad.m, quad.p) == (288, 4, 6)
    assert panda.info["rigid_dof"] == 7 and panda.info["bending_dof"] == 14
    assert tiago.info["rigid_dof"] == 11 and tiago.info["bending_dof"] == 14
    for system in (panda, tiago, quad):
        meta = system.metadata
        assert (meta.n_states, meta.n_inputs, meta.n_outputs) == (system.n, system.m, system.p)
        assert all(lo < 0.0 < hi for lo, hi in meta.input_limits)
    # torque limits are the URDF efforts shifted by the trim
    lo, hi = np.array(panda.metadata.input_limits).T
    np.testing.assert_allclose(hi - lo, 2 * np.array([87, 87, 87, 87, 12, 12, 12.0]))
    np.testing.assert_allclose(hi + lo, -2 * panda.dynamics.trim, atol=1e-9)


def test_outputs_select_the_measured_joint_positions_and_rates(panda, tiago):
    for system, joints in ((panda, [f"panda_joint{i}" for i in range(1, 8)]),
                           (tiago, [f"arm_{i}_joint" for i in range(1, 8)])):
        x = np.random.default_rng(3).standard_normal(system.n)
        model, nv = system.dynamics.model, system.dynamics.nv
        idx = [int(model.idx_vs[model.getJointId(j)]) for j in joints]
        np.testing.assert_array_equal(system.output(x), np.concatenate([x[idx], x[nv + np.array(idx)]]))


# --------------------------------------------------------------------------- rigid vs flexible


def test_flexible_gravity_and_inertia_equal_the_rigid_model_at_zero_bending(arm):
    import pinocchio as pin

    rigid, layout = arm.bench.rigid, arm.bench.layout
    rdata = rigid.createData()
    for seed in range(4):
        q_flex, q_rigid = _pose(arm, seed)
        g_rigid = pin.computeGeneralizedGravity(rigid, rdata, q_rigid)
        g_flex = arm.dynamics.gravity(q_flex)
        np.testing.assert_allclose(g_flex[layout.rigid_v], g_rigid, rtol=0, atol=1e-10 * (1 + np.abs(g_rigid).max()))
        M_rigid = pin.crba(rigid, rdata, q_rigid)
        M_flex = arm.dynamics.mass_matrix(q_flex)
        np.testing.assert_allclose(M_flex[np.ix_(layout.rigid_v, layout.rigid_v)], M_rigid, rtol=0, atol=1e-12)
    # the trim holds the statically deflected pose: τ̄ = g_a(q̄), a small change from the rigid torque
    q_rigid = arm.bench.q_pose[layout.rigid_v]
    actuated_rigid = np.searchsorted(layout.rigid_v, arm.bench.actuated)
    g_rigid = pin.computeGeneralizedGravity(rigid, rdata, q_rigid)[actuated_rigid]
    np.testing.assert_allclose(arm.dynamics.trim, arm.dynamics.gravity(arm.q_bar)[arm.bench.actuated], atol=1e-9)
    assert np.abs(arm.dynamics.trim - g_rigid).max() < 0.05 * (1 + np.abs(g_rigid).max())
    deflection = arm.q_bar[layout.elastic_v]
    assert 0 < np.abs(deflection).max() < 0.01  # rad: stiff enough to stay a small-deflection model


def test_bending_frequencies_match_the_declared_stiffness(arm):
    import pinocchio as pin

    layout, dyn = arm.bench.layout, arm.dynamics
    e = layout.elastic_v
    M_pose = dyn.mass_matrix(arm.bench.q_pose)
    clamped = np.sqrt(dyn.stiffness[e] / np.diag(M_pose)[e]) / (2 * np.pi)
    np.testing.assert_allclose(clamped, arm.bench.bending_hz, rtol=1e-12)
    assert arm.bench.bending_hz.min() == pytest.approx(10.0) and arm.bench.bending_hz.max() == pytest.approx(40.0)
    # the stiffness the system's Jacobian carries: at the trim ∂q̈/∂q = −M⁻¹(∂g/∂q + K)
    x_bar = arm.equilibrium(np.zeros(arm.m))
    nv = dyn.nv
    A21 = arm.jacobian(x_bar, np.zeros(arm.m))[nv:, :nv]
    M = dyn.mass_matrix(arm.q_bar)
    G = pin.computeGeneralizedGravityDerivatives(dyn.model, dyn.model.createData(), arm.q_bar)
    K = -M @ A21 - G
    np.testing.assert_allclose(K, np.diag(dyn.stiffness), rtol=0, atol=1e-7 * dyn.stiffness.max())
    # coupled clamped modes from the recovered K agree with the system's report
    from scipy.linalg import eigh

    Gs = 0.5 * (G + G.T)
    w2 = eigh((K + Gs)[np.ix_(e, e)], M[np.ix_(e, e)], eigvals_only=True)
    np.testing.assert_allclose(np.sqrt(w2) / (2 * np.pi), arm.bending_modes(), rtol=1e-6)
    modes = arm.bending_modes()
    assert 5.0 < modes.min() < 10.0
    assert 40.0 < modes.max() < 150.0


# --------------------------------------------------------------------------- damping


def test_energy_rate_is_minus_the_damping_power(arm):
    rng = np.random.default_rng(5)
    x = arm.equilibrium(np.zeros(arm.m)) + np.concatenate([0.02 * rng.standard_normal(arm.dynamics.nv),
                                                           0.5 * rng.standard_normal(arm.dynamics.nv)])
    u = np.zeros(arm.m)
    f = arm.rhs(x, u)
    h = 1e-6
    rate = (arm.dynamics.energy(x + h * f) - arm.dynamics.energy(x - h * f)) / (2 * h)
    v = x[arm.dynamics.nv:]
    power = -float(v @ (arm.dynamics.damping * v))
    assert power < 0
    assert rate == pytest.approx(power, rel=1e-5)


def test_energy_decays_in_a_free_simulation(arm):
    x = arm.equilibrium(np.zeros(arm.m)).copy()
    x[arm.dynamics.nv + arm.bench.actuated] = 0.5  # rad/s on every actuated joint
    stepper = arm.stepper(arm.metadata.sample_time)
    energies = [arm.dynamics.energy(x)]
    for _ in range(100):
        x = stepper.step(x, np.zeros(arm.m))
        energies.append(arm.dynamics.energy(x))
    energies = np.array(energies)
    kinetic0 = energies[0] - arm.dynamics.energy(arm.equilibrium(np.zeros(arm.m)))
    assert kinetic0 > 0 and energies[-1] < energies[0] - 0.1 * kinetic0
    assert np.all(np.diff(energies) <= 1e-6 * kinetic0)  # never gains energy (up to RK4's error)


def test_jacobian_includes_minus_inverse_mass_times_damping(arm):
    rng = np.random.default_rng(7)
    x = arm.equilibrium(np.zeros(arm.m)) + 0.05 * rng.standard_normal(arm.n)
    u = 0.1 * rng.standard_normal(arm.m)
    nv = arm.dynamics.nv
    J1 = arm.jacobian(x, u)
    J2 = arm.at({"damping": 1.2}).jacobian(x, u)
    Minv = np.linalg.inv(arm.dynamics.mass_matrix(x[:nv]))
    dD = np.zeros(nv)
    dD[arm.bench.actuated] = 0.2 * arm.dynamics.damping[arm.bench.actuated]
    np.testing.assert_allclose(J2[nv:, nv:] - J1[nv:, nv:], -Minv * dD[None, :], atol=1e-8 * np.abs(Minv).max())
    np.testing.assert_array_equal(J2[:, :nv][:nv], J1[:, :nv][:nv])


@needs_mujoco
def test_damping_term_matches_mujoco_joint_damping(arm):
    import mujoco
    import pinocchio as pin

    from aurora_flow.algorithms.robots.mujoco_sim import build_mujoco_model, dof_permutation, mujoco_acceleration

    rigid = arm.bench.rigid
    mj = build_mujoco_model(arm.bench.spec)
    perm = dof_permutation(mj, rigid)
    damping = arm.dynamics.damping[arm.bench.layout.rigid_v]
    mj.dof_damping[perm] = damping
    data = mujoco.MjData(mj)
    pdata = rigid.createData()
    rng = np.random.default_rng(11)
    _, q = _pose(arm, 2)
    v, tau = rng.standard_normal(rigid.nv), 3 * rng.standard_normal(rigid.nv)
    a_pin = pin.aba(rigid, pdata, q, v, tau - damping * v)
    a_mj = mujoco_acceleration(mj, data, perm, q, v, tau)
    assert np.linalg.norm(a_mj - a_pin) <= 1e-8 * np.linalg.norm(a_pin)
    assert np.linalg.norm(pin.aba(rigid, pdata, q, v, tau) - a_pin) > 1e-3 * np.linalg.norm(a_pin)


# --------------------------------------------------------------------------- equilibria


def test_arm_equilibrium_for_a_held_torque_offset(panda):
    u = np.zeros(7)
    u[1], u[3] = 1.5, -2.0  # shoulder and elbow: gravity can balance these
    x = panda.equilibrium(u)
    assert np.abs(panda.rhs(x, u)).max() < 1e-8
    assert np.abs(x[7 + 14:]).max() == 0.0
    assert 1e-4 < np.abs(x[:21] - panda.q_bar).max() < 0.5
    u1 = np.zeros(7)
    u1[0] = 1.0  # joint 1 turns about the vertical: no pose balances a torque on it
    with pytest.raises(ValueError, match="no static equilibrium"):
        panda.equilibrium(u1)


def test_perturbed_arms_keep_their_trim(arm):
    for scales in ({"mass": 0.8}, {"mass": 1.2, "damping": 0.8}):
        moved = arm.at(scales)
        x = moved.equilibrium(np.zeros(arm.m))
        assert np.abs(moved.rhs(x, np.zeros(arm.m))).max() < 1e-8
        np.testing.assert_array_equal(x[arm.bench.layout.rigid_v], arm.bench.q_pose[arm.bench.layout.rigid_v])
    heavy = arm.at({"mass": 1.2})
    assert heavy.bending_modes().max() < arm.bending_modes().max()  # K fixed, M × 1.2: frequencies / √1.2


def test_a_perturbed_robot_is_driven_through_the_nominal_actuator_interface(arm, quad):
    """The model at θ takes inputs about its own trim; the scenario plant receives them about
    the nominal one: effort = τ̄(θ₀) + u. So u = trim_shift() holds the perturbed robot, u = 0
    lets a heavier arm sag and a weaker quadrotor sink, and θ₀ has no shift."""
    from aurora_flow.stages.plant import NominalInterface, scenario_stepper

    assert not np.any(arm.trim_shift()) and not np.any(quad.trim_shift())
    assert not isinstance(scenario_stepper(arm, 0.0002), NominalInterface)
    for system, scales in ((arm, {"mass": 1.2}), (quad, {"rotor_thrust": 0.8}), (quad, {"payload_mass": 1.2})):
        moved = system.at(scales)
        shift = moved.trim_shift()
        assert np.abs(shift).max() > 1e-6
        x = moved.equilibrium(np.zeros(system.m))
        held = scenario_stepper(moved, system.metadata.sample_time)
        assert isinstance(held, NominalInterface)
        np.testing.assert_allclose(held.step(x, shift), moved.stepper(system.metadata.sample_time).step(x, np.zeros(system.m)),
                                   rtol=0, atol=1e-12)
        assert np.abs(moved.rhs(x, -shift)).max() > 1e-3  # u = 0 through the nominal interface: not a rest point
        assert not np.any(moved.at({k: 1.0 for k in scales}).trim_shift())
    np.testing.assert_allclose(arm.at({"mass": 1.2}).trim_shift(), arm.at({"mass": 1.2}).dynamics.trim - arm.dynamics.trim)
    assert not np.any(arm.at({"damping": 1.2}).trim_shift())  # damping does not load the trim


def test_quadrotor_hovers_with_the_cord_hanging(quad):
    x = quad.equilibrium(np.zeros(4))
    f = quad.rhs(x, np.zeros(4))
    assert np.abs(f).max() < 1e-6  # m/s², rad/s²: round-off of the stretched cord
    model = quad.model
    K = model.nodes
    nodes = x[12:12 + 3 * K].reshape(K, 3)
    attach = model.attachment
    np.testing.assert_allclose(nodes[:, :2], np.tile(attach[:2], (K, 1)), atol=1e-15)
    segments = -np.diff(np.concatenate([[attach[2]], nodes[:, 2]]))
    below = np.cumsum(model.node_mass[::-1])[::-1]
    np.testing.assert_allclose(segments, model.rest_length + 9.81 * below / model.k_s, rtol=1e-12)
    assert np.all(segments > model.rest_length)
    thrust = model.allocation() @ model.trim
    assert thrust[0] == pytest.approx(model.total_mass * 9.81, rel=1e-12)
    np.testing.assert_allclose(thrust[1:], 0.0, atol=1e-12)
    # at other parameter values u = 0 still hovers, and a constant non-trim input has no equilibrium
    for scales in ({"payload_mass": 1.2}, {"rotor_thrust": 0.8, "rotor_drag": 1.2}):
        moved = quad.at(scales)
        assert np.abs(moved.rhs(moved.equilibrium(np.zeros(4)), np.zeros(4))).max() < 1e-6
    with pytest.raises(ValueError, match="hover"):
        quad.equilibrium(np.full(4, 0.01))
    stepper = quad.stepper(quad.metadata.sample_time)
    y = x.copy()
    for _ in range(20):
        y = stepper.step(y, np.zeros(4))
    assert np.abs(y - x).max() < 1e-10


def test_quadrotor_parameters_act_where_declared(quad):
    x = quad.equilibrium(np.zeros(4))
    u = np.array([0.02, 0.0, 0.0, 0.0])
    base = quad.rhs(x, u)
    thrust = quad.at({"rotor_thrust": 1.2}).rhs(x, u)
    assert thrust[8] > base[8]  # more lift per unit command
    drag = quad.at({"rotor_drag": 1.2}).rhs(x, u)
    assert abs(drag[11]) > abs(base[11])  # more yaw torque per unit command
    np.testing.assert_allclose(drag[9:11], base[9:11], rtol=1e-12)


# --------------------------------------------------------------------------- Jacobians


def _directional_errors(system, x, u, blocks, seed=0):
    J = system.jacobian(x, u)
    rng = np.random.default_rng(seed)
    errors = []
    for block in blocks:
        d = np.zeros(system.n)
        d[block] = rng.standard_normal(d[block].size)
        eps = 1e-6 / np.linalg.norm(d)
        fd = (system.rhs(x + eps * d, u) - system.rhs(x - eps * d, u)) / (2 * eps)
        errors.append(np.linalg.norm(J @ d - fd) / max(np.linalg.norm(fd), 1e-12))
    B = np.asarray(system.input_jacobian(x, u))
    fdB = np.column_stack([(system.rhs(x, u + 1e-6 * e) - system.rhs(x, u - 1e-6 * e)) / 2e-6 for e in np.eye(system.m)])
    errors.append(np.linalg.norm(B - fdB) / np.linalg.norm(fdB))
    return errors


def test_arm_jacobians_match_finite_differences(arm):
    rng = np.random.default_rng(13)
    nv = arm.dynamics.nv
    x = arm.equilibrium(np.zeros(arm.m)) + np.concatenate([0.2 * rng.standard_normal(nv), rng.standard_normal(nv)])
    u = rng.standard_normal(arm.m)
    e, r = arm.bench.layout.elastic_v, arm.bench.layout.rigid_v
    blocks = [r, e, nv + r, nv + e]
    assert max(_directional_errors(arm, x, u, blocks)) < 1e-6


def test_quadrotor_jacobians_match_finite_differences(quad):
    rng = np.random.default_rng(17)
    K = quad.model.nodes
    blocks = [slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 12 + 3 * K), slice(12 + 3 * K, quad.n)]
    for phi in ([0.0, 0.0, 0.0], [1e-6, 0.0, 0.0], [2.0, -1.5, 1.0]):  # level, tiny, beyond a half turn
        x = quad.equilibrium(np.zeros(4)) + 0.01 * rng.standard_normal(quad.n)
        x[3:6] = phi
        x[6:12] = rng.standard_normal(6)
        assert max(_directional_errors(quad, x, 0.05 * rng.standard_normal(4), blocks)) < 1e-5


def test_rotation_vector_kinematics():
    from aurora_flow.algorithms.robots.rotations import exp_so3, hat, right_jacobian, right_jacobian_inv

    rng = np.random.default_rng(19)
    for theta in (1e-7, 0.3, 2.5, 5.5):
        phi = rng.standard_normal(3)
        phi *= theta / np.linalg.norm(phi)
        np.testing.assert_allclose(right_jacobian(phi) @ right_jacobian_inv(phi), np.eye(3), atol=1e-10)
        w = rng.standard_normal(3)
        h = 1e-6
        R = exp_so3(phi)
        dR = (exp_so3(phi + h * right_jacobian_inv(phi) @ w) - exp_so3(phi - h * right_jacobian_inv(phi) @ w)) / (2 * h)
        np.testing.assert_allclose(dR, R @ hat(w), atol=1e-6)  # Ṙ = R[ω]× with φ̇ = J_r⁻¹ω


# --------------------------------------------------------------------------- integrators


def _bounded(system, h, duration, x0):
    from aurora_flow.algorithms.robots.integrators import RK4Stepper

    stepper = RK4Stepper(system.rhs, system.n, system.m, h, 1)
    x, xb = x0.copy(), system.equilibrium(np.zeros(system.m))
    for _ in range(int(duration / h)):
        x = stepper.step(x, np.zeros(system.m))
        if not np.all(np.isfinite(x)) or np.linalg.norm(x - xb) > 1e3 * np.linalg.norm(x0 - xb):
            return False
    return True


@pytest.mark.parametrize("name, duration", [("panda", 0.3), ("tiago", 0.3), ("quadrotor", 0.05)])
def test_measured_rk4_step_limit_brackets_explicit_blow_up(request, name, duration):
    from aurora_flow.algorithms.robots.spectrum import rk4_step_limit

    system = request.getfixturevalue("quad" if name == "quadrotor" else name)
    xb = system.equilibrium(np.zeros(system.m))
    J = system.jacobian(xb, np.zeros(system.m))
    limit = rk4_step_limit(np.linalg.eigvals(J.toarray() if hasattr(J, "toarray") else J))
    # 1e-6: small against the cord's static stretch (9e-5 m per segment), so every segment stays taut
    x0 = xb + 1e-6 * np.random.default_rng(0).standard_normal(system.n)
    assert _bounded(system, 0.95 * limit, duration, x0)
    assert not _bounded(system, 1.05 * limit, duration, x0)


def test_default_integrators_follow_the_measured_limits(panda, tiago, quad):
    assert panda.rk4_limit == pytest.approx(2.65e-3, rel=0.05) and panda.stepper(1e-3).method == "rk4"
    assert tiago.rk4_limit == pytest.approx(2.06e-3, rel=0.05) and tiago.stepper(1e-3).method == "rk4"
    assert tiago.stepper(2e-3).method == "sdirk2" and quad.stepper(5e-3).method == "sdirk2"
    assert panda.stepper(5e-3, "rk4").method == "rk4" and panda.stepper(5e-3, "ros2").method == "ros2"


def _prbs_errors(system, stepper, sample_time, samples, amplitude, reference_substeps):
    from aurora_flow.algorithms.robots.integrators import RK4Stepper

    rng = np.random.default_rng(0)
    U = np.repeat(rng.choice([-amplitude, amplitude], size=(samples // 5 + 1, system.m)), 5, axis=0)[:samples]
    reference = RK4Stepper(system.rhs, system.n, system.m, sample_time, reference_substeps)
    x = xr = system.equilibrium(np.zeros(system.m))
    y0, worst = system.output(x), 0.0
    excursion = 0.0
    for u in U:
        x, xr = stepper.step(x, u), reference.step(xr, u)
        worst = max(worst, float(np.abs(system.output(x) - system.output(xr)).max()))
        excursion = max(excursion, float(np.abs(system.output(xr) - y0).max()))
    return worst, excursion


def test_sdirk2_tracks_a_fine_rk4_reference_on_the_flexible_arm(tiago):
    from aurora_flow.algorithms.robots.integrators import SDIRK2Stepper

    stepper = SDIRK2Stepper(tiago.rhs, tiago.jacobian, tiago.n, 8, 1e-3)
    worst, excursion = _prbs_errors(tiago, stepper, 1e-3, 150, 2.0, 10)
    assert excursion > 1.0 and worst < 0.1 * excursion


def test_sdirk2_flies_the_quadrotor_through_a_slack_cord(quad):
    """A roll flip: the vehicle tilts past 90°, its thrust no longer carries the payload, the
    cord goes slack and snaps taut again; SDIRK2 at the 5 ms sample follows RK4 at 50 µs."""
    from aurora_flow.algorithms.robots.integrators import RK4Stepper

    x = xr = quad.equilibrium(np.zeros(4))
    flip = np.array([-0.3, 0.3, 0.3, -0.3])  # roll torque, same total thrust
    stepper, reference = quad.stepper(5e-3), RK4Stepper(quad.rhs, quad.n, 4, 5e-3, 100)
    slack = False
    for k in range(56):
        u = flip if k < 40 else np.zeros(4)
        x, xr = stepper.step(x, u), reference.step(xr, u)
        p, phi, v, w, c, cw = quad.model._unpack(xr)
        from aurora_flow.algorithms.robots.rotations import exp_so3

        slack |= bool(np.any(quad.model._segments(p, exp_so3(phi), v, w, c, cw)[3] == 0.0))
    assert slack and np.linalg.norm(xr[3:6]) > 2.0  # past 90° of roll, some segment slack
    assert np.abs(quad.output(x) - quad.output(xr)).max() < 1e-3
    assert stepper.halvings > 0  # the snap needed shorter steps


# --------------------------------------------------------------------------- MuJoCo


@needs_mujoco
def test_mujoco_and_pinocchio_forward_dynamics_agree(arm):
    from aurora_flow.algorithms.robots.mujoco_sim import forward_dynamics_gap

    assert forward_dynamics_gap(arm.bench.spec, arm.bench.rigid, samples=30) <= 1e-8


@needs_mujoco
def test_tiago_antenna_inertias_are_repaired_for_mujoco(tiago, panda):
    assert tiago.info["repaired_links"] == ("base_antenna_left_link", "base_antenna_right_link")
    assert panda.info["repaired_links"] == ()
    from aurora_flow.algorithms.robots.urdf import physical_inertia

    shipped = np.array([[2.371e-8, 6.119e-8, 1.179e-8], [6.119e-8, 2.833e-8, 7.74e-9], [1.179e-8, 7.74e-9, 3.849e-8]])
    assert not physical_inertia(shipped) and physical_inertia(np.diag(np.diag(shipped)))


@needs_mujoco
def test_mujoco_rigid_plant_matches_a_pinocchio_rigid_simulation(panda):
    from aurora_flow.algorithms.robots.arm import ArmDynamics
    from aurora_flow.algorithms.robots.integrators import RK4Stepper

    plant = panda.rigid_stepper(1e-3)
    rigid = panda.bench.rigid
    rigid_dyn = ArmDynamics(rigid, np.zeros(rigid.nv), panda.dynamics.damping[panda.bench.layout.rigid_v],
                            plant.actuated, plant.trim, np.arange(rigid.nv))
    reference = RK4Stepper(rigid_dyn.rhs, 14, 7, 1e-3)
    x = np.concatenate([panda.bench.q_pose[panda.bench.layout.rigid_v], np.zeros(7)])
    u = np.array([0.0, 3.0, 0.0, -3.0, 0.5, 0.5, 0.2])
    xm, xp = x.copy(), x.copy()
    for _ in range(200):
        xm, xp = plant.step(xm, u), reference.step(xp, u)
    assert np.abs(xm - x).max() > 0.05
    assert np.abs(xm - xp).max() < 1e-8
    y = plant.step(x, np.zeros(7))
    assert np.abs(y - x).max() < 1e-12  # the rigid trim holds the pose in MuJoCo too


@needs_mujoco
@pytest.mark.parametrize("scales", [{}, {"mass": 1.2, "damping": 0.8}], ids=["nominal", "perturbed"])
def test_mujoco_flexible_model_forward_dynamics_match_pinocchio(arm, scales):
    """The MJCF written from the split model: q̈ on 50 random (rigid q within the limits, bending
    angles q̄_e + N(0, 1e-6), v ~ N(0, 1), u ~ N(0, 1)) against ArmDynamics.rhs, K and D on."""
    import mujoco

    from aurora_flow.algorithms.robots.mujoco_sim import dof_permutation, mujoco_acceleration, mujoco_from_pinocchio

    system = arm.at(scales) if scales else arm
    dyn, elastic = system.dynamics, system.bench.layout.elastic_v
    mj = mujoco_from_pinocchio(dyn.model, dyn.stiffness, dyn.damping)
    perm = dof_permutation(mj, dyn.model)
    np.testing.assert_array_equal(perm, np.arange(dyn.nv))  # written depth-first in Pinocchio's order
    assert mj.body_mass.sum() == pytest.approx(scales.get("mass", 1.0) * sum(Y.mass for Y in arm.bench.model.inertias))
    data = mujoco.MjData(mj)
    rng = np.random.default_rng(23)
    worst = 0.0
    for k in range(50):
        q = _pose(system, 100 + k)[0]
        q[elastic] = system.q_bar[elastic] + 1e-3 * rng.standard_normal(elastic.size)
        v, u = rng.standard_normal(dyn.nv), rng.standard_normal(dyn.m)
        tau = np.zeros(dyn.nv)
        tau[dyn.actuated] = dyn.trim + u
        a_pin = dyn.rhs(np.concatenate([q, v]), u)[dyn.nv:]
        a_mj = mujoco_acceleration(mj, data, perm, q, v, tau)
        worst = max(worst, float(np.linalg.norm(a_mj - a_pin) / np.linalg.norm(a_pin)))
    assert worst <= 1e-8
    passive = dyn.stiffness * q + dyn.damping * v  # springs at rest at q = 0, dampers on every dof
    np.testing.assert_allclose(data.qfrc_passive[perm], -passive, rtol=1e-12, atol=1e-12 * np.abs(passive).max())


@needs_mujoco
def test_mujoco_writer_reproduces_any_tree_of_single_dof_joints():
    """Random placements and inertias, aligned and unaligned axes, hinges and slides, massless
    bodies lending their joint to a rotated child, a branch added out of depth-first order."""
    pin = pytest.importorskip("pinocchio", reason="pinocchio (PyPI 'pin') is not installed")
    import mujoco

    from aurora_flow.algorithms.robots.mujoco_sim import dof_permutation, mujoco_acceleration, mujoco_from_pinocchio

    rng = np.random.default_rng(5)
    pin.seed(5)

    def unit():
        a = rng.standard_normal(3)
        return a / np.linalg.norm(a)

    def body():
        ellipsoid = pin.Inertia.FromEllipsoid(rng.uniform(0.5, 2.0), *rng.uniform(0.05, 0.3, 3))
        return pin.SE3(pin.exp3(rng.standard_normal(3)), 0.2 * rng.standard_normal(3)).act(ellipsoid)

    tree = [(pin.JointModelRX(), 0, True), (pin.JointModelPrismaticUnaligned(unit()), 1, False),
            (pin.JointModelRY(), 1, True), (pin.JointModelRevoluteUnaligned(unit()), 2, True),
            (pin.JointModelRevoluteUnaligned(unit()), 3, False), (pin.JointModelPZ(), 5, False),
            (pin.JointModelRZ(), 6, True)]  # (joint, parent, has mass)
    model = pin.Model()
    for k, (joint, parent, massive) in enumerate(tree):
        jid = model.addJoint(parent, joint, pin.SE3.Random(), f"j{k}")
        model.appendBodyToJoint(jid, body() if massive else pin.Inertia.Zero(), pin.SE3.Identity())
    K, D = rng.uniform(0.0, 50.0, model.nv), rng.uniform(0.0, 2.0, model.nv)
    mj = mujoco_from_pinocchio(model, K, D)
    perm = dof_permutation(mj, model)
    assert mj.nbody == 5 and np.any(perm != np.arange(model.nv))  # world + 4 massive bodies, reordered dofs
    data, pdata = mujoco.MjData(mj), model.createData()
    for _ in range(10):
        q, v, tau = rng.standard_normal((3, model.nv))
        a_pin = pin.aba(model, pdata, q, v, tau - K * q - D * v)
        a_mj = mujoco_acceleration(mj, data, perm, q, v, tau)
        assert np.linalg.norm(a_mj - a_pin) <= 1e-10 * np.linalg.norm(a_pin)
    ball = pin.Model()
    ball.appendBodyToJoint(ball.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball"), body(),
                           pin.SE3.Identity())
    with pytest.raises(ValueError, match="not a 1-DOF revolute or prismatic"):
        mujoco_from_pinocchio(ball, np.zeros(3), np.zeros(3))


@needs_mujoco
def test_mujoco_flexible_plant_matches_the_pinocchio_rk4_simulation(panda):
    plant, reference = panda.stepper(1e-3, "mujoco"), panda.stepper(1e-3, "rk4")
    assert plant.substeps == reference.substeps == 1
    x = xm = xp = panda.equilibrium(np.zeros(7))
    t = 1e-3 * np.arange(200)
    U = 0.5 * np.sin(2 * np.pi * np.outer(t, np.linspace(1.0, 3.0, 7)))  # N·m, 1–3 Hz
    excursion = gap = 0.0
    for u in U:
        xm, xp = plant.step(xm, u), reference.step(xp, u)
        excursion, gap = max(excursion, np.abs(xp - x).max()), max(gap, np.abs(xm - xp).max())
    assert excursion > 0.1  # rad/s
    assert gap <= 1e-9 * excursion  # measured 1e-15 rad/s, round-off
    assert np.abs(plant.step(x, np.zeros(7)) - x).max() < 1e-9  # the flexible trim holds the deflected pose


@needs_mujoco
def test_mujoco_is_a_stepper_method_of_the_arms(tiago, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its instability warning to MUJOCO_LOG.TXT in the working directory
    plant = tiago.stepper(1e-3, "mujoco")
    assert plant.method == tiago.integrator_for(1e-3, "mujoco") == "mujoco"
    assert (plant.n, plant.m, plant.Ts, plant.substeps) == (tiago.n, tiago.m, 1e-3, 1)
    assert tiago.stepper(4e-3, "mujoco").substeps == 4  # each substep within ½ h* = 1.03 ms
    with pytest.raises(ValueError, match="auto, rk4, ros2, sdirk2, mujoco"):
        tiago.stepper(1e-3, "euler")
    x = tiago.equilibrium(np.zeros(tiago.m))
    with pytest.raises(FloatingPointError):  # MuJoCo would reset to q = 0 and carry on
        plant.step(np.full(tiago.n, np.nan), np.zeros(tiago.m))
    assert np.abs(plant.step(x, np.zeros(tiago.m)) - x).max() < 1e-9


# --------------------------------------------------------------------------- pickling


def test_perturbed_systems_pickle_exactly(panda, quad):
    for system in (panda.at({"mass": 1.2}), quad.at({"payload_mass": 0.8})):
        x = system.equilibrium(np.zeros(system.m)) + 0.01
        u = 0.01 * np.ones(system.m)
        again = pickle.loads(pickle.dumps(system))
        np.testing.assert_array_equal(again.rhs(x, u), system.rhs(x, u))
        assert again.scales == system.scales


class _TrackingPD:
    """The arm's experiment PD as a policy tracking r(t) = 0.05 sin(2π t) on every joint (full state)."""

    def __init__(self, feedback):
        self.feedback = feedback
        self.state_estimate = np.zeros(0)

    def reset(self, y0, x0=None):
        pass

    def step(self, y, y_ref, x=None, *, t=0.0):
        r = np.full(self.feedback.K.shape[0], 0.05 * np.sin(2 * np.pi * t))
        return self.feedback.input(self.feedback.K @ (self.feedback.P @ r), x)


@needs_pin
@needs_mujoco
def test_evaluation_runs_on_the_simulator_the_pipeline_chooses(panda):
    from aurora_flow.pipeline import parse_pipeline
    from aurora_flow.stages.central import assemble
    from aurora_flow.stages.runner import run, scenario_signals

    text = (Path(__file__).resolve().parents[2] / "pipelines" / "panda.yaml").read_text()
    pipeline = parse_pipeline(text.replace("evaluation:\n", "evaluation:\n  simulator: mujoco\n", 1))
    config = assemble(pipeline).graph.nodes["evaluation[nominal]"]["node"].config
    assert config["simulation_method"] == "mujoco"
    Ts = 0.001
    results = {}
    for simulator in ("auto", "mujoco"):
        signals = scenario_signals(dict(config, simulation_method=simulator, duration=0.2), panda, Ts)
        results[simulator] = run(signals, _TrackingPD(panda.experiment_feedback(1.5, 1.0, Ts)), oracle_state=True)
    excursion = np.abs(results["auto"].Y).max()
    assert excursion > 0.01
    assert np.abs(results["mujoco"].Y - results["auto"].Y).max() < 1e-9 * excursion
