"""``cascaded_mpc``: the joint PD is decoupled by G⁺, the planner's model is the inner loop lifted
over T_o, the runtime law is the one its verification matrices describe, the loop is offset-free
on its own ROM, and the command box holds (the rules in the plugin's docstring).

The designs run on :func:`aurora_flow.testing.tiny_lagrangian` (the rigid Panda ROM at 1 ms,
``requires = "lagrangian"``), whose outputs are 7 joint angles and their rates.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from aurora_flow_plugins.controllers.cascaded_mpc import (
    CascadedMPC,
    CascadedMPCParams,
    joint_pairs,
    outer_decimation,
)

from aurora_flow import testing
from aurora_flow.algorithms.discretization import held_over
from aurora_flow.contracts import SystemMetadata

pytest.importorskip("pinocchio")


@pytest.fixture(scope="module")
def fixture():
    return testing.tiny_lagrangian()


def _design(fixture, **params):
    system, data, rom = fixture
    return CascadedMPC().design(rom, data, system.metadata, CascadedMPCParams(**params))


def _plant(fixture):
    """The ROM linearized where the designs are (the trim the fixture's data start from)."""
    system, data, rom = fixture
    return rom.linearize(rom.project(data.train.X[:, 0]), np.zeros(system.m))


def _run(ctrl, plant, y_ref_dev, steps, input_offset=None):
    """The policy on the linearized ROM (y = C_r r + y_op); returns Y (steps, p), U, Q_c."""
    policy = ctrl.policy()
    policy.reset(ctrl.y_op)
    r = np.zeros(plant.Ad.shape[0])
    Y, U, Q_c = [], [], []
    for _ in range(steps):
        y = ctrl.Cr @ r + ctrl.y_op
        u = policy.step(y, ctrl.y_op + y_ref_dev)
        Y.append(y - ctrl.y_op)
        U.append(u)
        Q_c.append(policy.q_c.copy())
        r = plant.Ad @ r + plant.Bd @ (u if input_offset is None else u + input_offset)
    return np.array(Y), np.array(U), np.array(Q_c)


def test_contract_kit_passes():
    assert testing.check_plugin(CascadedMPC()) == []


def test_inner_pd_is_decoupled_by_the_rom_inertia(fixture):
    """G F = I on the joints: one sample of u = F a accelerates the rates by a·T_s."""
    ctrl = _design(fixture)
    system, _, _ = fixture
    positions, rates = joint_pairs(system.metadata)
    omega = 2 * math.pi * 2.0
    F = ctrl.F_ref / omega**2
    G = ctrl.Cr[rates] @ _plant(fixture).Bd / ctrl.sample_time
    assert np.allclose(G @ F, np.eye(rates.size), atol=1e-9)
    S_q, S_v = np.eye(ctrl.Cr.shape[0])[positions], np.eye(ctrl.Cr.shape[0])[rates]
    assert np.allclose(ctrl.F_y, F @ (omega**2 * S_q + 2 * omega * S_v))


def test_held_over_is_d_steps_with_the_command_held():
    rng = np.random.default_rng(3)
    A, B = 0.3 * rng.standard_normal((5, 5)), rng.standard_normal((5, 2))
    x0, v = rng.standard_normal(5), rng.standard_normal(2)
    x = x0.copy()
    for _ in range(7):
        x = A @ x + B @ v
    A_D, B_D = held_over(A, B, 7)
    assert np.allclose(A_D @ x0 + B_D @ v, x)


def test_planner_model_is_the_inner_loop_lifted_over_the_outer_period(fixture):
    ctrl = _design(fixture, outer_period=0.005)
    assert ctrl.decimation == 5
    g = ctrl.model  # s = [z; d], z = Zᵀ r, d on the joint accelerations, held over the period
    Z, k, n_q = g.Z, g.order, ctrl.F_ref.shape[1]
    plant = _plant(fixture)
    A_cl = plant.Ad - plant.Bd @ ctrl.F_y @ ctrl.Cr
    F = ctrl.F_ref / (2 * math.pi * 2.0) ** 2
    A_D, B_D = held_over(Z.T @ A_cl @ Z, Z.T @ np.hstack([plant.Bd @ ctrl.F_ref, plant.Bd @ F]), 5)
    assert np.allclose(g.A_lifted[:k, :k], A_D) and np.allclose(g.B_lifted[:k], B_D[:, :n_q])
    assert np.allclose(g.A_lifted[:k, k:], B_D[:, n_q:]) and np.allclose(g.A_lifted[k:, k:], np.eye(n_q))


def test_outer_period_must_be_a_multiple_of_the_sample_time():
    assert outer_decimation(None, 2e-4) == 50
    assert outer_decimation(None, 0.02) == 1
    assert outer_decimation(0.004, 1e-3) == 4
    with pytest.raises(ValueError, match="not a multiple"):
        outer_decimation(0.0025, 1e-3)
    with pytest.raises(ValueError, match="not a multiple"):
        outer_decimation(5e-4, 1e-3)


def test_a_system_without_joint_rate_pairs_is_refused():
    meta = SystemMetadata(name="plain", linear=True, origin="ODE", n_states=2, n_inputs=1, n_outputs=1,
                          descriptor=False, sample_time=0.01, dominant_time_constant=1.0, fastest_time_constant=0.1)
    with pytest.raises(ValueError, match="output_rates"):
        joint_pairs(meta)


def test_runtime_law_is_the_verified_compensator_when_the_planner_is_unconstrained(fixture):
    """Planning every sample (T_o = T_s) with Nc = Np, the unconstrained QP's first move is the
    LQR law of its terminal cost: the policy's u is compensator_state_space's q_c through the
    joint PD, step by step."""
    ctrl = _design(fixture, outer_period=1e-3, horizon=12, control_horizon=12)
    A_K, B_K, C_K, D_K = ctrl.compensator_state_space()
    policy = ctrl.policy()
    policy.reset(ctrl.y_op)
    rng = np.random.default_rng(0)
    xi = np.zeros(A_K.shape[0])
    for _ in range(15):
        dy = 1e-3 * rng.standard_normal(ctrl.Cr.shape[0])
        u = policy.step(ctrl.y_op + dy, ctrl.y_op)
        F_ref, F_y = ctrl.inner_loop()
        u_lti = F_ref @ (C_K @ xi + D_K @ dy) - F_y @ dy
        xi = A_K @ xi + B_K @ dy
        assert np.allclose(u, u_lti, rtol=1e-6, atol=1e-9 * max(1.0, np.abs(u_lti).max()))


def test_verification_loop_is_the_closed_loop_of_rom_and_compensator(fixture):
    """Closing loop_state_space (u = −C_L x_L) gives the regulator's eigenvalues (separation)."""
    ctrl = _design(fixture)
    AL, BL, CL, _ = ctrl.loop_state_space()
    closed = np.linalg.eigvals(AL - BL @ CL)
    regulator = np.linalg.eigvals(ctrl.closed_loop_matrix())
    assert max(abs(closed)) < 1.0
    assert all(np.min(abs(closed - lam)) < 1e-6 for lam in regulator)


def test_tracks_a_joint_step_offset_free_on_its_rom_under_an_input_offset(fixture):
    """A constant torque error (a wrong trim) is absorbed by the disturbance estimate (sized in
    rad/s² here: the fixture's data is the trim alone, so there is no training RMS to scale by)."""
    ctrl = _design(fixture, outer_period=0.01, horizon=30, disturbance_noise=1.0)
    system, _, _ = fixture
    positions, _ = joint_pairs(system.metadata)
    ref = np.zeros(ctrl.Cr.shape[0])
    ref[positions] = 0.05
    offset = 0.1 * np.ones(ctrl.F_ref.shape[0])  # N·m on every joint (the light wrist joint feels it most)
    Y, _, _ = _run(ctrl, _plant(fixture), ref, 12000, input_offset=offset)
    assert np.max(np.abs(Y[-200:, positions] - 0.05)) < 1e-3
    assert np.max(np.abs(Y[2000, positions] - 0.05)) > 1e-3  # the offset did displace the joints first
    free, _, _ = _run(ctrl, _plant(fixture), ref, 12000)
    assert np.max(np.abs(free[-200:, positions] - 0.05)) < 1e-4


def test_command_box_holds_on_every_plan(fixture):
    ctrl = _design(fixture, command_limit=0.02)
    system, _, _ = fixture
    positions, _ = joint_pairs(system.metadata)
    ref = np.zeros(ctrl.Cr.shape[0])
    ref[positions] = 0.05
    Y, _, Q_c = _run(ctrl, _plant(fixture), ref, 1500)
    assert np.max(np.abs(Q_c)) <= 0.02 + 1e-6
    assert np.max(np.abs(Q_c)) > 0.019  # the box is active: the reference lies beyond it
    assert np.all(np.isfinite(Y))


def test_planner_runs_once_per_outer_period(fixture):
    ctrl = _design(fixture, outer_period=0.01)
    policy = ctrl.policy()
    policy.reset(ctrl.y_op)
    for _ in range(95):
        policy.step(ctrl.y_op, ctrl.y_op)
    assert policy.stats()["solves"] == 10
    assert ctrl.summary()["outer_period"] == pytest.approx(0.01)


def test_targets_preview_a_moving_reference_along_its_rates(fixture):
    """A reference whose rate outputs are nonzero moves the position targets by T_o·rate per
    planner step, leads the commands by 2ζ/ω·rate, and matches the rate outputs too; a constant
    one gives the equilibrium targets at every step."""
    ctrl = _design(fixture, outer_period=0.01, horizon=5, control_horizon=5)
    system, _, _ = fixture
    positions, rates = joint_pairs(system.metadata)
    g, k, p = ctrl.model, ctrl.model.order, ctrl.Cr.shape[0]
    d_hat = np.zeros(positions.size)
    still = np.zeros(p)
    still[positions] = 0.05
    s_ss, q_ss = ctrl.targets(still, d_hat)
    assert np.allclose(s_ss[:, :k], np.tile(g.T_z @ still, (5, 1)), atol=1e-12)
    assert np.allclose(q_ss, np.tile(g.T_q @ still, (5, 1)), atol=1e-12)
    moving = still.copy()
    moving[rates] = 0.2  # rad/s
    s_ss, q_ss = ctrl.targets(moving, d_hat)
    outputs = s_ss[:, :k] @ g.C[:, :k].T
    steps = 0.01 * np.arange(1, 6)
    assert np.allclose(outputs[:, positions], 0.05 + 0.2 * steps[:, None], atol=1e-9)
    assert np.allclose(outputs[:, rates], 0.2, atol=1e-6)
    lead = 2 * 1.0 / (2 * math.pi * 2.0) * 0.2
    assert np.allclose(q_ss[0], g.T_q @ moving + lead, atol=1e-12)


def test_preview_of_the_reference_rate_removes_most_of_the_ramp_lag(fixture):
    """On its own ROM, a ramp of every joint is followed with less lag when the planner sees
    the reference's rates than when the same ramp comes without them."""
    ctrl = _design(fixture, outer_period=0.01, horizon=30, rho=1e-3)
    plant = _plant(fixture)
    system, _, _ = fixture
    positions, rates = joint_pairs(system.metadata)

    def lag(with_rates: bool) -> float:
        policy = ctrl.policy()
        policy.reset(ctrl.y_op)
        r = np.zeros(plant.Ad.shape[0])
        errors = []
        for k in range(3000):
            ref = np.zeros(ctrl.Cr.shape[0])
            ref[positions] = 0.05 * k * ctrl.sample_time
            ref[rates] = 0.05 if with_rates else 0.0
            y = ctrl.Cr @ r + ctrl.y_op
            u = policy.step(y, ctrl.y_op + ref)
            errors.append(np.abs(ref[positions] - (y - ctrl.y_op)[positions]).max())
            r = plant.Ad @ r + plant.Bd @ u
        return float(np.mean(errors[2000:]))

    assert lag(True) < 0.5 * lag(False)


@pytest.mark.slow  # about 3 min: TIAGo's 16 stabilized experiments at 5 kHz, the POD ROM, 8 scenarios of 4 s
def test_the_tiago_expert_tracks_every_scenario_and_is_verified_over_its_period(tmp_path):
    """pipelines/expert/tiago.yaml end to end: every scenario stable without saturating, the
    sine followed thanks to the preview (38-96 % without it), one plan per 10 ms, and the
    full-order check done on the PD-closed plant held over the 50 samples of a plan."""
    from pathlib import Path

    import yaml

    from aurora_flow import api

    spec = yaml.safe_load((Path(__file__).resolve().parents[2] / "pipelines" / "expert" / "tiago.yaml").read_text())
    spec["evaluation"]["plot"] = False
    outcome = api.run(yaml.safe_dump(spec), cache_dir=tmp_path / "cache")
    assert outcome.ok, [n.error for n in outcome.nodes.values() if n.error]
    scenarios = {s["name"]: s for s in outcome.result["evaluation"]["scenarios"]}
    assert all(s["stable"] and s["saturation_fraction"] == 0.0 for s in scenarios.values())
    assert np.mean([s["j_track"] for s in scenarios.values()]) < 3.0  # measured 1.05 %
    assert scenarios["nominal-sine"]["j_track"] < 15.0  # measured 6.4 %
    assert all(s["controller_stats"]["solves"] == 400 and s["controller_stats"]["fallbacks"] == 0
               for s in scenarios.values())
    checks = {c["name"]: c for c in outcome.result["control"]["verification"]}
    full = checks["full_order_spectral_radius"]
    assert full["value"] <= 1.0 + 1e-9 and "held over 50 samples" in full["detail"]  # the free base: exactly 1
