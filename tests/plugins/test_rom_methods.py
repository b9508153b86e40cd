"""ROM-method plugins (balanced_truncation, dmdc, sindy, pod_galerkin) against independent references."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp
from pydantic import ValidationError

from aurora_flow import testing
from aurora_flow.algorithms.discretization import zoh
from aurora_flow.contracts import Dataset, LinearROM, LinearSystem, SystemMetadata, Trajectory
from aurora_flow.registry import default_registry
from aurora_flow.spec import ROMValidationSpec
from aurora_flow.stages import rom as rom_stage

METHODS = ("pod_galerkin", "balanced_truncation", "dmdc", "sindy")


def _plugin(name):
    return default_registry().get("rom_method", name)


def _reduce(name, system, data, **params):
    plugin = _plugin(name)
    return plugin.reduce(system, data, plugin.Params(**params), data.sample_time)


def _dense(M):
    return np.asarray(M.toarray() if sp.issparse(M) else M, dtype=float)


def _tf(A, B, C, D, E, s):
    A = _dense(A)
    E = np.eye(A.shape[0]) if E is None else _dense(E)
    return _dense(C) @ np.linalg.solve(s * E - A, _dense(B)) + (0.0 if D is None else D)


def _rom_tf(rom, s):
    return rom.Cr @ np.linalg.solve(s * np.eye(rom.order) - rom.Ar, rom.Br) + rom.Dr


def _meta(n, m, p, Ts, tau, descriptor=False):
    return SystemMetadata(name="gen", linear=True, origin="ODE", n_states=n, n_inputs=m, n_outputs=p,
                          descriptor=descriptor, sample_time=Ts, dominant_time_constant=tau,
                          fastest_time_constant=Ts * 20)


def _experiment(system, U, Ts):
    E = None if system.E is None else _dense(system.E)
    A, B = _dense(system.A), _dense(system.B)
    Ad, Bd = zoh(A, B, Ts, E)
    X = np.zeros((system.n, U.shape[0] + 1))
    for k in range(U.shape[0]):
        X[:, k + 1] = Ad @ X[:, k] + Bd @ U[k]
    return Trajectory(np.arange(U.shape[0] + 1) * Ts, U, X, (_dense(system.C) @ X).T)


def _random_dataset(system, Ts, K=400, seed=0):
    rng = np.random.default_rng(seed)
    U = [np.repeat(rng.choice([-1.0, 1.0], size=(K // 5 + 1, system.m)), 5, axis=0)[:K] for _ in range(2)]
    return Dataset(_experiment(system, U[0], Ts), _experiment(system, U[1], Ts), Ts, "random_binary")


def _descriptor_system(n=30, m=2, p=2, seed=0):
    """1-D FEM heat equation: SND stiffness A, SPD mass E (a small rail-like descriptor model)."""
    h = 1.0 / (n + 1)
    A = sp.diags([np.ones(n - 1), -2 * np.ones(n), np.ones(n - 1)], [-1, 0, 1], format="csr") / h * 0.05
    E = sp.diags([np.ones(n - 1), 4 * np.ones(n), np.ones(n - 1)], [-1, 0, 1], format="csr") * (h / 6)
    rng = np.random.default_rng(seed)
    B, C = rng.standard_normal((n, m)), rng.standard_normal((p, n))
    lam = sla.eigvals(_dense(A), _dense(E)).real
    tau = 1.0 / np.min(-lam)
    return LinearSystem(A=A, B=B, C=C, E=E, metadata=_meta(n, m, p, tau / 100, tau, descriptor=True))


# --------------------------------------------------------------------------- all methods


@pytest.mark.parametrize("name", METHODS)
def test_shapes_stability_and_statespace_export(name):
    import control

    system = testing.tiny_system()
    data = testing.tiny_dataset(system)
    rom = _reduce(name, system, data)
    r, n, m, p = rom.order, system.n, system.m, system.p
    assert rom.Ad.shape == (r, r) and rom.Bd.shape == (r, m) and rom.Cr.shape == (p, r) and rom.Dr.shape == (p, m)
    assert rom.basis.shape == (n, r) and rom.left_basis.shape == (n, r)
    assert np.max(np.abs(np.linalg.eigvals(rom.Ad))) < 1.0
    if rom.Ar.size:  # Ad is the ZOH of (Ar, Br)
        Ad, Bd = zoh(rom.Ar, rom.Br, rom.sample_time, rom.Er)
        np.testing.assert_allclose(Ad, rom.Ad, atol=1e-9)
        np.testing.assert_allclose(Bd, rom.Bd, atol=1e-9 * max(1.0, np.abs(rom.Bd).max()))
    ss = rom.to_statespace()
    assert isinstance(ss, control.StateSpace) and math.isclose(ss.dt, rom.sample_time)
    z = np.exp(1j * 0.3)
    np.testing.assert_allclose(ss(z), rom.Cr @ np.linalg.solve(z * np.eye(r) - rom.Ad, rom.Bd) + rom.Dr, rtol=1e-10)
    checks = {c.name: c for c in rom_stage.validate(rom, system, data, ROMValidationSpec().model_dump())}
    assert checks["spectral_radius"].passed and checks["l2_error"].passed and checks["hinf_relative"].passed


@pytest.mark.parametrize("name", METHODS)
def test_pymor_export(name):
    pytest.importorskip("pymor")
    system = testing.tiny_system()
    rom = _reduce(name, system, testing.tiny_dataset(system))
    w = 2.0
    if rom.Ar.size:
        G = rom.to_pymor().transfer_function.eval_tf(1j * w)
        np.testing.assert_allclose(G, _rom_tf(rom, 1j * w), rtol=1e-9)
    Gd = rom.to_pymor(discrete=True)
    assert math.isclose(Gd.sampling_time, rom.sample_time)
    z = np.exp(1j * w * rom.sample_time)
    np.testing.assert_allclose(Gd.transfer_function.eval_tf(z),
                               rom.Cr @ np.linalg.solve(z * np.eye(rom.order) - rom.Ad, rom.Bd) + rom.Dr, rtol=1e-9)


def test_pymor_export_discrete_only_rom():
    pytest.importorskip("pymor")
    Ad = np.diag([0.5, -0.4])  # a negative real eigenvalue: no real continuous preimage
    rom = LinearROM("dmdc", None, None, np.zeros((0, 0)), np.zeros((0, 1)), np.ones((1, 2)), np.zeros((1, 1)),
                    Ad, np.ones((2, 1)), 0.1)
    model = rom.to_pymor()
    assert model.sampling_time == 0.1
    np.testing.assert_allclose(model.transfer_function.eval_tf(1.0), [[1 / 0.5 + 1 / 1.4]], rtol=1e-12)


# --------------------------------------------------------------------------- balanced truncation


def test_bt_error_bound_and_projection_descriptor():
    system = _descriptor_system()
    data = _random_dataset(system, system.metadata.sample_time)
    rom = _reduce("balanced_truncation", system, data, order=6, method="bfsr")
    hsv = np.asarray(rom.info["hsv"])
    assert np.all(np.diff(hsv) <= 0) and hsv.size == system.n
    assert rom.info["error_bound"] == pytest.approx(2 * hsv[6:].sum())
    assert not rom.info["bound_is_lower_estimate"] and rom.info["gramian_solver"] == "dense"
    assert np.linalg.eigvals(rom.Ar).real.max() < 0
    omegas = np.concatenate([[0.0], np.logspace(-3, 4, 300)])
    err = max(np.linalg.norm(_tf(system.A, system.B, system.C, None, system.E, 1j * w) - _rom_tf(rom, 1j * w), 2)
              for w in omegas)
    assert hsv[6] * 0.5 <= err <= rom.info["error_bound"] * (1 + 1e-8)
    # left_basis = E^T W, so project(x) = W^T E x and project(lift(r)) = r
    r = np.arange(1.0, 7.0)
    np.testing.assert_allclose(rom.project(rom.lift(r)), r, atol=1e-9)


def test_bt_tolerance_criteria_and_params():
    system = testing.tiny_system()
    data = testing.tiny_dataset(system)
    rom = _reduce("balanced_truncation", system, data, tol=1e-3)
    assert rom.info["error_bound"] <= 1e-3 and rom.info["criterion"] == {"tol": 1e-3}
    default = _reduce("balanced_truncation", system, data)
    assert default.info["error_bound"] <= 0.01 * default.info["hsv"][0]
    with pytest.raises(ValidationError):
        _plugin("balanced_truncation").Params(order=3, rel_tol=0.1)
    assert _plugin("balanced_truncation").preferred_excitation in ("impulse", "step")


def test_bt_does_not_split_hsv_pairs():
    """A modal system of lightly damped modes has HSVs in near-equal pairs; tol-orders are even."""
    rng = np.random.default_rng(3)
    w = np.sort(rng.uniform(1, 30, 8))
    blocks = [np.array([[-0.01 * wi, wi], [-wi, -0.01 * wi]]) for wi in w]
    A = sp.block_diag(blocks, format="csr")
    system = LinearSystem(A=A, B=rng.standard_normal((16, 1)), C=rng.standard_normal((1, 16)),
                          metadata=_meta(16, 1, 1, 0.005, 10.0))
    data = _random_dataset(system, 0.005, K=50)
    for rel_tol in (0.3, 0.1, 0.03):
        rom = _reduce("balanced_truncation", system, data, rel_tol=rel_tol)
        assert rom.order % 2 == 0 and rom.info["gramian_solver"] == "modal"


def test_bt_report_in_rom_stage():
    system = testing.tiny_system()
    data = testing.tiny_dataset(system)
    out = rom_stage.run({"plugin": "balanced_truncation", "params": {"order": 4},
                         "validation": ROMValidationSpec().model_dump()}, {"system": system, "data": data})
    report = json.loads(json.dumps(out.report))
    assert report["method"] == "balanced_truncation" and report["order"] == 4
    assert isinstance(report["hsv"], list) and 4 <= len(report["hsv"]) <= system.n  # numerical rank
    assert report["hsv"] == sorted(report["hsv"], reverse=True)
    names = {c["name"] for c in report["validation"]}
    assert {"spectral_radius", "l2_error", "hinf_relative", "hinf_absolute", "pole_error"} <= names
    assert all({"name", "value", "threshold", "passed"} <= set(c) for c in report["validation"])


def test_bt_cdplayer(benchmark_dir):
    import scipy.io as sio

    mats = sio.loadmat(benchmark_dir / "cdplayer.mat")
    system = LinearSystem(A=sp.csr_matrix(mats["A"]), B=_dense(mats["B"]), C=_dense(mats["C"]),
                          metadata=_meta(120, 2, 2, 1e-3, 4.43))
    data = _random_dataset(system, system.metadata.sample_time, K=50)
    rom = _reduce("balanced_truncation", system, data, order=12)
    assert rom.info["gramian_solver"] == "modal"  # CD player is in (permuted) 2x2 modal form
    assert np.linalg.eigvals(rom.Ar).real.max() < 0 and np.max(np.abs(np.linalg.eigvals(rom.Ad))) < 1
    err = max(np.linalg.norm(_tf(system.A, system.B, system.C, None, None, 1j * w) - _rom_tf(rom, 1j * w), 2)
              for w in np.logspace(-1, 6, 200))
    assert err <= rom.info["error_bound"] * (1 + 1e-6)


@pytest.mark.slow
def test_bt_rail_1357_lowrank(benchmark_dir):
    plugin = default_registry().get("system", "steel_profile")
    system = plugin.build(plugin.Params(refinement=1357), data_dir=str(benchmark_dir))
    data = _random_dataset(testing.tiny_system(), 0.01, K=20)  # BT uses no data
    rom = _reduce("balanced_truncation", system, data.__class__(data.train, data.validation, 2.0, "none"), order=20)
    assert rom.info["lowrank"] and rom.info["bound_is_lower_estimate"] and rom.info["gramian_solver"] == "lowrank_adi"
    assert rom.info["hsv"][0] == pytest.approx(0.19053322, rel=1e-6)
    np.testing.assert_allclose(rom.project(rom.lift(np.ones(20))), np.ones(20), atol=1e-8)
    assert np.max(np.abs(np.linalg.eigvals(rom.Ad))) < 1
    from scipy.sparse.linalg import spsolve

    for w in (1e-4, 1e-2):
        g = system.C @ spsolve(sp.csc_matrix(1j * w * system.E - system.A), system.B.astype(complex))
        assert np.linalg.norm(g - _rom_tf(rom, 1j * w), 2) <= rom.info["error_bound"] * 1.01


# --------------------------------------------------------------------------- DMDc


def test_dmdc_recovers_linear_system():
    rng = np.random.default_rng(1)
    n, m, p, Ts = 6, 2, 2, 0.05
    A = rng.standard_normal((n, n))
    A -= (np.linalg.eigvals(A).real.max() + 0.5) * np.eye(n)
    system = LinearSystem(A=A, B=rng.standard_normal((n, m)), C=rng.standard_normal((p, n)),
                          metadata=_meta(n, m, p, Ts, 2.0))
    data = _random_dataset(system, Ts, K=300)
    rom = _reduce("dmdc", system, data, energy=1.0)
    assert rom.order == n and rom.info["continuous_equivalent"]
    Ad, _ = zoh(A, system.B, Ts)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(rom.Ad)), np.sort_complex(np.linalg.eigvals(Ad)),
                               rtol=1e-8)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(rom.Ar)), np.sort_complex(np.linalg.eigvals(A)),
                               rtol=1e-7)
    for w in (0.0, 1.0, 10.0):  # continuous equivalent = the true transfer function
        np.testing.assert_allclose(_rom_tf(rom, 1j * w), _tf(A, system.B, system.C, None, None, 1j * w), rtol=1e-7)


def test_dmdc_refuses_subsampled_snapshots():
    system = testing.tiny_system()
    data = testing.tiny_dataset(system)
    thin = Trajectory(data.train.t, data.train.U, data.train.X[:, ::2], data.train.Y)
    with pytest.raises(ValueError, match="consecutive snapshots"):
        _reduce("dmdc", system, Dataset(thin, data.validation, data.sample_time, "x"))


# --------------------------------------------------------------------------- SINDy


def test_sindy_linear_close_to_pod_galerkin():
    system = testing.tiny_system()
    data = testing.tiny_dataset(system)
    pod = _reduce("pod_galerkin", system, data)
    for derivative in ("finite_difference", "discrete"):  # data-optimal fit vs Galerkin: closure error ~5 %
        rom = _reduce("sindy", system, data, derivative=derivative)
        assert not rom.info["nonlinear"] and rom.order == pod.order
        np.testing.assert_allclose(np.abs(rom.basis.T @ pod.basis), np.eye(rom.order), atol=1e-10)  # same POD basis
        S = np.diag(np.sign(np.diag(rom.basis.T @ pod.basis)))
        for a, b in ((S @ rom.Ar @ S, pod.Ar), (S @ rom.Br, pod.Br), (S @ rom.Ad @ S, pod.Ad)):
            assert np.linalg.norm(a - b) <= 0.1 * np.linalg.norm(b)


def test_sindy_nonlinear_interface():
    from aurora_flow_plugins.rom_methods.sindy import nonlinear_model

    system = testing.tiny_system()
    data = testing.tiny_dataset(system)
    rom = _reduce("sindy", system, data, degree=2, threshold=0.0)
    assert rom.info["nonlinear"] and rom.info["sindy_degree"] == 2
    json.dumps({k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in rom.info.items()})
    model = nonlinear_model(rom.info, rom.sample_time)
    A, B = model.linearize()
    np.testing.assert_allclose(A, rom.Ar)
    np.testing.assert_allclose(B, rom.Br)
    r, u = 1e-6 * np.ones(rom.order), 1e-6 * np.ones(system.m)  # near 0 the model is its linearization
    np.testing.assert_allclose(model.rhs(r, u), A @ r + B @ u, rtol=1e-4, atol=1e-12)
