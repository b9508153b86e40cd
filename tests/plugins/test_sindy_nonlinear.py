"""``sindy`` with ``model: nonlinear``: the identified polynomial model as a ReducedModel on the
Burgers PDE (prediction, CasADi evaluation, linearization, pickling), and ``model: linear``
unchanged."""

import pickle

import numpy as np
import pytest
from pydantic import ValidationError

from aurora_flow import testing
from aurora_flow.algorithms.discretization import zoh, zoh_inverse
from aurora_flow.algorithms.pod import pod
from aurora_flow.algorithms.sindy import sindy_fit
from aurora_flow.contracts import LinearROM
from aurora_flow.registry import default_registry
from aurora_flow.spec import DataSpec, ROMValidationSpec
from aurora_flow.stages import data as data_stage, rom as rom_stage
from aurora_flow_plugins.rom_methods.sindy import SINDyROM, nonlinear_model, zoh_midpoint_inputs

REG = default_registry()
ORDER = 8


@pytest.fixture(scope="module")
def burgers():
    plugin = REG.get("system", "burgers")
    system = plugin.build(plugin.Params(n=150))
    cfg = DataSpec().model_dump(mode="json", exclude={"excitation"})
    cfg.update(excitation={"plugin": "multisine", "params": {}}, sample_time=None, amplitude=0.5,
               validation_experiments=5)
    return system, data_stage.run(cfg, {"system": system}).artifact


def _reduce(name, system, data, **params):
    plugin = REG.get("rom_method", name)
    return plugin.reduce(system, data, plugin.Params(**params), data.sample_time)


def _nrmse(rom, system, data):
    checks = {c.name: c for c in rom_stage.validate(rom, system, data, ROMValidationSpec().model_dump())}
    assert "worst of 5" in checks["nrmse"].detail
    return checks["nrmse"]


@pytest.mark.parametrize("derivative", ["finite_difference", "discrete"])
def test_nonlinear_sindy_predicts_burgers_where_its_linearization_cannot(burgers, derivative):
    system, data = burgers
    nonlinear = _reduce("sindy", system, data, order=ORDER, degree=2, model="nonlinear", derivative=derivative)
    linearized = _reduce("sindy", system, data, order=ORDER, degree=2, derivative=derivative)
    linear_fit = _reduce("sindy", system, data, order=ORDER, derivative=derivative)
    assert isinstance(nonlinear, SINDyROM) and isinstance(linearized, LinearROM)
    assert nonlinear.order == linearized.order == linear_fit.order == ORDER and nonlinear.info["nonlinear"]
    assert set(linearized.info) <= set(nonlinear.info)
    nl = _nrmse(nonlinear, system, data)
    assert nl.passed, nl
    for linear in (linearized, linear_fit):  # the degree-2 model at 0, and the best linear fit (degree 1)
        lin = _nrmse(linear, system, data)
        assert nl.value < lin.value, (nl, lin)


def test_step_is_rk4_of_the_identified_model(burgers):
    system, data = burgers
    rom = _reduce("sindy", system, data, order=ORDER, degree=2, model="nonlinear")
    model = nonlinear_model(rom.info, rom.sample_time)
    rng = np.random.default_rng(0)
    r, u = 0.3 * rng.standard_normal(ORDER), rng.standard_normal(system.m)
    np.testing.assert_allclose(rom.rhs(r, u), model.rhs(r, u), rtol=1e-12, atol=1e-12)
    h = rom.sample_time / rom.substeps
    expected = r
    for _ in range(rom.substeps):
        expected = model.step(expected, u, h)
    np.testing.assert_allclose(rom.step(r, u), expected, rtol=1e-12, atol=1e-12)
    assert rom.substeps == rom.info["rk4_substeps"]
    assert rom.sample_time * max(abs(np.linalg.eigvals(rom.A))) <= 2.5 * rom.substeps


@pytest.mark.parametrize("symbolic", ["SX", "MX"])
@pytest.mark.parametrize("options", [dict(degree=2), dict(degree=3, include_bias=True, derivative="discrete")])
def test_step_evaluates_on_casadi_symbols(burgers, symbolic, options):
    ca = pytest.importorskip("casadi")
    system, data = burgers
    order = 4 if options["degree"] == 3 else ORDER
    rom = _reduce("sindy", system, data, order=order, model="nonlinear", **options)
    model = nonlinear_model(rom.info, rom.sample_time)
    kind = getattr(ca, symbolic)
    r_s, u_s = kind.sym("r", order), kind.sym("u", system.m)
    f = ca.Function("f", [r_s, u_s], [rom.step(r_s, u_s), rom.output(r_s)])
    rng = np.random.default_rng(1)
    for _ in range(3):
        r, u = 0.3 * rng.standard_normal(order), rng.standard_normal(system.m)
        r_next, y = (np.asarray(v).ravel() for v in f(r, u))
        np.testing.assert_allclose(r_next, rom.step(r, u), rtol=0, atol=1e-12)
        np.testing.assert_allclose(y, rom.output(r), rtol=0, atol=1e-12)
        np.testing.assert_allclose(rom.rhs(r, u), model.rhs(r, u), rtol=1e-12, atol=1e-12)


def test_linearization_is_the_jacobian_of_the_model_and_of_its_step(burgers):
    system, data = burgers
    rom = _reduce("sindy", system, data, order=ORDER, degree=2, model="nonlinear")
    linear = _reduce("sindy", system, data, order=ORDER, degree=2)
    at_zero = rom.linearize(np.zeros(ORDER), np.zeros(system.m))
    assert np.array_equal(at_zero.Ar, linear.Ar) and np.array_equal(at_zero.Br, linear.Br)
    M = rom.sample_time / rom.substeps * at_zero.Ar
    stage = np.eye(ORDER) + M / 2 + M @ M / 6 + M @ M @ M / 24  # RK4 of the linear part, one substep
    assert rom.substeps == 1
    np.testing.assert_allclose(at_zero.Ad, np.eye(ORDER) + M @ stage, rtol=0, atol=1e-8)
    np.testing.assert_allclose(at_zero.Bd, rom.sample_time * stage @ at_zero.Br, rtol=0, atol=1e-8)

    r0, u0 = rom.project(data.train.X[:, -1]), 0.2 * np.ones(system.m)
    lin = rom.linearize(r0, u0)
    h = 1e-6
    Ar = np.column_stack([(rom.rhs(r0 + h * e, u0) - rom.rhs(r0 - h * e, u0)) / (2 * h) for e in np.eye(ORDER)])
    Br = np.column_stack([(rom.rhs(r0, u0 + h * e) - rom.rhs(r0, u0 - h * e)) / (2 * h) for e in np.eye(system.m)])
    np.testing.assert_allclose(lin.Ar, Ar, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(lin.Br, Br, rtol=1e-6, atol=1e-6)
    assert not np.allclose(lin.Ar, at_zero.Ar, atol=1e-3)  # the state matters: the model is nonlinear
    delta = 1e-4 * np.linspace(-1.0, 1.0, ORDER)
    np.testing.assert_allclose(rom.step(r0 + delta, u0) - rom.step(r0, u0), lin.Ad @ delta, rtol=0, atol=1e-7)
    assert lin.Cr is rom.Cr and lin.basis is rom.basis and lin.sample_time == rom.sample_time


def test_discrete_model_steps_its_map_and_linearizes_exactly(burgers):
    system, data = burgers
    rom = _reduce("sindy", system, data, order=ORDER, degree=2, model="nonlinear", derivative="discrete")
    model = nonlinear_model(rom.info, rom.sample_time)
    r0, u0 = rom.project(data.train.X[:, -1]), 0.1 * np.ones(system.m)
    np.testing.assert_allclose(rom.step(r0, u0), model.rhs(r0, u0), rtol=1e-12, atol=1e-12)
    lin = rom.linearize(r0, u0)
    h = 1e-6
    Ad = np.column_stack([(rom.step(r0 + h * e, u0) - rom.step(r0 - h * e, u0)) / (2 * h) for e in np.eye(ORDER)])
    np.testing.assert_allclose(lin.Ad, Ad, rtol=1e-6, atol=1e-7)
    continuous = zoh_inverse(lin.Ad, lin.Bd, rom.sample_time)
    assert continuous is not None and np.allclose(lin.Ar, continuous[0]) and "rk4_substeps" not in rom.info


def test_nonlinear_rom_pickles_and_has_the_reduced_model_shapes(burgers):
    system, data = burgers
    rom = _reduce("sindy", system, data, order=ORDER, degree=2, model="nonlinear")
    again = pickle.loads(pickle.dumps(rom))
    r0, u0 = rom.project(data.train.X[:, -1]), np.ones(system.m)
    assert np.array_equal(again.step(r0, u0), rom.step(r0, u0))
    assert np.array_equal(again.info["sindy_coefficients"], rom.info["sindy_coefficients"])
    assert r0.shape == (ORDER,) and rom.lift(r0).shape == (system.n,) and rom.output(r0).shape == (system.p,)
    np.testing.assert_allclose(rom.output(r0), system.output(rom.lift(r0)), rtol=1e-12, atol=1e-14)
    lin = rom.linearize(r0, np.zeros(system.m))
    assert lin.Ad.shape == (ORDER, ORDER) and lin.Bd.shape == (ORDER, system.m) and lin.Dr.shape == (system.p, system.m)


def test_nonlinear_needs_a_nonlinear_library():
    with pytest.raises(ValidationError, match="degree"):
        REG.get("rom_method", "sindy").Params(model="nonlinear")


@pytest.mark.parametrize("options", [dict(), dict(derivative="discrete"), dict(degree=2),
                                     dict(degree=3, include_bias=True, derivative="discrete", threshold=0.01)])
def test_linear_model_is_the_jacobian_at_zero_as_before(options):
    system = testing.tiny_system()
    data = testing.tiny_dataset(system)
    rom = _reduce("sindy", system, data, **options)
    assert isinstance(rom, LinearROM)
    explicit = _reduce("sindy", system, data, model="linear", **options)
    # the pipeline of sindy's LinearROM, step by step from the algorithms
    X, U, Ts = data.train.X, data.train.U, data.sample_time
    derivative = options.get("derivative", "finite_difference")
    fit = dict(degree=options.get("degree", 1), derivative=derivative, alpha=0.0,
               include_bias=options.get("include_bias", False))
    Phi = pod(X, energy=0.995).basis
    R = (Phi.T @ X).T
    U_fit = zoh_midpoint_inputs(U) if derivative == "finite_difference" else np.vstack([U, U[-1:]])
    least_squares = sindy_fit(R, U_fit, Ts, threshold=0.0, **fit).coefficients
    threshold = options.get("threshold", 1e-4) * np.max(np.abs(least_squares))
    J_x, J_u = sindy_fit(R, U_fit, Ts, threshold=threshold, **fit).linearize()
    if derivative == "finite_difference":
        expected = dict(Ar=J_x, Br=J_u, Ad=zoh(J_x, J_u, Ts)[0], Bd=zoh(J_x, J_u, Ts)[1])
    else:
        expected = dict(Ad=J_x, Bd=J_u, Ar=zoh_inverse(J_x, J_u, Ts)[0], Br=zoh_inverse(J_x, J_u, Ts)[1])
    expected.update(basis=Phi, Cr=np.asarray(system.C @ Phi), Dr=system.dense_D())
    for name, value in expected.items():
        assert np.array_equal(getattr(rom, name), value), name
        assert np.array_equal(getattr(explicit, name), value), name
    assert "rk4_substeps" not in rom.info and rom.info.keys() == explicit.info.keys()
