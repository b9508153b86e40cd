"""``nonlinear_mpc`` on a mechanical ROM: the rigid Panda's Lagrangian ROM evaluated
symbolically (CasADi ABA), an input-disturbance estimator, a control period of several samples,
and the reference preview of a system with rate outputs (the options in the plugin's docstring).

The plant here is the ROM itself (no model error), so what is checked is the rule, not a
design's quality: the output-disturbance estimator cannot be built where joint 1 is an
integrator, the input one is and removes a constant torque offset, the solver runs once per
control period, and the symbolic right-hand side is the numeric one.
"""

from __future__ import annotations

import numpy as np
import pytest
from aurora_flow_plugins.controllers.computed_torque import ComputedTorque, ComputedTorqueParams
from aurora_flow_plugins.controllers.nonlinear_mpc import NMPCParams, NonlinearMPC

from aurora_flow import testing
from aurora_flow.stages.plant import initial_state

pytest.importorskip("pinocchio")
ca = pytest.importorskip("casadi")


@pytest.fixture(scope="module")
def arm():
    """The contract kit's Panda at 1 ms with its rigid ROM, and 1 s of training data from a
    computed-torque loop tracking a 0.1 rad sine on the full flexible arm."""
    system, _, rom = testing.tiny_lagrangian()
    ct = ComputedTorque().design(rom, None, system.metadata, ComputedTorqueParams(bandwidth_hz=2.0))
    ref = {"kind": "sine", "amplitude": [0.1] * 7 + [0.0] * 7, "period": 1.0, "start": 0.0, "ramp": 0.3}
    return system, testing.closed_loop_dataset(system, ct, ref, 1.0), rom


def test_the_symbolic_right_hand_side_is_the_numeric_one(arm):
    _, _, rom = arm
    rng = np.random.default_rng(3)
    z, u = 0.2 * rng.standard_normal(rom.order), rng.standard_normal(7)
    zs, us = ca.SX.sym("z", rom.order), ca.SX.sym("u", 7)
    f = ca.Function("f", [zs, us], [rom.rhs(zs, us)])
    np.testing.assert_allclose(np.asarray(f(z, u)).ravel(), rom.rhs(z, u), rtol=1e-12, atol=1e-12)


def test_an_output_disturbance_is_not_detectable_behind_an_integrator(arm):
    system, data, rom = arm
    with pytest.raises(ValueError, match="detectable"):
        NonlinearMPC().design(rom, data, system.metadata, NMPCParams(horizon=5, disturbance="output"))


def test_input_disturbance_and_control_period_remove_a_torque_offset(arm):
    system, data, rom = arm
    params = NMPCParams(horizon=5, rho=3000.0, disturbance="input", disturbance_noise=1e-2, control_period=0.005,
                        symbolic="SX")
    ctrl = NonlinearMPC().design(rom, data, system.metadata, params)
    assert ctrl.decimation == 5 and ctrl.summary()["reference_preview"]
    offset = np.array([1.0, -1.0, 0.5, 0.5, -0.2, 0.2, 0.1])  # N·m the model does not know of
    policy = ctrl.policy()
    r = rom.project(initial_state(system))
    y_ref = rom.output(r) + np.concatenate([np.full(7, 0.05), np.zeros(7)])
    policy.reset(rom.output(r))
    steps = 2500
    for _ in range(steps):
        u = policy.step(rom.output(r), y_ref)
        r = rom.step(r, u + offset)
    assert policy.stats()["solves"] == steps // 5
    np.testing.assert_allclose(policy.d_hat, offset, rtol=0.05, atol=0.02)
    error = np.abs(rom.output(r) - y_ref)[:7]
    assert np.max(error) < 0.05 * 0.05, error  # offset-free: within 5 % of the 0.05 rad step


def test_the_preview_ramps_each_angle_by_its_rate_reference(arm):
    system, data, rom = arm
    ctrl = NonlinearMPC().design(rom, data, system.metadata, NMPCParams(horizon=4, rho=3000.0, disturbance="input",
                                                                        control_period=0.002, symbolic="SX"))
    y_ref = np.zeros(14)
    y_ref[0], y_ref[7] = 0.1, 2.0  # angle 0 at 0.1 rad, moving at 2 rad/s
    staged = ctrl.preview(y_ref)
    np.testing.assert_allclose(staged[:, 0], 0.1 + 2.0 * 0.002 * np.arange(4))
    np.testing.assert_allclose(staged[:, 7], 2.0)
    np.testing.assert_allclose(staged[:, 1:7], 0.0)


def test_output_weights_bryson_or_uniform(arm):
    """Q = diag(1/var y_train) by default; ``uniform`` weighs every output alike, I/mean(var y_train)."""
    system, data, rom = arm
    var_y = data.train.Y.var(axis=0)
    common = {"horizon": 5, "rho": 3000.0, "disturbance": "input", "disturbance_noise": 1e-2, "control_period": 0.005,
              "symbolic": "SX"}
    bryson = NonlinearMPC().design(rom, data, system.metadata, NMPCParams(**common))
    uniform = NonlinearMPC().design(rom, data, system.metadata, NMPCParams(**common, output_weight="uniform"))
    np.testing.assert_allclose(np.diag(bryson.Q), 1.0 / var_y, rtol=1e-12)
    np.testing.assert_allclose(uniform.Q, np.eye(var_y.size) / var_y.mean(), rtol=1e-12)
