"""System plugins: benchmark loading, metadata, parameter physics, θ(t) ramps, missing data."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.integrate import solve_ivp

from aurora_flow import datasets
from aurora_flow.algorithms.simulation import make_stepper
from aurora_flow.registry import default_registry
from aurora_flow_plugins.systems._structure import default_sample_time, dense, time_scales

REPO = Path(__file__).resolve().parents[2]
SLICOT = ("cdplayer", "building", "iss1r", "iss12a")
SHAPES = {"cdplayer": (120, 2, 2), "building": (48, 1, 1), "iss1r": (270, 3, 3), "iss12a": (1412, 3, 3),
          "steel_profile": (1357, 7, 6)}


def build(name: str, data_dir: Path | None, **params):
    plugin = default_registry().get("system", name)
    return plugin.build(plugin.Params.model_validate(params), data_dir=str(data_dir) if data_dir else None)


# --------------------------------------------------------------------------- loading


@pytest.mark.parametrize("name", list(SHAPES))
def test_benchmark_loads_with_shapes_metadata_and_sparse_A(benchmark_dir, name):
    system = build(name, benchmark_dir)
    n, m, p = SHAPES[name]
    assert (system.n, system.m, system.p) == (n, m, p)
    assert sp.issparse(system.A)
    meta = system.metadata
    assert (meta.n_states, meta.n_inputs, meta.n_outputs) == (n, m, p)
    assert meta.linear and meta.descriptor == (system.E is not None) == (name == "steel_profile")
    assert meta.origin == ("PDE" if name == "steel_profile" else "ODE")
    assert meta.input_limits is not None and len(meta.input_limits) == m
    assert all(lo < 0 < hi for lo, hi in meta.input_limits)
    assert meta.fastest_time_constant < meta.dominant_time_constant
    # f_s ≥ 20 f_max with f_max = 1 / (2π τ_fast), and not needlessly fine (within 1-2-5 rounding)
    ratio = (1.0 / meta.sample_time) * 2.0 * math.pi * meta.fastest_time_constant
    assert 20.0 <= ratio < 20.0 * 2.5 + 1e-9
    assert {p.name for p in system.parameters} == ({"conductivity"} if name == "steel_profile"
                                                   else {"mass", "damping", "actuator_gain", "modal_stiffness", "modal_damping"})


def test_steel_profile_descriptor_is_spd_pencil(benchmark_dir):
    system = build("steel_profile", benchmark_dir)
    assert sp.issparse(system.E)
    assert abs(system.A - system.A.T).max() == 0 and abs(system.E - system.E.T).max() == 0
    # slowest generalized pole of the published data (README: −1.797e-5)
    lam = spla.eigsh(sp.csc_matrix(system.A), k=1, M=sp.csc_matrix(system.E), sigma=0, which="LM",
                     return_eigenvectors=False)
    assert lam[0] == pytest.approx(-1.797e-5, rel=1e-3)


@pytest.mark.parametrize("name", ["cdplayer", "building", "iss1r"])
def test_stored_time_constants_match_the_matrices(benchmark_dir, name):
    system = build(name, benchmark_dir)
    tau_dom, tau_fast = time_scales(system.A, system.B, system.C)
    assert system.metadata.dominant_time_constant == pytest.approx(tau_dom, rel=1e-5)
    assert system.metadata.fastest_time_constant == pytest.approx(tau_fast, rel=1e-5)
    assert system.metadata.sample_time == default_sample_time(tau_fast)


@pytest.mark.slow
@pytest.mark.parametrize("name, params", [("iss12a", {}), ("steel_profile", {"refinement": 1357})])
def test_stored_time_constants_match_the_matrices_large(benchmark_dir, name, params):
    system = build(name, benchmark_dir, **params)
    tau_dom, tau_fast = time_scales(system.A, system.B, system.C, system.E)
    assert system.metadata.dominant_time_constant == pytest.approx(tau_dom, rel=1e-4)
    assert system.metadata.fastest_time_constant == pytest.approx(tau_fast, rel=1e-4)


@pytest.mark.slow
def test_steel_profile_5177_loads(benchmark_dir):
    system = build("steel_profile", benchmark_dir, refinement=5177)
    assert (system.n, system.m, system.p) == (5177, 7, 6) and sp.issparse(system.A) and sp.issparse(system.E)
    assert system.metadata.sample_time == 0.5


def test_mat_and_matrixmarket_rail_files_agree(benchmark_dir):
    raw = datasets.read_matrix_file(benchmark_dir / "rail_1357" / "rail_1357.mat")
    assert datasets.matrix_fingerprint({k: raw[k] for k in "ABCE"}) == datasets.REGISTRY["rail_1357"].fingerprint
    assert sp.issparse(raw["A"]) and sp.issparse(raw["E"])


# --------------------------------------------------------------------------- parameter physics


def sorted_eigs(A) -> np.ndarray:
    lam = np.linalg.eigvals(dense(A))
    return lam[np.lexsort((lam.real, lam.imag))]


def block_eigs(A) -> np.ndarray:
    """Eigenvalues of a matrix that is block diagonal with 2×2 blocks on (2i, 2i+1) (ISS 12A)."""
    Ad = sp.csr_matrix(A)
    a, d = Ad.diagonal()[0::2], Ad.diagonal()[1::2]
    b, c = Ad.diagonal(1)[0::2], Ad.diagonal(-1)[0::2]
    tr, det = a + d, a * d - b * c
    disc = np.sqrt((tr**2 / 4 - det).astype(complex))
    lam = np.concatenate([tr / 2 + disc, tr / 2 - disc])
    return lam[np.lexsort((lam.real, lam.imag))]


@pytest.mark.parametrize("name", SLICOT)
def test_mass_and_damping_move_poles_as_physics_predicts(benchmark_dir, name):
    system = build(name, benchmark_dir)
    eigs = block_eigs if name == "iss12a" else sorted_eigs
    lam = eigs(system.A)
    zeta = -lam.real / np.abs(lam)
    light = zeta < 0.2  # all but the CD player's six ζ = 0.55 pairs
    assert light.mean() > 0.9
    # mass × 1.2: Re λ = −c/(2m) → Re λ / 1.2 (exact); ω_n → ω_n/√1.2, so |λ| of lightly damped
    # modes → |λ|/√1.2 (exact for first-order and ISS 12A forms; O(ζ²) for the CD player)
    heavy = eigs(system.at({"mass": 1.2}).A)
    np.testing.assert_allclose(heavy.real, lam.real / 1.2, rtol=1e-6)
    np.testing.assert_allclose(np.abs(heavy)[light], np.abs(lam)[light] / math.sqrt(1.2), rtol=2e-3)
    # damping × 1.2: Re λ → 1.2 Re λ, frequencies of lightly damped modes (nearly) unchanged
    damped = eigs(system.at({"damping": 1.2}).A)
    np.testing.assert_allclose(damped.real, 1.2 * lam.real, rtol=1e-6)
    np.testing.assert_allclose(np.abs(damped)[light], np.abs(lam)[light], rtol=5e-3)  # CD player: ω_d kept
    # actuator gain × 0.7: B → 0.7 B, the poles untouched
    weak = system.at({"actuator_gain": 0.7})
    assert abs(weak.A - system.A).max() == 0
    np.testing.assert_allclose(dense(weak.B), 0.7 * dense(system.B), rtol=1e-12)


@pytest.mark.parametrize("name", SLICOT)
def test_modal_stiffness_and_damping_change_the_dominant_modes_and_leave_the_rest(benchmark_dir, name):
    """k_i → 2k_i on the dominant modes doubles ω_n² there (|λ|² for the exact forms; ω_d → √2 ω_d
    for the CD player's) and keeps Re λ = −d/(2m); d_i → 2d_i doubles Re λ of the same modes. The
    mode of the largest peak gain is among them, fewer than half the modes move, and either change
    annihilates every other mode's eigenvector: a trajectory's change stays in the changed modes'
    invariant subspace."""
    system = build(name, benchmark_dir)
    A = dense(system.A)
    lam, V = np.linalg.eig(A)
    pair = lam.imag > 0
    re, im = lam.real[pair], lam.imag[pair]
    changed = {"modal_stiffness": re + 1j * (math.sqrt(2.0) * im if name == "cdplayer"
                                              else np.sqrt(2.0 * np.abs(lam[pair]) ** 2 - re**2)),
               "modal_damping": 2.0 * re + 1j * (im if name == "cdplayer" else np.sqrt(np.abs(lam[pair]) ** 2 - 4.0 * re**2))}
    W_B = np.linalg.solve(V, dense(system.B))
    peak = np.array([np.linalg.norm(np.outer(dense(system.C) @ V[:, i], W_B[i]), 2) for i in range(lam.size)]) / np.abs(lam.real)
    moved_modes = []
    for param, expected in changed.items():
        varied = system.at({param: 2.0})
        lam_s = np.linalg.eigvals(dense(varied.A))
        kept = np.array([np.abs(lam_s - z).min() <= 1e-7 * np.abs(z) for z in lam[pair]])
        moved = np.array([np.abs(lam_s - z).min() <= 1e-7 * np.abs(z) for z in expected])
        assert np.all(kept ^ moved) and 1 <= moved.sum() < pair.sum() // 2, param
        assert moved[np.argmax(peak[pair])], param
        others = np.flatnonzero(pair)[kept]
        assert np.abs((dense(varied.A) - A) @ V[:, others]).max() <= 1e-9 * np.abs(A).max(), param
        moved_modes.append(moved)
    np.testing.assert_array_equal(*moved_modes)  # one dominant set for both


@pytest.mark.parametrize("name", ["building", "iss1r"])
def test_mass_change_keeps_static_stiffness_gain(benchmark_dir, name):
    """First-order forms: M → sM leaves the static compliance K⁻¹F (position response) alone."""
    system = build(name, benchmark_dir)
    n2 = system.n // 2
    C_pos = np.hstack([np.eye(n2), np.zeros((n2, n2))])

    def static_positions(s):
        sys_s = system.at({"mass": s})
        return C_pos @ spla.spsolve(sp.csc_matrix(sys_s.A), -dense(sys_s.B))

    np.testing.assert_allclose(static_positions(1.25), static_positions(1.0), rtol=1e-8, atol=1e-14)


def test_cdplayer_mass_change_keeps_dc_gain_to_light_damping_order(benchmark_dir):
    system = build("cdplayer", benchmark_dir)

    def dc(s):
        sys_s = system.at({"mass": s})
        return dense(sys_s.C) @ spla.spsolve(sp.csc_matrix(sys_s.A), -dense(sys_s.B))

    g1, g2 = dc(1.0), dc(1.2)
    big = np.abs(g1) > 1e-3 * np.abs(g1).max()
    np.testing.assert_allclose(g2[big], g1[big], rtol=0.05)  # O(ζ) terms only (ζ ≤ 0.02)


def test_steel_conductivity_scales_generalized_poles(benchmark_dir):
    system = build("steel_profile", benchmark_dir)

    def slowest(s):
        sys_s = system.at({"conductivity": s})
        return np.sort(spla.eigsh(sp.csc_matrix(sys_s.A), k=4, M=sp.csc_matrix(sys_s.E), sigma=0, which="LM",
                                  return_eigenvectors=False))

    np.testing.assert_allclose(slowest(1.2), 1.2 * slowest(1.0), rtol=1e-8)
    assert system.at({"conductivity": 1.2}).E is system.E


def test_msd_chain_poles_match_the_analytic_modes():
    k, m, c, n = 50.0, 2.0, 0.4, 6
    system = build("msd_chain", None, n_masses=n, mass=m, stiffness=k, damping=c, inputs=[0, 5], outputs=[2])
    assert (system.n, system.m, system.p) == (2 * n, 2, 1)
    T = np.diag(np.r_[np.full(n - 1, 2.0), 1.0]) - np.eye(n, k=1) - np.eye(n, k=-1)
    mu = np.linalg.eigvalsh(T)
    # λ² + (c μ / m) λ + k μ / m = 0
    expected = np.concatenate([np.roots([1.0, c * mu_j / m, k * mu_j / m]) for mu_j in mu])
    expected = expected[np.lexsort((expected.real, expected.imag))]
    np.testing.assert_allclose(sorted_eigs(system.A), expected, rtol=1e-9)
    # stiffness × 1.2 at fixed m: ω_n × √1.2; mass × 1.2: ω_n / √1.2 — exact for every mode
    for param, factor in (("stiffness", math.sqrt(1.2)), ("mass", 1 / math.sqrt(1.2))):
        lam = sorted_eigs(system.at({param: 1.2}).A)
        wn = np.sqrt(np.abs(lam) ** 2)
        np.testing.assert_allclose(np.sort(wn), np.sort(np.abs(expected)) * factor, rtol=1e-9)


def test_mass_ramp_through_update_operators_matches_time_varying_ode():
    """θ(t) ramp (fault injection): per-step A(θ_k) via LinearSystem.at + update_operators
    converges to the continuous time-varying model M(t) q̈ + D q̇ + K q = F u."""
    system = build("msd_chain", None, n_masses=3, mass=1.0, stiffness=40.0, damping=0.5)
    Ts, K = 1e-3, 3000
    ramp = lambda t: 1.0 + 0.2 * min(max((t - 0.5) / 2.0, 0.0), 1.0)  # mass 1.0 → 1.2 over t ∈ [0.5, 2.5]
    u = np.ones(1)
    stepper = make_stepper(system.A, system.B, Ts)
    x = np.zeros(system.n)
    hold = 10  # θ is refreshed every 10 samples (at the chunk midpoint), as a fault injector would
    for k in range(K):
        if k % hold == 0:
            plant = system.at({"mass": ramp((k + hold / 2) * Ts)})
            stepper.update_operators(plant.A, plant.B)
        x = stepper.step(x, u)

    A0, B0 = dense(system.A), dense(system.B)
    dA, dB = dense(system.at({"mass": 2.0}).A) - A0, dense(system.at({"mass": 2.0}).B) - B0  # (1/2 − 1) · terms

    def rhs(t, z):  # A(s) = A0 + (1/s − 1) · (terms), the same model written out independently
        c = (1.0 / ramp(t) - 1.0) / (0.5 - 1.0)
        return (A0 + c * dA) @ z + (B0 + c * dB) @ u

    ref = solve_ivp(rhs, (0.0, K * Ts), np.zeros(system.n), rtol=1e-10, atol=1e-12, max_step=0.01).y[:, -1]
    np.testing.assert_allclose(x, ref, atol=1e-4 * np.abs(ref).max())
    frozen = make_stepper(system.A, system.B, Ts)
    x_nominal = np.zeros(system.n)
    for _ in range(K):
        x_nominal = frozen.step(x_nominal, u)
    assert np.abs(x_nominal - ref).max() > 100 * np.abs(x - ref).max()  # the ramp really mattered


# --------------------------------------------------------------------------- data location


@pytest.fixture
def isolated(tmp_path, monkeypatch):
    """No data directory, an empty download cache, offline."""
    empty = tmp_path / "empty"
    empty.mkdir()
    monkeypatch.setenv("AURORA_DATA_DIR", str(empty))
    monkeypatch.setenv("AURORA_DATA_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("AURORA_OFFLINE", "1")
    return tmp_path


def test_missing_data_error_names_file_places_and_source(isolated):
    with pytest.raises(datasets.DataNotFoundError) as info:
        build("cdplayer", isolated / "nowhere")
    msg = str(info.value)
    assert isinstance(info.value, FileNotFoundError)
    for part in ("cdplayer.mat", str(isolated / "nowhere"), str(isolated / "empty"), str(isolated / "cache"),
                 "AURORA_OFFLINE", datasets.REGISTRY["cdplayer"].files[0].url, "AURORA_DATA_DIR"):
        assert part in msg


def test_preflight_reports_missing_rail_file(isolated, benchmark_dir):
    partial = isolated / "partial" / "rail_1357"
    partial.mkdir(parents=True)
    for key in "ABC":  # E missing
        shutil.copy(benchmark_dir / "rail_1357" / f"rail_1357_c60.{key}", partial)
    plugin = default_registry().get("system", "steel_profile")
    with pytest.raises(datasets.DataNotFoundError, match=r"rail_1357/rail_1357_c60\.E"):
        plugin.preflight(plugin.Params(), str(partial.parent))


def test_search_order_pipeline_dir_before_env(isolated, benchmark_dir, tmp_path, monkeypatch):
    mine = tmp_path / "mine"
    mine.mkdir()
    shutil.copy(benchmark_dir / "building.mat", mine)
    monkeypatch.setenv("AURORA_DATA_DIR", str(benchmark_dir))
    assert datasets.locate("building", mine) == [mine / "building.mat"]
    assert datasets.locate("building") == [benchmark_dir / "building.mat"]


def _serve_cdplayer(benchmark_dir, monkeypatch) -> list[str]:
    """Online, with a downloader that serves the local cdplayer.mat and records each URL."""
    calls: list[str] = []

    def fake_download(url, output_file, pooch_obj):
        calls.append(url)
        shutil.copy(benchmark_dir / "cdplayer.mat", output_file)

    monkeypatch.delenv("AURORA_OFFLINE")
    monkeypatch.setattr(datasets, "downloader", fake_download)
    return calls


def test_download_is_verified_and_cached(isolated, benchmark_dir, monkeypatch):
    calls = _serve_cdplayer(benchmark_dir, monkeypatch)
    mats = datasets.load_matrices("cdplayer")
    assert calls == [datasets.REGISTRY["cdplayer"].files[0].url]
    assert sp.issparse(mats["A"]) and mats["A"].shape == (120, 120)
    assert (isolated / "cache" / "cdplayer.mat").is_file()
    datasets.load_matrices("cdplayer")
    assert len(calls) == 1  # served from the cache


def test_download_with_wrong_bytes_fails_clearly(isolated, benchmark_dir, monkeypatch):
    monkeypatch.delenv("AURORA_OFFLINE")
    monkeypatch.setattr(datasets, "downloader",
                        lambda url, out, p: shutil.copy(benchmark_dir / "building.mat", out))
    with pytest.raises(datasets.DataNotFoundError, match="download failed.*hash"):
        datasets.locate("cdplayer")


def test_right_name_wrong_content_is_refused(isolated, benchmark_dir, tmp_path):
    fake = tmp_path / "fake"
    fake.mkdir()
    raw = scipy.io.loadmat(benchmark_dir / "cdplayer.mat")
    scipy.io.savemat(fake / "cdplayer.mat", {"A": raw["A"] * 1.01, "B": raw["B"], "C": raw["C"]})
    with pytest.raises(datasets.DataMismatchError, match="differ from the published benchmark"):
        datasets.load_matrices("cdplayer", fake)
    # a re-saved copy (dense A instead of sparse) with the same values is accepted
    scipy.io.savemat(fake / "cdplayer.mat", {"A": raw["A"].toarray(), "B": raw["B"], "C": raw["C"]})
    assert datasets.load_matrices("cdplayer", fake)["A"].shape == (120, 120)


def test_validate_never_downloads_and_says_what_a_run_will(isolated, monkeypatch):
    from aurora_flow import api

    calls = []
    monkeypatch.delenv("AURORA_OFFLINE")
    monkeypatch.setattr(datasets, "downloader", lambda url, out, p: calls.append(url))
    pipeline = api.validate(REPO / "pipelines" / "cdplayer.yaml")
    assert calls == []
    assert len(pipeline.notes) == 1 and "cdplayer.mat" in pipeline.notes[0] and "aurora run" in pipeline.notes[0]


def test_a_run_fetches_missing_data_before_it_executes(isolated, benchmark_dir, monkeypatch):
    from aurora_flow import api

    calls = _serve_cdplayer(benchmark_dir, monkeypatch)
    pipeline = api.validate(REPO / "pipelines" / "cdplayer.yaml", download=True)
    assert calls == [datasets.REGISTRY["cdplayer"].files[0].url] and pipeline.notes == []


@pytest.mark.parametrize("command", ["validate", "run"])
def test_cli_missing_data_exits_cleanly(tmp_path, command):
    env = dict(os.environ)
    empty = tmp_path / "empty"
    empty.mkdir()
    env.update(AURORA_DATA_DIR=str(empty), HOME=str(tmp_path / "home"), XDG_CACHE_HOME=str(tmp_path / "xdg"),
               AURORA_OFFLINE="1", AURORA_CACHE_DIR=str(tmp_path / "results"))
    env.pop("AURORA_DATA_CACHE", None)
    out = tmp_path / "out"
    args = [command, str(REPO / "pipelines" / "cdplayer.yaml")] + (["--out", str(out)] if command == "run" else [])
    proc = subprocess.run([str(Path(sys.executable).parent / "aurora"), *args],
                          env=env, capture_output=True, text=True, timeout=120)
    assert "Traceback" not in proc.stderr
    assert proc.returncode == 2, proc.stderr
    assert "cdplayer.mat" in proc.stderr and "AURORA_DATA_DIR" in proc.stderr and "github.com" in proc.stderr
    assert not out.exists()
