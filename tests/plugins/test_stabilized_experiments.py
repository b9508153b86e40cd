"""Stabilized excitation experiments (``data.stabilizer``) on the flexible arms.

What is checked, exactly:

- the arms' joint PD (``experiment_feedback``) makes the trim asymptotically stable in
  continuous time and sampled at 0.2 ms, at the nominal θ and at ±20 % mass and damping
  (TIAGo: only its free base's integrators stay on the unit circle);
- the Data stage runs the loop: every recorded input is the saturated PD law of the recorded
  state and reference, the joint excursions are of the reference's size, the ``stabilizer_radius``
  check is reported, and a model or a linear system without a stabilizer is refused by name;
- the ROM stage predicts a stabilized experiment in its own loop: the Lagrangian ROM with every
  bending mode reproduces it exactly (an open-loop replay of the same inputs does not: the
  arm is unstable), and the sign-flipped extra training runs close the same loop.
"""

from __future__ import annotations

import numpy as np
import pytest
from aurora_flow_plugins.rom_methods.nonlinear_pod import extra_training_runs
from aurora_flow_plugins.rom_methods.second_order_galerkin import (
    SecondOrderGalerkin,
    SecondOrderGalerkinParams,
)

from aurora_flow.algorithms.discretization import zoh
from aurora_flow.algorithms.training_runs import flipped_inputs
from aurora_flow.spec import DataSpec, StabilizerSpec
from aurora_flow.stages import data as data_stage
from aurora_flow.stages.rom import prediction_nrmse, validate_nonlinear
from aurora_flow.testing import tiny_semilinear_system, tiny_system

pytest.importorskip("pinocchio", reason="pinocchio (PyPI 'pin') is not installed")

TS = 0.0002
PERTURBATIONS = ({}, {"mass": 0.8}, {"mass": 1.2}, {"damping": 0.8}, {"damping": 1.2})


@pytest.fixture(scope="module")
def panda():
    from aurora_flow_plugins.systems.panda import Panda, PandaParams

    return Panda().build(PandaParams(sample_time=TS))


@pytest.fixture(scope="module")
def tiago():
    from aurora_flow_plugins.systems.tiago import Tiago, TiagoParams

    return Tiago().build(TiagoParams(sample_time=TS))


def _config(duration: float, reference: float, validations: int = 1) -> dict:
    spec = DataSpec(excitation={"plugin": "smooth_multisine", "params": {"f_low": 0.5, "f_high": 2.0,
                                                                          "fade_in": 0.1}},
                    duration=duration, validation_experiments=validations, max_snapshots=100_000,
                    stabilizer=StabilizerSpec(bandwidth_hz=1.5, reference_amplitude=reference))
    config = spec.model_dump(mode="json")
    config.update(sample_time=TS, simulation_method="auto")
    return config


def _inputs(system) -> dict:
    return {"system": system}


@pytest.fixture(scope="module")
def panda_data(panda):
    return data_stage.run(_config(0.6, 0.1), _inputs(panda)).artifact


def _closed_loop_spectra(system, scales):
    plant = system.at(scales) if scales else system
    feedback = plant.experiment_feedback(1.5, 1.0, TS)
    x, u = feedback.x_bar, np.zeros(plant.m)
    A, B = plant.jacobian(x, u), plant.input_jacobian(x, u)
    Ad, Bd = zoh(A, B, TS)
    return np.linalg.eigvals(A - B @ feedback.K), np.linalg.eigvals(Ad - Bd @ feedback.K), plant


@pytest.mark.parametrize("scales", PERTURBATIONS, ids=str)
def test_panda_pd_stabilizes_the_trim_at_every_perturbation(panda, scales):
    assert np.linalg.eigvals(panda.jacobian(panda.equilibrium(np.zeros(7)), np.zeros(7))).real.max() > 4.0
    continuous, sampled, _ = _closed_loop_spectra(panda, scales)
    assert continuous.real.max() < -0.1
    assert np.abs(sampled).max() < 1.0


@pytest.mark.parametrize("scales", PERTURBATIONS[:3], ids=str)
def test_tiago_pd_leaves_only_the_free_base_marginal(tiago, scales):
    continuous, sampled, plant = _closed_loop_spectra(tiago, scales)
    marginal = np.abs(sampled) > 1.0 - 1e-9
    assert np.abs(sampled).max() <= 1.0 + 1e-9
    assert marginal.sum() == 3  # base x, y and yaw: integrators the arm PD does not act on
    assert np.sort(np.abs(continuous))[:3].max() < 1e-9


def test_data_stage_records_the_applied_pd_input_and_tracks_the_reference(panda, panda_data):
    feedback = panda_data.feedback
    assert feedback is not None
    for trajectory in panda_data.validations + (panda_data.train,):
        assert trajectory.R is not None
        W = feedback.feedforward(trajectory.R)
        applied = np.array([feedback.input(w, x) for w, x in zip(W, trajectory.X.T)])
        np.testing.assert_array_equal(trajectory.U, applied)
    a = panda.dynamics.actuated
    q = panda_data.train.X[a, :-1] - feedback.x_bar[a, None]
    R = panda_data.train.R.T
    assert np.abs(R).max() == pytest.approx(0.1)
    # the loop holds the excursions to the reference's size (it tracks loosely — relative error
    # ≈ 0.6, gravity's static error and the coupling — which is not its job)
    assert 0.5 * np.abs(R).max() < np.abs(q).max() < 2.0 * np.abs(R).max()  # measured 0.102 for a 0.1 peak
    assert np.sum(q * R) > 0.5 * np.sum(R * R)  # measured 0.53: the joints follow the reference's sign and phase
    checks = {c.name: c for c in panda_data.checks}
    assert checks["stabilizer_radius"].passed and checks["stabilizer_radius"].value < 1.0


def test_stabilizer_is_refused_where_the_system_has_none():
    with pytest.raises(ValueError, match="data.stabilizer: system .* is linear"):
        data_stage.run(_config(0.01, 0.1), _inputs(tiny_system()))
    with pytest.raises(ValueError, match="data.stabilizer: system .* offers no experiment stabilizer"):
        data_stage.run(_config(0.01, 0.1), _inputs(tiny_semilinear_system()))


def test_full_lagrangian_rom_predicts_the_stabilized_experiment_exactly_in_its_loop(panda, panda_data):
    rom = SecondOrderGalerkin().reduce(panda, panda_data, SecondOrderGalerkinParams(elastic_modes=14, integrator="rk4"),
                                       TS)
    assert prediction_nrmse(rom, panda_data.validation, panda_data.feedback) < 1e-8
    truncated = SecondOrderGalerkin().reduce(panda, panda_data, SecondOrderGalerkinParams(elastic_modes=4), TS)
    closed = prediction_nrmse(truncated, panda_data.validation, panda_data.feedback)
    open_loop = prediction_nrmse(truncated, panda_data.validation)
    assert closed < 0.02 and open_loop > 1.5 * closed  # measured 0.011 and 0.025 over 0.6 s: open loop the
    # truncation error grows with the instability (e^{4.3 t}), in the loop it stays bounded
    nrmse = {c.name: c for c in validate_nonlinear(rom, panda, panda_data, {
        "nrmse_max": 0.05, "spectral_radius_max": 0.98, "linearization_error_max": 0.05, "energy_min": 0.99})}["nrmse"]
    assert nrmse.value == pytest.approx(max(prediction_nrmse(rom, t, panda_data.feedback)
                                            for t in panda_data.validations))
    assert "stabilizing loop" in nrmse.detail


def test_extra_training_runs_flip_the_feedforward_and_close_the_same_loop(panda, panda_data):
    feedback, train = panda_data.feedback, panda_data.train
    runs = extra_training_runs(panda, panda_data, TS, 2, seed=3)
    a = panda.dynamics.actuated
    for (U, X), R in zip(runs, flipped_inputs(train.R, 2, seed=3)):
        np.testing.assert_array_equal(X[:, 0], train.X[:, 0])
        W = feedback.feedforward(R)
        np.testing.assert_array_equal(U, np.array([feedback.input(w, x) for w, x in zip(W, X.T)]))
        assert np.abs(X[a] - feedback.x_bar[a, None]).max() < 0.2  # as bounded as the training run
