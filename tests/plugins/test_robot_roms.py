"""Nonlinear ROMs on the robots: ``second_order_galerkin``, ``nonlinear_pod``, ``edmdc`` and the
``smooth_multisine`` excitation (docs/robots.md, "Nonlinear ROMs on the robots").

What is checked, exactly:

- the plugin contract (:func:`aurora_flow.testing.parametrize_with_checks`): in full for the
  excitation, ``nonlinear_pod`` and ``edmdc``; ``second_order_galerkin`` (``requires =
  "lagrangian"``, ``elastic_modes`` required) gets the generic checks there, its behavioural ROM
  checks skip, and the same ReducedModel checks run here on a Panda dataset, because the
  contract's tiny fixture (a heat rod) has no Lagrangian structure;
- exactness limits: keeping every bending mode the Lagrangian Galerkin ROM *is* the full
  model (same trajectory to 1e-9); a POD of full order reproduces the model; DEIM on every
  row equals no DEIM; DMDc on noise-free linear data of full state recovers the model;
- structure: the ROM's Jacobian at the trim equals the projected full Jacobian Ψᵀ(∂f/∂x)Φ
  (Lagrangian ROM with the kinetic projection; POD-Galerkin); the rigid-only ROM on the locked
  model equals the lifted Galerkin formula with T = column selection; the cable coordinates
  satisfy ΨᵀΦ = I and move with the body;
- accuracy on short robot runs, against thresholds the methods meet with margin and a
  truncated variant misses.
"""

from __future__ import annotations

import importlib.util
import math
import pickle

import numpy as np
import pytest
from aurora_flow_plugins.excitations.smooth_multisine import (
    SmoothMultisine,
    SmoothMultisineParams,
)
from aurora_flow_plugins.rom_methods.edmdc import EDMDc, EDMDcParams
from aurora_flow_plugins.rom_methods.nonlinear_pod import (
    NonlinearPOD,
    NonlinearPODParams,
)
from aurora_flow_plugins.rom_methods.second_order_galerkin import (
    SecondOrderGalerkin,
    SecondOrderGalerkinParams,
)

from aurora_flow.algorithms.training_runs import flipped_inputs
from aurora_flow.contracts import Dataset, LinearROM, StageFailure, Trajectory
from aurora_flow.stages.rom import prediction_nrmse
from aurora_flow.testing import parametrize_with_checks, tiny_dataset, tiny_system

needs_pin = pytest.mark.skipif(importlib.util.find_spec("pinocchio") is None,
                               reason="pinocchio (PyPI 'pin') is not installed")


@parametrize_with_checks([SmoothMultisine(), NonlinearPOD(), EDMDc(), SecondOrderGalerkin()])
def test_plugin_contract(plugin, check):
    check(plugin)


# --------------------------------------------------------------------------- helpers


def _run(system, U):
    stepper = system.stepper(system.metadata.sample_time)
    x0 = system.equilibrium(np.zeros(system.m))
    X = np.empty((system.n, U.shape[0] + 1))
    X[:, 0] = x0
    for k, u in enumerate(U):
        X[:, k + 1] = stepper.step(X[:, k], u)
    return Trajectory(np.arange(U.shape[0] + 1) * system.metadata.sample_time, U, X, system.output(X))


def _dataset(system, steps, fraction, params, n_validation=2):
    """Training (seed 0) and ``n_validation`` validation runs under the smooth multisine."""
    limits = np.array([max(abs(lo), abs(hi)) for lo, hi in system.metadata.input_limits])
    Ts = system.metadata.sample_time
    runs = [_run(system, SmoothMultisine().generate(params, system.m, steps, Ts, seed, fraction * limits).U)
            for seed in range(n_validation + 1)]
    return Dataset(runs[0], runs[1], Ts, "smooth_multisine", more_validation=tuple(runs[2:]))


def _worst_nrmse(rom, data):
    return max(prediction_nrmse(rom, trajectory) for trajectory in data.validations)


def _projected_jacobian_error(rom, system):
    x_bar = system.equilibrium(np.zeros(system.m))
    r0 = rom.project(x_bar)
    lin = rom.linearize(r0, np.zeros(system.m))
    J = system.jacobian(rom.lift(r0), np.zeros(system.m))
    J = J.toarray() if hasattr(J, "toarray") else J
    projected = rom.left_basis.T @ J @ rom.basis
    return float(np.linalg.norm(lin.Ar - projected) / np.linalg.norm(projected))


@pytest.fixture(scope="module")
def panda():
    pytest.importorskip("pinocchio", reason="pinocchio (PyPI 'pin') is not installed")
    from aurora_flow_plugins.systems.panda import Panda, PandaParams

    return Panda().build(PandaParams(sample_time=0.0002))


@pytest.fixture(scope="module")
def panda_data(panda):
    return _dataset(panda, 2000, 0.01, SmoothMultisineParams(f_low=1.0, f_high=5.0, fade_in=0.1))


@pytest.fixture(scope="module")
def tiago():
    pytest.importorskip("pinocchio", reason="pinocchio (PyPI 'pin') is not installed")
    from aurora_flow_plugins.systems.tiago import Tiago, TiagoParams

    return Tiago().build(TiagoParams(sample_time=0.0002))


@pytest.fixture(scope="module")
def tiago_data(tiago):
    return _dataset(tiago, 600, 0.01, SmoothMultisineParams(f_low=1.0, f_high=5.0, fade_in=0.05), n_validation=1)


@pytest.fixture(scope="module")
def quadrotor():
    from aurora_flow_plugins.systems.quadrotor import Quadrotor, QuadrotorParams

    return Quadrotor().build(QuadrotorParams())


@pytest.fixture(scope="module")
def quadrotor_data(quadrotor):
    return _dataset(quadrotor, 200, 0.02, SmoothMultisineParams(f_low=0.5, f_high=20.0, fade_in=0.2))


# --------------------------------------------------------------------------- excitation


def test_smooth_multisine_starts_at_zero_in_band_and_seeded():
    params = SmoothMultisineParams(f_low=1.0, f_high=5.0, fade_in=0.2)
    amplitude = np.array([0.5, 2.0, 1.0])
    U = SmoothMultisine().generate(params, 3, 2000, 0.001, 7, amplitude).U
    assert np.all(U[0] == 0.0) and np.all(np.abs(U[1]) < 1e-3 * amplitude)
    np.testing.assert_allclose(np.abs(U).max(axis=0), amplitude)
    spectrum = np.abs(np.fft.rfft(U[200:] * np.hanning(1800)[:, None], axis=0)) ** 2
    freqs = np.fft.rfftfreq(1800, 0.001)
    outside = spectrum[freqs > 8.0].sum(axis=0) / spectrum.sum(axis=0)
    assert np.all(outside < 1e-3), outside
    again = SmoothMultisine().generate(params, 3, 2000, 0.001, 8, amplitude).U
    assert not np.allclose(U, again)
    corr = np.corrcoef(U.T)
    assert np.all(np.abs(corr[np.triu_indices(3, 1)]) < 0.5)


def test_flipped_inputs_are_distinct_and_never_the_original():
    U = np.random.default_rng(0).standard_normal((50, 3))
    copies = flipped_inputs(U, 7, seed=1)
    keys = {tuple(np.sign(c[0] / U[0]).astype(int)) for c in copies}
    assert len(keys) == 7 and (1, 1, 1) not in keys
    permuted = flipped_inputs(U, 20, seed=1, permute=True)
    assert all(np.allclose(np.sort(np.abs(c), axis=1), np.sort(np.abs(U), axis=1)) for c in permuted)


# --------------------------------------------------------------------------- second_order_galerkin


@needs_pin
def test_second_order_galerkin_reduced_model_contract(panda, panda_data):
    """The contract's ReducedModel checks, on the Panda (the tiny rod is not Lagrangian)."""
    rom = SecondOrderGalerkin().reduce(panda, panda_data, SecondOrderGalerkinParams(elastic_modes=4),
                                       panda_data.sample_time)
    r0 = rom.project(panda_data.train.X[:, -1])
    assert r0.shape == (rom.order,) == (2 * (7 + 4),)
    assert rom.lift(r0).shape == (panda.n,)
    r1 = rom.step(r0, np.zeros(panda.m))
    assert r1.shape == (rom.order,) and np.all(np.isfinite(r1))
    assert rom.output(r0).shape == (panda.p,)
    lin = rom.linearize(r0, np.zeros(panda.m))
    assert isinstance(lin, LinearROM) and lin.Ad.shape == (22, 22) and lin.Bd.shape == (22, 7)
    again = pickle.loads(pickle.dumps(rom))
    u = np.ones(panda.m)
    assert np.array_equal(again.step(r0, u), rom.step(r0, u))
    np.testing.assert_allclose(rom.project(rom.lift(r0)), r0, atol=1e-12)


@needs_pin
def test_second_order_galerkin_with_every_mode_is_the_full_model(panda, panda_data):
    rom = SecondOrderGalerkin().reduce(panda, panda_data, SecondOrderGalerkinParams(elastic_modes=14),
                                       panda_data.sample_time)
    assert rom.order == panda.n
    trajectory = panda_data.validation
    r = rom.project(trajectory.X[:, 0])
    for u in trajectory.U[:500]:
        r = rom.step(r, u)
    np.testing.assert_allclose(rom.lift(r), trajectory.X[:, 500], rtol=0, atol=1e-9)


@needs_pin
def test_the_full_galerkin_model_at_theta_is_the_perturbed_plant_driven_through_the_nominal_interface(panda, panda_data):
    """with_parameters((1.2, 0.8)) of the every-mode ROM steps as the Panda at mass × 1.2,
    damping × 0.8 does in a scenario (inputs about the nominal trim): the ROM's parameters
    mean the plant's, and its trim stays the nominal one."""
    from aurora_flow.stages.plant import scenario_stepper

    Ts = panda_data.sample_time
    rom = SecondOrderGalerkin().reduce(panda, panda_data, SecondOrderGalerkinParams(elastic_modes=14), Ts)
    moved_rom = rom.with_parameters(np.array([1.2, 0.8]), {})
    plant = panda.at({"mass": 1.2, "damping": 0.8})
    stepper = scenario_stepper(plant, Ts)
    x = plant.equilibrium(np.zeros(7))
    r = moved_rom.project(x)
    for u in panda_data.validation.U[:300]:
        x, r = stepper.step(x, u), moved_rom.step(r, u)
    np.testing.assert_allclose(moved_rom.lift(r), x, rtol=0, atol=1e-9)


@needs_pin
def test_second_order_galerkin_jacobian_is_the_projected_one_at_the_trim(panda, panda_data):
    rom = SecondOrderGalerkin().reduce(panda, panda_data, SecondOrderGalerkinParams(elastic_modes=4),
                                       panda_data.sample_time)
    assert _projected_jacobian_error(rom, panda) < 1e-6


@needs_pin
def test_locked_rigid_model_equals_the_lifted_galerkin_formula(panda, panda_data):
    from aurora_flow.algorithms.robots.lagrangian import LagrangianGalerkin

    rom = SecondOrderGalerkin().reduce(panda, panda_data, SecondOrderGalerkinParams(elastic_modes=0),
                                       panda_data.sample_time)
    g = rom.galerkin
    assert g.locked is not None
    lifted = LagrangianGalerkin(g.model, g.T, g.q_bar, g.actuated, g.trim, g.stiffness, g.damping)
    rng = np.random.default_rng(3)
    for _ in range(3):
        xi, dxi, u = 0.3 * rng.standard_normal(7), rng.standard_normal(7), rng.standard_normal(7)
        np.testing.assert_allclose(g.acceleration(xi, dxi, u), lifted.acceleration(xi, dxi, u), rtol=1e-9, atol=1e-9)


@needs_pin
def test_second_order_galerkin_accuracy_needs_the_elastic_modes(panda, panda_data):
    """4 clamped modes predict the 15 unseen 1 s runs of the pipeline to 0.7 %; on these 0.4 s runs
    (smaller spread) they give 0.9 % and must stay under 2 %, while the rigid-only ROM (bending
    frozen at the trim) is several times worse (15 %)."""
    sog = SecondOrderGalerkin()
    with_modes = sog.reduce(panda, panda_data, SecondOrderGalerkinParams(elastic_modes=4, integrator="heun"),
                            panda_data.sample_time)
    rigid = sog.reduce(panda, panda_data, SecondOrderGalerkinParams(elastic_modes=0, integrator="heun"),
                       panda_data.sample_time)
    good, coarse = _worst_nrmse(with_modes, panda_data), _worst_nrmse(rigid, panda_data)
    assert good < 0.02, good
    assert coarse > 5 * good, (coarse, good)


@needs_pin
def test_second_order_galerkin_is_linear_in_its_mass_and_damping_scales(panda, panda_data):
    """The reduced inverse dynamics is linear in (mass, damping): RLS on steps of the ROM at
    θ = (1.2, 0.8) recovers θ from the nominal ROM's regression, and the ROM at θ carries its
    scaled rigid robot to the controllers."""
    from aurora_flow.algorithms.rls import RLSParameterEstimator
    from aurora_flow.contracts import LinearInParameters

    rom = SecondOrderGalerkin().reduce(panda, panda_data, SecondOrderGalerkinParams(elastic_modes=4, integrator="heun"),
                                       panda_data.sample_time)
    assert isinstance(rom, LinearInParameters) and rom.parameter_names == ("mass", "damping")
    truth = rom.with_parameters(np.array([1.2, 0.8]), {})
    np.testing.assert_array_equal(truth.parameters, [1.2, 0.8])
    est = RLSParameterEstimator(rom.parameters, forgetting=1.0)
    k, t = rom.galerkin.k, np.arange(2000) * rom.sample_time
    r = np.zeros(rom.order)
    for i in range(2000):  # a joint PD about the trim, driven by sines
        u = np.sin(2 * np.pi * np.array([0.7, 1.1, 1.3, 1.7, 1.9, 2.3, 2.9]) * t[i]) - 20 * r[k:k + 7] - 100 * r[:7]
        r_next = truth.step(r, u)
        est.update(*rom.parameter_regression(r, u, r_next))
        r = r_next
    np.testing.assert_allclose(est.theta, [1.2, 0.8], rtol=1e-4)
    nominal, scaled = rom.rigid_body(), truth.rigid_body()
    masses = [(a.mass, b.mass) for a, b in zip(nominal.model.inertias, scaled.model.inertias) if a.mass > 0]
    assert masses and all(b == pytest.approx(1.2 * a) for a, b in masses)
    np.testing.assert_allclose(scaled.damping, 0.8 * nominal.damping)
    back = truth.with_parameters(np.ones(2), {})
    np.testing.assert_allclose(back.step(r, np.zeros(7)), rom.step(r, np.zeros(7)), rtol=1e-12, atol=1e-12)
    from aurora_flow.stages import adaptation

    out = adaptation.run({"operation": "rls_update", "parameters": [1.2, 0.8], "samples": 3},
                         {"system": panda, "rom": rom})
    assert out.report["parameters"] == {"mass": 1.2, "damping": 0.8}
    np.testing.assert_allclose(out.artifact.step(r, np.zeros(7)), truth.step(r, np.zeros(7)), rtol=1e-12, atol=1e-12)
    with pytest.raises(StageFailure, match="3 parameters"):
        adaptation.run({"operation": "rls_update", "parameters": [1.2, 0.8, 1.0]}, {"system": panda, "rom": rom})


def test_second_order_galerkin_refuses_a_model_without_lagrangian_structure():
    system = tiny_system()
    with pytest.raises(TypeError, match="flexible-arm"):
        SecondOrderGalerkin().reduce(system, tiny_dataset(system), SecondOrderGalerkinParams(elastic_modes=0), 0.01)


# --------------------------------------------------------------------------- nonlinear_pod


def test_nonlinear_pod_of_full_order_reproduces_a_semilinear_model():
    from aurora_flow.testing import _tiny_semilinear

    system, data = _tiny_semilinear()
    rom = NonlinearPOD().reduce(system, data, NonlinearPODParams(order=system.n), data.sample_time)
    assert prediction_nrmse(rom, data.validation) < 1e-8
    assert _projected_jacobian_error(rom, system) < 1e-12
    low = NonlinearPOD().reduce(system, data, NonlinearPODParams(order=2), data.sample_time)
    assert prediction_nrmse(low, data.validation) > 1e-3


@needs_pin
def test_nonlinear_pod_on_tiago_full_order_deim_and_test_basis(tiago, tiago_data):
    pod = NonlinearPOD()
    full = pod.reduce(tiago, tiago_data, NonlinearPODParams(structure="second_order", test_basis="kinetic", order=25),
                      tiago_data.sample_time)
    assert full.order == tiago.n and prediction_nrmse(full, tiago_data.validation) < 1e-8
    assert _projected_jacobian_error(full, tiago) < 1e-10
    params = {"structure": "second_order", "test_basis": "kinetic", "order": 12}
    plain = pod.reduce(tiago, tiago_data, NonlinearPODParams(**params), tiago_data.sample_time)
    every_row = pod.reduce(tiago, tiago_data, NonlinearPODParams(**params, hyperreduction="deim", deim_order=25),
                           tiago_data.sample_time)
    r0 = plain.project(tiago_data.train.X[:, 300])
    u0 = tiago_data.train.U[300]
    np.testing.assert_allclose(every_row.rhs(r0, u0), plain.rhs(r0, u0), rtol=1e-8, atol=1e-8)
    few = pod.reduce(tiago, tiago_data, NonlinearPODParams(**params, hyperreduction="deim", deim_order=8),
                     tiago_data.sample_time)
    assert few.info["deim_points"] == 8 and not np.allclose(few.rhs(r0, u0), plain.rhs(r0, u0), rtol=1e-6)


@needs_pin
def test_kinetic_test_basis_keeps_the_trim_spectrum(tiago, tiago_data):
    """At the trim the kinetic Petrov–Galerkin ROM grows no faster than the full model (2.3 s⁻¹,
    gravity); the Euclidean projection of the accelerations on the same basis adds a spurious
    mode growing at 94 s⁻¹."""
    x_bar = tiago.equilibrium(np.zeros(tiago.m))
    full_rate = float(np.max(np.linalg.eigvals(tiago.jacobian(x_bar, np.zeros(tiago.m))).real))
    rates = {}
    for basis in ("kinetic", "galerkin"):
        rom = NonlinearPOD().reduce(tiago, tiago_data, NonlinearPODParams(structure="second_order", test_basis=basis,
                                                                          order=12), tiago_data.sample_time)
        Ar, _ = rom.jacobians(np.zeros(rom.order), np.zeros(tiago.m))
        rates[basis] = float(np.max(np.linalg.eigvals(Ar).real))
    assert rates["kinetic"] < full_rate + 0.5, (rates, full_rate)
    assert rates["galerkin"] > full_rate + 5.0, (rates, full_rate)


# --------------------------------------------------------------------------- edmdc


def test_dmdc_on_full_state_linear_data_recovers_the_model():
    system = tiny_system(n=12, m=2)
    data = tiny_dataset(system, n_steps=200)
    rom = EDMDc().reduce(system, data, EDMDcParams(coordinates="pod", order=12, observables=[]), data.sample_time)
    from aurora_flow.algorithms.discretization import zoh

    Ad, _ = zoh(system.A.toarray(), system.B, data.sample_time)
    np.testing.assert_allclose(rom.basis @ rom.A @ rom.left_basis.T, Ad, atol=1e-8)
    assert prediction_nrmse(rom, data.validation) < 1e-8


def test_rigid_body_observables():
    from aurora_flow.algorithms.edmd import rigid_body_observables

    theta = 0.3
    s = np.zeros(12)
    s[4], s[9:12] = theta, (1.0, 2.0, 3.0)
    g = rigid_body_observables(s, ("thrust_direction", "gyroscopic"))
    np.testing.assert_allclose(g[:3], [math.sin(theta), 0.0, math.cos(theta) - 1.0], atol=1e-15)
    np.testing.assert_allclose(g[3:], [1.0, 2.0, 3.0, 4.0, 6.0, 9.0])


def test_cable_coordinates_follow_the_body(quadrotor, quadrotor_data):
    from aurora_flow.algorithms.edmd import cable_coordinates

    x_bar = quadrotor.equilibrium(np.zeros(4))
    D = quadrotor_data.train.X - x_bar[:, None]
    Phi, Psi, _ = cable_coordinates(D, quadrotor.model.nodes, quadrotor.model.node_mass, order=4)
    np.testing.assert_allclose(Psi.T @ Phi, np.eye(Phi.shape[1]), atol=1e-12)
    shift = np.zeros(quadrotor.n)  # the whole vehicle and cord translated: only p changes
    shift[0:3] = (0.3, -0.2, 0.1)
    shift[12:12 + 3 * 46] = np.tile((0.3, -0.2, 0.1), 46)
    s = Psi.T @ shift
    np.testing.assert_allclose(s[:3], (0.3, -0.2, 0.1), atol=1e-12)
    np.testing.assert_allclose(s[3:], 0.0, atol=1e-12)


def test_edmdc_on_the_quadrotor_needs_more_than_one_run(quadrotor, quadrotor_data):
    """1 s runs: with 4 extra training runs the re-lifted EDMDc predicts the unseen runs to a few
    per cent; the regression on the training run alone does not generalize."""
    Ts = quadrotor_data.sample_time
    rom = EDMDc().reduce(quadrotor, quadrotor_data, EDMDcParams(order=4, training_runs=4, permute_inputs=True), Ts)
    assert rom.order == 20 and rom.info["dictionary_size"] == 29
    good = _worst_nrmse(rom, quadrotor_data)
    assert good < 0.05, good
    alone = EDMDc().reduce(quadrotor, quadrotor_data, EDMDcParams(order=4), Ts)
    bad = _worst_nrmse(alone, quadrotor_data)
    assert not bad < 3 * good, (bad, good)
    koopman = EDMDc().reduce(quadrotor, quadrotor_data, EDMDcParams(order=4, training_runs=4, permute_inputs=True,
                                                                     propagation="koopman"), Ts)
    assert koopman.order == 29 and koopman.basis is None
    assert koopman.project(quadrotor_data.train.X[:, 0]).shape == (29,)


@pytest.mark.parametrize("propagation", ["relift", "koopman"])
def test_edmdc_predictor_as_a_casadi_graph(quadrotor, quadrotor_data, propagation):
    """The step and output an NMPC differentiates are the numeric ones, and so are their
    Jacobians, at hover (φ = 0: the small-angle branch of Rodrigues) and away from it."""
    ca = pytest.importorskip("casadi")
    Ts = quadrotor_data.sample_time
    rom = EDMDc().reduce(quadrotor, quadrotor_data, EDMDcParams(order=2, observables=["thrust_direction", "rotation",
                                                                "gyroscopic", "attitude_rates"],
                                                                propagation=propagation), Ts)
    r, u = ca.SX.sym("r", rom.order), ca.SX.sym("u", 4)
    step = ca.Function("step", [r, u], [rom.step(r, u), ca.jacobian(rom.step(r, u), ca.vertcat(r, u))])
    output = ca.Function("output", [r], [rom.output(r)])
    rng = np.random.default_rng(3)
    r_op = rom.project(quadrotor_data.train.X[:, 0])
    for k, scale in enumerate((0.0, 1e-6, 0.3)):
        r0, u0 = r_op + scale * rng.standard_normal(rom.order), 0.01 * k * rng.standard_normal(4)
        value, jac = (np.asarray(v) for v in step(r0, u0))
        np.testing.assert_allclose(value.ravel(), rom.step(r0, u0), rtol=1e-12, atol=1e-12)
        h = 1e-6
        numeric = np.column_stack([(rom.step(r0 + h * e[:rom.order], u0 + h * e[rom.order:])
                                    - rom.step(r0 - h * e[:rom.order], u0 - h * e[rom.order:])) / (2 * h)
                                   for e in np.eye(rom.order + 4)])
        np.testing.assert_allclose(jac, numeric, rtol=0, atol=1e-6 * max(1.0, np.abs(numeric).max()))
        np.testing.assert_allclose(np.asarray(output(r0)).ravel(), rom.output(r0), rtol=1e-12, atol=1e-12)


def test_edmdc_is_linear_in_its_operators_and_the_rls_update_replaces_them(quadrotor, quadrotor_data):
    """The re-lifted step is A φ(s) + B u on the dictionary (what RLS regresses on), and the
    adaptation stage's ``rls_update`` builds the predictor on new operators: its step follows
    them, the rows relift never uses stay, the linearized check is reported."""
    from aurora_flow.contracts import LinearInOperators
    from aurora_flow.stages import adaptation

    Ts = quadrotor_data.sample_time
    rom = EDMDc().reduce(quadrotor, quadrotor_data, EDMDcParams(order=2), Ts)
    assert isinstance(rom, LinearInOperators)
    A, B = rom.operators
    assert A.shape == (rom.order, rom.info["dictionary_size"]) and B.shape == (rom.order, 4)
    rng = np.random.default_rng(5)
    s, u = 0.01 * rng.standard_normal(rom.order), 0.01 * rng.standard_normal(4)
    np.testing.assert_allclose(rom.step(s, u), A @ rom.regressor(s) + B @ u, rtol=1e-13, atol=1e-15)
    A_new, B_new = 1.01 * A, 0.9 * B
    out = adaptation.run({"operation": "rls_update", "Ad": adaptation.encode_array(A_new),
                          "Bd": adaptation.encode_array(B_new), "samples": 7}, {"system": quadrotor, "rom": rom})
    new = out.artifact
    np.testing.assert_allclose(new.step(s, u), A_new @ rom.regressor(s) + B_new @ u, rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(new.A[rom.order:], rom.A[rom.order:])
    assert new.info["rls_samples"] == 7 and out.report["relative_change"] > 0.01
    assert [c["name"] for c in out.report["checks"]] == ["spectral_radius"]
    wrong = adaptation.encode_array(A_new[:, :-1])
    with pytest.raises(StageFailure, match="do not match"):
        adaptation.run({"operation": "rls_update", "Ad": wrong, "Bd": adaptation.encode_array(B_new)},
                       {"system": quadrotor, "rom": rom})


# --------------------------------------------------------------------------- pipelines


@pytest.mark.parametrize("robot", ["panda", "tiago", "quadrotor"])
def test_robot_pipelines_validate(robot):
    from pathlib import Path

    from aurora_flow import api

    path = Path(__file__).resolve().parents[2] / "pipelines" / f"{robot}.yaml"
    pipeline = api.validate(path)
    assert pipeline.spec.data.validation_experiments == 15


def _shipped_run(robot: str, tmp_path, j_max: float) -> dict:
    """Run ``pipelines/<robot>.yaml``: 8 scenarios on the full model, each stable, inside its
    limits and below ``j_max``; returns the run record."""
    from pathlib import Path

    from aurora_flow import api

    path = Path(__file__).resolve().parents[2] / "pipelines" / f"{robot}.yaml"
    outcome = api.run(path, out=tmp_path / "out", cache_dir=tmp_path / "cache")
    assert outcome.ok
    result = outcome.result
    scenarios = result["evaluation"]["scenarios"]
    assert len(scenarios) == 8
    for scenario in scenarios:
        assert scenario["stable"] and not scenario["input_constraint_violation"], scenario
        assert scenario["j_track"] < j_max, scenario
    return result


def _full_order_check(result: dict) -> dict:
    return {c["name"]: c for c in result["control"]["verification"]}["full_order_spectral_radius"]


@pytest.mark.slow  # about 90 s: 16 open-loop flights, the EDMDc fit and 8 closed-loop scenarios of 6 s
def test_the_shipped_quadrotor_pipeline_tracks_every_flight_path(tmp_path):
    """Real-time NMPC on the EDMDc predictor: every solve converges (no fallback to the shifted
    plan), and every flight path is tracked."""
    result = _shipped_run("quadrotor", tmp_path, j_max=10.0)  # measured 1.1-3.7 %
    assert result["control"]["controller"] == "nonlinear_mpc"
    for scenario in result["evaluation"]["scenarios"]:
        assert scenario["controller_stats"]["solves"] == 1200 and scenario["controller_stats"]["fallbacks"] == 0
    full = _full_order_check(result)
    assert full["value"] < 1.0001  # measured 1.0000166 (LQR: 1.0000025): the cord's undamped transverse modes, which no rotor reaches
    if not full["passed"]:
        assert any(r.startswith("bounded only over the simulated horizon") for r in result["verdict"]["reasons"])


@pytest.mark.slow  # about 150 s: 16 stabilized experiments at 5 kHz, 9 training runs, 8 scenarios of 4 s
def test_the_shipped_tiago_pipeline_tracks_every_arm_trajectory(tmp_path):
    result = _shipped_run("tiago", tmp_path, j_max=10.0)  # measured 0.051-3.2 %
    assert result["control"]["controller"] == "lqr" and result["control"]["linearized"]
    assert _full_order_check(result)["value"] < 1.0 + 1e-9  # the free base's position: an integrator nothing acts on
