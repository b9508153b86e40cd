"""``computed_torque`` on the flexible Panda: the law is inverse dynamics of the ROM's rigid
robot, the trim needs no input, the loop tracks on the full flexible model, and integral action
removes the steady error a wrong mass leaves (the rules in the plugin's docstring).

The contract kit's controller checks run on :func:`aurora_flow.testing.tiny_lagrangian`
(``requires = "lagrangian"``), through ``tests/plugins/test_contracts.py``'s sweep and here.
"""

from __future__ import annotations

import numpy as np
import pytest
from aurora_flow_plugins.controllers.computed_torque import ComputedTorque, ComputedTorqueParams
from aurora_flow_plugins.rom_methods.second_order_galerkin import SecondOrderGalerkin, SecondOrderGalerkinParams
from aurora_flow_plugins.systems.panda import Panda

from aurora_flow import testing
from aurora_flow.algorithms.metrics import j_track
from aurora_flow.stages import control as control_stage
from aurora_flow.stages import runner

pin = pytest.importorskip("pinocchio")

TS = 2e-4


@pytest.fixture(scope="module")
def panda():
    plugin = Panda()
    return plugin.build(plugin.Params(sample_time=TS))


@pytest.fixture(scope="module", params=[0, 4], ids=["rigid-rom", "4-modes"])
def rom(request, panda):
    return SecondOrderGalerkin().reduce(panda, None, SecondOrderGalerkinParams(elastic_modes=request.param,
                                                                               integrator="heun"), TS)


def _design(panda, rom, **params):
    return ComputedTorque().design(rom, None, panda.metadata, ComputedTorqueParams(**params))


def test_law_is_rigid_inverse_dynamics(panda, rom):
    ctrl = _design(panda, rom, bandwidth_hz=2.0)
    b = ctrl.body
    rng = np.random.default_rng(0)
    y, y_ref = ctrl.y_op.copy(), ctrl.y_op.copy()
    y[b.position_outputs] += 0.2 * rng.standard_normal(b.n)
    y[b.velocity_outputs] = rng.standard_normal(b.n)
    y_ref[b.position_outputs] += 0.2 * rng.standard_normal(b.n)
    y_ref[b.velocity_outputs] = rng.standard_normal(b.n)
    a_ref = rng.standard_normal(b.n)
    q, v = y[b.position_outputs], y[b.velocity_outputs]
    omega = 2 * np.pi * 2.0
    a = a_ref + 2 * omega * (y_ref[b.velocity_outputs] - v) + omega**2 * (y_ref[b.position_outputs] - q)
    data = b.model.createData()
    M = pin.crba(b.model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    tau = M @ a + pin.nonLinearEffects(b.model, data, q, v) + b.damping * y_ref[b.velocity_outputs]
    u = ctrl.law(y, y_ref, np.zeros(0), a_ref)
    np.testing.assert_allclose(u, tau[b.actuated] - b.trim, rtol=1e-10, atol=1e-9)


def test_trim_needs_no_input(panda, rom):
    """The rigid robot with the trim deflection locked in is held at the pose by τ̄ exactly."""
    ctrl = _design(panda, rom, integral=True)
    u = ctrl.law(ctrl.y_op, ctrl.y_op, np.zeros(ctrl.n_integrators), np.zeros(ctrl.body.n))
    assert np.max(np.abs(u)) <= 1e-9 * np.max(np.abs(ctrl.body.trim))


def test_refuses_a_rom_without_rigid_body():
    system, data, rom = testing.tiny_system(), None, None
    data = testing.tiny_dataset(system)
    rom = testing.tiny_rom(system, data)
    with pytest.raises(TypeError, match="rigid-body model"):
        ComputedTorque().design(rom, data, system.metadata, ComputedTorqueParams())


def _run(panda, ctrl, reference, perturbation=None, duration=3.0):
    config = {"scenario": {"name": "t", "perturbation": perturbation or {}, "seed": 0, "reference": reference},
              "reference": reference, "noise_std": 0.0, "duration": duration}
    signals = runner.scenario_signals(config, panda, TS)
    return signals, runner.run(signals, ctrl.policy())


def test_tracks_a_joint_trajectory_on_the_full_flexible_arm(panda):
    rom = SecondOrderGalerkin().reduce(panda, None, SecondOrderGalerkinParams(elastic_modes=4, integrator="heun"), TS)
    ctrl = _design(panda, rom, bandwidth_hz=2.0)
    checks = {c.name: c for c in control_stage.verify(ctrl, rom, panda, {
        "spectral_radius_max": 0.98, "sigma_min_min": 0.5, "gain_margin_db_min": 6.0, "phase_margin_deg_min": 30.0,
        "time_limit": 120.0})}
    assert checks["closed_loop_spectral_radius"].passed and checks["full_order_spectral_radius"].passed
    assert checks["sigma_min_return_difference"].passed, checks["sigma_min_return_difference"].detail
    reference = {"kind": "sine", "amplitude": [0.2] * 7 + [0.0] * 7, "period": 2.0, "start": 0.2, "ramp": 0.5}
    signals, loop = _run(panda, ctrl, reference)
    assert loop.stable
    ybar = signals.offset
    J = j_track(loop.t, loop.Y - ybar, loop.Y_ref - ybar, t_trans=1.5)
    assert J < 1.0  # measured 0.28 % (the rigid model's error dynamics, the bending barely excited)


def test_integral_action_removes_the_steady_error_of_a_wrong_mass(panda):
    rom = SecondOrderGalerkin().reduce(panda, None, SecondOrderGalerkinParams(elastic_modes=0, integrator="heun"), TS)
    hold = {"kind": "step", "amplitude": [0.2] * 7 + [0.0] * 7, "start": 0.1, "ramp": 0.4}
    errors = {}
    for integral in (False, True):
        signals, loop = _run(panda, _design(panda, rom, bandwidth_hz=2.0, integral=integral), hold,
                             perturbation={"mass": 1.2}, duration=3.0)
        errors[integral] = np.max(np.abs((loop.Y - loop.Y_ref)[-500:, :7]))
    assert errors[False] > 1e-3  # the gravity the nominal model underestimates, over K_p
    assert errors[True] < 0.1 * errors[False]


def test_contract_on_the_lagrangian_fixture():
    assert testing.check_plugin(ComputedTorque()) == []


@pytest.mark.slow  # about 100 s: 16 stabilized 4 s experiments at 5 kHz, 15 ROM validations, 8 scenarios
def test_the_shipped_panda_pipeline_tracks_every_scenario(tmp_path):
    from pathlib import Path

    from aurora_flow import api

    path = Path(__file__).resolve().parents[2] / "pipelines" / "panda.yaml"
    outcome = api.run(path, out=tmp_path / "out", cache_dir=tmp_path / "cache")
    assert outcome.ok
    result = outcome.result
    assert result["control"]["controller"] == "computed_torque"
    assert all(c["passed"] for c in result["control"]["verification"]), result["control"]["verification"]
    scenarios = result["evaluation"]["scenarios"]
    assert len(scenarios) == 8
    for scenario in scenarios:
        assert scenario["stable"] and not scenario["input_constraint_violation"], scenario
        assert scenario["j_track"] < 20.0, scenario  # measured 0.0066-11.1 %
    assert result["verdict"]["passed"]
    # a supervised run that cannot act (4 s: τ is never calibrated) scores as the static one, on
    # excursions from the trim pose (it once scored y against y_ref whole: 0.040 against 0.107 %)
    spec = api.validate(path).spec
    supervised = spec.model_copy(update={
        "supervision": spec.supervision.model_copy(update={"mode": "aurora"}),
        "evaluation": spec.evaluation.model_copy(update={"scenarios": spec.evaluation.scenarios[:1], "plot": False})})
    (again,) = api.run(supervised, cache_dir=tmp_path / "cache").result["evaluation"]["scenarios"]
    assert again["j_track"] == pytest.approx(scenarios[0]["j_track"], rel=1e-9)
