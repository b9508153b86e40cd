"""The nonlinear half of the core on a real PDE: the Burgers system, its POD-DEIM ROM, offset-free
NMPC on that ROM, and the stages that pick their checks by capability."""

import numpy as np
import pytest
import scipy.sparse as sp
import yaml

from aurora_flow import api
from aurora_flow.contracts import LinearSystem, NonlinearSystem, Semilinear
from aurora_flow.registry import default_registry
from aurora_flow.spec import DataSpec, ROMValidationSpec
from aurora_flow.stages import data as data_stage, plant, rom as rom_stage

REG = default_registry()


def _system(n=120, **params):
    plugin = REG.get("system", "burgers")
    return plugin.build(plugin.Params(n=n, **params))


def _data(system, experiments=3, amplitude=0.5):
    cfg = DataSpec().model_dump(mode="json", exclude={"excitation"})
    cfg.update(excitation={"plugin": "multisine", "params": {}}, sample_time=None, amplitude=amplitude,
               validation_experiments=experiments)
    return data_stage.run(cfg, {"system": system}).artifact


def _rom(system, data, order=10, deim_order=10):
    plugin = REG.get("rom_method", "pod_deim")
    return plugin.reduce(system, data, plugin.Params(order=order, deim_order=deim_order), data.sample_time)


def test_burgers_is_semilinear_and_rebuilt_at_other_viscosities():
    system = _system()
    assert isinstance(system, NonlinearSystem) and isinstance(system, Semilinear)
    rng = np.random.default_rng(0)
    x, u = rng.standard_normal(system.n), rng.standard_normal(system.m)
    parts = system.linear_operator() @ x + system.input_operator() @ u + system.nonlinear_operator() @ system.nonlinearity()(x)
    assert np.allclose(parts, system.rhs(x, u), rtol=1e-12, atol=1e-9)
    thicker = system.at({"viscosity": 1.2})
    assert thicker.ops.nu == pytest.approx(1.2 * system.ops.nu) and dict(thicker.scales) == {"viscosity": 1.2}
    lin = system.linearize(np.zeros(system.n), np.zeros(system.m))
    assert isinstance(lin, LinearSystem) and abs(lin.A - system.jacobian(np.zeros(system.n), u)).max() == 0
    with pytest.raises(KeyError, match="viscosity"):
        system.at({"mass": 1.1})


def test_a_nonlinear_plant_takes_an_input_disturbance_as_an_added_input():
    system = _system(n=60)
    x, u, w = np.full(60, 0.1), np.full(4, 0.2), np.full(4, 0.3)
    disturbed = plant.stepper(system, 0.025, disturbance="input")
    direct = plant.stepper(system, 0.025)
    assert np.allclose(disturbed.step(x, np.concatenate([u, w])), direct.step(x, u + w), rtol=1e-9)
    with pytest.raises(ValueError, match="input channel"):
        plant.stepper(system, 0.025, disturbance=sp.eye(60))


def test_data_stage_starts_from_the_trim_and_keeps_every_validation_run():
    system = _system()
    data = _data(system, experiments=4)
    assert len(data.validations) == 4
    starts = {tuple(np.round(t.X[:, 0], 12)) for t in (data.train, *data.validations)}
    assert starts == {tuple(np.round(system.equilibrium(np.zeros(system.m)), 12))}
    inputs = [t.U for t in data.validations]
    assert all(not np.array_equal(inputs[0], other) for other in inputs[1:])  # different seeds


def test_pod_deim_with_every_point_is_the_exact_galerkin_projection():
    system = _system(n=48)
    data = _data(system, experiments=1)
    rom = _rom(system, data, order=8, deim_order=48)
    rng = np.random.default_rng(1)
    r, u = 0.3 * rng.standard_normal(8), rng.standard_normal(4)
    Phi = rom.basis
    assert np.allclose(rom.rhs(r, u), Phi.T @ system.rhs(Phi @ r, u), rtol=1e-8, atol=1e-10)
    J = Phi.T @ (system.jacobian(Phi @ r, u) @ Phi)
    assert np.allclose(rom.jacobian(r), J, rtol=1e-6, atol=1e-8)


def test_pod_deim_cost_does_not_touch_n_and_it_predicts_unseen_runs():
    system = _system(n=400)
    data = _data(system, experiments=5)
    rom = _rom(system, data)
    r, m = rom.order, rom.indices.size
    assert rom.Ar.shape == (r, r) and rom.M.shape == (r, m) and rom.Phi_P.shape == (m, r)
    checks = {c.name: c for c in rom_stage.validate(rom, system, data, ROMValidationSpec().model_dump())}
    assert set(checks) == {"nrmse", "spectral_radius", "linearization_error", "energy"}
    assert checks["nrmse"].passed and checks["nrmse"].value < 0.05, checks["nrmse"]
    assert "worst of 5" in checks["nrmse"].detail
    assert checks["linearization_error"].passed


def test_the_exponential_step_is_exact_on_the_linear_part_and_predicts_unseen_runs():
    """Exponential Euler: with g ≡ 0 the step is the ZOH discretization of (A_r, B_r); on the
    Burgers runs it passes the same validation as the RK4 step, with one g evaluation per step."""
    from aurora_flow.algorithms.discretization import zoh
    from dataclasses import replace

    system = _system(n=400)
    data = _data(system, experiments=5)
    plugin = REG.get("rom_method", "pod_deim")
    rom = plugin.reduce(system, data, plugin.Params(order=10, deim_order=10, integrator="exponential"),
                        data.sample_time)
    assert rom.info["integrator"] == "exponential"
    Ad, Bd = zoh(rom.Ar, rom.Br, rom.sample_time)
    linear = replace(rom, g=lambda z: 0.0 * z)
    rng = np.random.default_rng(0)
    r, u = rng.standard_normal(rom.order), rng.standard_normal(system.m)
    assert np.allclose(linear.step(r, u), Ad @ r + Bd @ u, rtol=1e-10, atol=1e-12)
    checks = {c.name: c for c in rom_stage.validate(rom, system, data, ROMValidationSpec().model_dump())}
    assert checks["nrmse"].passed and checks["nrmse"].value < 0.05, checks["nrmse"]


def test_pod_deim_needs_the_semilinear_structure():
    heat = REG.get("system", "heat2d").build(REG.get("system", "heat2d").Params(n=6))
    data = _data(_system(n=36), experiments=1)
    with pytest.raises(TypeError, match="Semilinear"):
        REG.get("rom_method", "pod_deim").reduce(heat, data, REG.get("rom_method", "pod_deim").Params(), 0.025)


def test_nmpc_linearized_law_predicts_the_solver_and_closes_a_stable_loop():
    pytest.importorskip("casadi")
    system = _system(n=200)
    data = _data(system, experiments=1)
    rom = _rom(system, data)
    plugin = REG.get("controller", "nonlinear_mpc")
    ctrl = plugin.design(rom, data, system.metadata, plugin.Params(rho=0.1))
    assert max(abs(np.linalg.eigvals(ctrl.closed_loop_matrix()))) < 1.0
    solver = ctrl.solver("rti", 30)
    y0 = rom.output(ctrl.r_op)
    delta = 3e-3 * np.linspace(-1.0, 1.0, rom.order)
    solver.reset()
    moved = solver.solve(ctrl.r_op + delta, y0).u0
    solver.reset()
    base = solver.solve(ctrl.r_op, y0).u0
    assert np.allclose(moved - base, ctrl.G_r @ delta, rtol=0.05, atol=1e-6)


def _burgers_pipeline(tmp_path, n=200):
    doc = yaml.safe_load(open("pipelines/burgers.yaml"))
    doc["system"]["params"]["n"] = n
    doc["data"]["validation_experiments"] = 3
    doc["evaluation"].update(duration=3.0, plot=False, scenarios=[{"name": "nominal"},
                                                                 {"name": "thick", "perturbation": {"viscosity": 1.2}}])
    path = tmp_path / "burgers.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_the_burgers_pipeline_runs_end_to_end_and_reruns_from_cache(tmp_path):
    pytest.importorskip("casadi")
    path = _burgers_pipeline(tmp_path)
    first = api.run(path, out=tmp_path / "o", cache_dir=tmp_path / "c")
    assert first.ok, [n for n in first.result["nodes"] if n["status"] != "executed"]
    result = first.result
    assert {c["name"] for c in result["rom"]["validation"]} == {"nrmse", "spectral_radius", "linearization_error",
                                                                "energy"}
    assert {c["name"] for c in result["control"]["verification"]} >= {"closed_loop_spectral_radius",
                                                                      "sigma_min_return_difference"}
    for scenario in result["evaluation"]["scenarios"]:
        assert scenario["stable"] and scenario["j_track"] < 5.0, scenario
        assert scenario["controller_stats"]["solves"] > 0
    again = api.run(path, out=tmp_path / "o2", cache_dir=tmp_path / "c")
    assert {n["status"] for n in again.result["nodes"]} == {"cached"}


def test_the_central_agent_picks_pod_deim_and_nmpc_for_a_nonlinear_pde_and_lqr_for_a_linear_one():
    from aurora_flow.design import design

    nonlinear = design("Regulate the velocity of a viscous Burgers flow, a nonlinear 1-D PDE, with 4 actuators")
    assert (nonlinear.profile.system, nonlinear.choice.rom_method, nonlinear.choice.controller) == (
        "burgers", "pod_deim", "nonlinear_mpc")
    linear = design("Thermal regulation of a 2-D heat plate with four heaters")
    assert linear.choice.rom_method == "pod_galerkin" and linear.choice.controller == "lqr"
