"""Fault-injection protocol pieces: the C1 forcing direction and its closed-loop sizing, the C2 ramp's sizing,
C3's choice of injection and the reference shift's sizing."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from aurora_flow.contracts import LinearSystem
from aurora_flow.supervision.categories import build_plan
from aurora_flow.supervision.faults import (
    REFERENCE_SHIFT,
    SHIFT_FREQUENCY_RATIO,
    c3_injection,
    closed_loop_peak,
    first_degraded,
    orthogonal_forcing,
    out_of_subspace_direction,
    shift_amplitudes,
    shift_frequencies,
    window_angles,
)
from aurora_flow.testing import tiny_dataset, tiny_rom, tiny_system
from aurora_flow_plugins.controllers.lqr import LQR, LQRParams


@pytest.fixture(scope="module")
def loop():
    base = tiny_system()
    # no actuator limits: the loop stays linear at the injection's full size
    system = dataclasses.replace(base, metadata=dataclasses.replace(base.metadata, input_limits=None))
    data = tiny_dataset(system)
    rom = tiny_rom(system, data)
    controller = LQR().design(rom, data, system.metadata, LQRParams(rho=1.0, integral=True, estimator="kalman"))
    return system, rom, controller


def test_forcing_moves_the_equilibrium_out_of_the_subspace_along_an_observed_direction(loop):
    system, rom, _ = loop
    d = out_of_subspace_direction(rom, system.C, seed=3)
    assert np.linalg.norm(d) == pytest.approx(1.0)
    np.testing.assert_allclose(rom.basis.T @ d, 0.0, atol=1e-12)  # Galerkin ROM: Ψ = Φ
    # the outputs see it far better than a random discarded direction
    C = np.asarray(system.C.todense() if hasattr(system.C, "todense") else system.C)
    P = np.eye(system.n) - rom.basis @ rom.basis.T
    rand = P @ np.random.default_rng(1).standard_normal((system.n, 50))
    seen = np.linalg.norm(C @ rand, axis=0) / np.linalg.norm(rand, axis=0)
    assert np.linalg.norm(C @ d) > 3 * np.median(seen)
    G = orthogonal_forcing(system, rom, seed=3)
    x_eq = np.linalg.solve(np.asarray(system.A.todense() if hasattr(system.A, "todense") else system.A), -G[:, 0])
    np.testing.assert_allclose(x_eq, d, atol=1e-10)  # constant w = 1 moves the equilibrium by d
    # Petrov–Galerkin: the direction avoids the left basis Ψ as well as Φ while N > 2r ...
    rng = np.random.default_rng(0)
    Psi = rom.basis + 0.3 * rng.standard_normal(rom.basis.shape)
    Psi = Psi @ np.linalg.inv(rom.basis.T @ Psi).T  # biorthogonal: ΨᵀΦ = I
    d2 = out_of_subspace_direction(dataclasses.replace(rom, left_basis=Psi), system.C, seed=3)
    np.testing.assert_allclose(Psi.T @ d2, 0.0, atol=1e-10)
    np.testing.assert_allclose(rom.basis.T @ d2, 0.0, atol=1e-10)
    # ... and Φ alone when [Φ Ψ] spans the whole state space (2r ≥ N)
    n, r = rom.basis.shape
    Phi_wide = np.linalg.qr(rng.standard_normal((n, (n + 1) // 2 + 1)))[0]
    Psi_wide = Phi_wide + 0.3 * rng.standard_normal(Phi_wide.shape)
    Psi_wide = Psi_wide @ np.linalg.inv(Phi_wide.T @ Psi_wide).T
    wide = dataclasses.replace(rom, basis=Phi_wide, left_basis=Psi_wide)
    d3 = out_of_subspace_direction(wide, system.C, seed=3)
    np.testing.assert_allclose(Phi_wide.T @ d3, 0.0, atol=1e-10)
    assert np.linalg.norm(d3) == pytest.approx(1.0)
    # directions the healthy loop occupies outside span Φ are avoided as well, before Ψ ...
    H = np.linalg.qr(P @ rng.standard_normal((n, 2)))[0]
    d4 = out_of_subspace_direction(dataclasses.replace(rom, left_basis=Psi), system.C, seed=3, healthy=H)
    np.testing.assert_allclose(np.hstack([rom.basis, H, Psi]).T @ d4, 0.0, atol=1e-10)
    # ... and kept when Ψ leaves no room: [Φ H] is avoided, Ψ is not
    H_wide = np.linalg.qr((np.eye(n) - Phi_wide @ Phi_wide.T) @ rng.standard_normal((n, 1)))[0]
    d5 = out_of_subspace_direction(wide, system.C, seed=3, healthy=H_wide)
    np.testing.assert_allclose(np.hstack([Phi_wide, H_wide]).T @ d5, 0.0, atol=1e-10)


def test_closed_loop_peak_scales_linearly_and_sizes_the_injection(loop):
    system, rom, controller = loop
    Ts = controller.sample_time
    G = orthogonal_forcing(system, rom, seed=1)
    h = np.minimum(np.arange(400) / 50.0, 1.0)[:, None]
    p1 = closed_loop_peak(system, controller, G, 1e-4 * h, Ts)
    p2 = closed_loop_peak(system, controller, G, 2e-4 * h, Ts)
    assert p1 > 0 and p2 == pytest.approx(2 * p1, rel=1e-9)
    Y_ref = np.ones((1000, system.p))
    plan = build_plan({"category": "C1", "seed": 1, "magnitude": 2}, system=system, rom=rom, controller=controller,
                      Ts=Ts, n_steps=1000, onset=600, window=50, Y_ref=Y_ref, u_max=None)
    assert np.all(plan.W[:600] == 0) and plan.W[-1, 0] == pytest.approx(plan.W[700, 0])
    # sized so that the forced closed-loop deviation peaks at 0.5 · magnitude · max|y_ref| = 1
    peak = closed_loop_peak(system, controller, plan.G, plan.W[600:], Ts)
    assert peak == pytest.approx(1.0, rel=1e-6)


def test_c2_fixed_ramp_continues_at_the_per_window_rate(loop):
    system, rom, controller = loop
    Ts = controller.sample_time
    plan = build_plan({"category": "C2", "seed": 1, "magnitude": 2, "ramp_per_window": 0.01}, system=system, rom=rom, controller=controller,
                      Ts=Ts, n_steps=1000, onset=100, window=50, Y_ref=np.ones((1000, system.p)), u_max=None)
    assert plan.ramp_parameter == system.parameters[0].name and plan.ramp_steps is None
    assert plan.ramp_rate * 50 * Ts == pytest.approx(-0.02)  # odd seed: decreasing, 1 % × magnitude per window
    assert plan.ramp_every == 50
    assert isinstance(system, LinearSystem)


def test_c2_sized_ramp_runs_at_the_probe_rate_and_holds_at_its_end_scale(loop):
    system, rom, controller = loop
    Ts = controller.sample_time
    kw = dict(system=system, rom=rom, controller=controller, Ts=Ts, n_steps=1000, onset=100, window=50,
              Y_ref=np.ones((1000, system.p)), u_max=None)
    rate = 7.0 / (900 * Ts)  # the probe: scale 1 → 8 over the 900 post-onset steps
    s_star = 1.0 + rate * 350 * Ts  # the scale of the update at onset + 350
    name = system.parameters[0].name
    plan = build_plan({"category": "C2", "seed": 0, "magnitude": 1}, ramp=(name, rate, s_star), **kw)
    assert plan.ramp_parameter == name and plan.ramp_rate == rate and plan.ramp_steps == 350 and plan.ramp_steps % plan.ramp_every == 0
    # the scale in force: 1 before the onset, piecewise constant per update, held at s* after it
    assert plan.ramp_scale(99, Ts) == 1.0 and plan.ramp_scale(149, Ts) == 1.0
    assert plan.ramp_scale(150, Ts) == pytest.approx(1.0 + rate * 50 * Ts)
    assert plan.ramp_scale(450, Ts) == pytest.approx(s_star) == plan.ramp_scale(999, Ts)
    assert plan.ramp_updates_at(450) and not plan.ramp_updates_at(500) and not plan.ramp_updates_at(451)
    plan = build_plan({"category": "C2", "seed": 1, "magnitude": 1}, ramp=(name, -rate / 8, None), **kw)
    assert plan.ramp_steps is None  # the probe never degraded: the trial is the probe
    with pytest.raises(ValueError, match="sized ramp"):
        build_plan({"category": "C2", "seed": 0, "magnitude": 1}, **kw)


def test_first_degraded_needs_the_median_of_three_windows():
    errors = np.array([0.03, 0.2, 0.03, 0.04, 0.15, 0.12, 0.3])
    assert first_degraded(errors, 0.1) == 5  # the lone spike at 1 is noise; median(0.04, 0.15, 0.12) ≥ 0.1 at 5
    assert first_degraded(errors, 0.5) is None
    assert first_degraded(errors[:2], 0.01) is None  # fewer windows than the persistence


def test_c1_forcing_is_scaled_until_the_window_mean_error_reaches_the_target(loop):
    """A forcing too weak to degrade the loop is scaled by the least c ≥ 1 whose windowed ē_w
    (median of three) reaches (1 + 0.5·magnitude)·τ̂ — by superposition, checked here against a
    direct simulation of the scaled forcing."""
    from aurora_flow.stages.runner import ScenarioSignals
    from aurora_flow.supervision import scenario as sc
    from aurora_flow.supervision.plan import FaultPlan

    system, rom, controller = loop
    n, onset, window, hop = 1200, 400, 50, 10
    Y_ref = np.ones((n, system.p))
    Ts = controller.sample_time
    signals = ScenarioSignals("c1", system, Ts, np.arange(n) * Ts, Y_ref, None, None, None, None, {"start": 0.0}, n * Ts)
    G = orthogonal_forcing(system, rom, seed=2)
    h = np.minimum(np.maximum(np.arange(n) - onset, 0) / 50.0, 1.0)[:, None]
    weak = FaultPlan("C1", onset, G=G, W=1e-9 * h)
    fault, tau_hat = {"category": "C1", "seed": 2, "magnitude": 1}, 0.05
    sized = sc._size_forcing(fault, weak, signals, controller, 0, window, hop, tau_hat, 0.0)
    c = sized.W[-1, 0] / weak.W[-1, 0]
    assert c > 1.0

    def windows(plan):
        res, _ = sc._simulate(signals, controller, 0, n, modifier=plan)
        e = sc._window_errors(res.Y[: res.steps], Y_ref, 0, window, hop)
        return e[window + hop * np.arange(e.size) > onset]

    target = 1.5 * tau_hat
    assert first_degraded(windows(sized), target) is not None
    assert first_degraded(windows(dataclasses.replace(weak, W=0.99 * sized.W)), target) is None
    # strong enough already: unchanged
    assert sc._size_forcing(fault, sized, signals, controller, 0, window, hop, tau_hat, 0.0) is sized


def test_the_healthy_loop_read_to_the_onset_is_the_prefix_of_the_whole_trials(loop):
    """The trial simulates its healthy loop once over the whole horizon when C1 or a reference
    shift needs it; its first ``onset`` steps, the RMS state and the snapshots up to the onset
    are those of the healthy loop simulated to the onset alone (the loop is causal)."""
    from aurora_flow.stages.runner import ScenarioSignals
    from aurora_flow.supervision import scenario as sc

    system, rom, controller = loop
    n, onset, start, stride = 900, 400, 100, 7
    Ts = controller.sample_time
    noise = 1e-3 * np.random.default_rng(1).standard_normal((n, system.p))
    Y_ref = np.ones((n, system.p))
    signals = ScenarioSignals("h", system, Ts, np.arange(n) * Ts, Y_ref, noise, None, None, None, {"start": 0.0}, n * Ts)
    short_X, whole_X = [], []
    short, rms_short = sc._simulate(signals, controller, start, onset, snapshots=(stride, short_X))
    whole, rms_whole = sc._simulate(signals, controller, start, n, snapshots=(stride, whole_X), until=onset)
    prefix = sc._prefix(whole, onset)
    assert whole.steps == n and prefix.steps == short.steps == onset and prefix.stable
    for a, b in ((prefix.t, short.t), (prefix.Y, short.Y), (prefix.U, short.U), (prefix.Y_ref, short.Y_ref)):
        np.testing.assert_array_equal(a, b)
    assert rms_whole == rms_short and len(whole_X) == len(short_X) > 0
    np.testing.assert_array_equal(np.array(whole_X), np.array(short_X))
    # a run that diverged before the cut is unstable in its prefix too; after it, not
    diverged = dataclasses.replace(whole, stable=False, steps=300)
    assert not sc._prefix(diverged, onset).stable and sc._prefix(diverged, onset).steps == 300
    late = dataclasses.replace(whole, stable=False, steps=onset + 5)
    assert sc._prefix(late, onset).stable and sc._prefix(late, onset).steps == onset


def test_window_angles_read_each_window_as_the_monitor_would():
    """θ_prin per window of samples: 0 inside the reference, 90° once a window holds a direction
    outside it with more than ``rtol`` of the energy, NaN for a window without samples."""
    Q, _ = np.linalg.qr(np.random.default_rng(4).standard_normal((12, 4)))
    ref, out = Q[:, :3], Q[:, 3]
    rng = np.random.default_rng(5)
    steps = 2 * np.arange(40)  # a sample every other step
    X = ref[:, :2] @ rng.standard_normal((2, 40))  # rank 2 < dim ref: the angle is not blind
    X[:, 30:] += 2.0 * out[:, None]  # from step 60 on the states leave span ref
    X[:, 10:20] += 1e-5 * out[:, None]  # negligible against rtol = 1e-2
    ends = np.array([20, 40, 60, 70, 80, 200])
    theta = np.degrees(window_angles(ref, X, steps, ends, 20, noise_level=0.0, rtol=1e-2))
    np.testing.assert_allclose(theta[:3], 0.0, atol=1e-3)  # degrees
    assert theta[3] == pytest.approx(90.0) and theta[4] == pytest.approx(90.0)
    assert np.isnan(theta[5])
    # a window of more directions than the reference has cannot lie in it (the angle alone is blind)
    wide = np.column_stack([Q[:, :3] @ rng.standard_normal((3, 8)), out[:, None] + Q[:, :1]])
    assert np.degrees(window_angles(ref, wide, np.arange(9), np.array([9]), 9, noise_level=0.0, rtol=1e-2))[0] == (
        pytest.approx(90.0))


@pytest.mark.parametrize("theta_thr_deg, in_span", [(89.0, True), (1e-9, False)])
def test_c2_probe_prefers_drift_that_keeps_the_trajectory_in_span(loop, theta_thr_deg, in_span):
    """The ramp is the first probe that degrades with θ_prin ≤ θ_thr (probing stops there); when
    none stays in span, every candidate is probed and the first that degrades is taken, flagged
    ``in_span`` false."""
    import math

    from aurora_flow.stages.runner import ScenarioSignals
    from aurora_flow.supervision import scenario as sc
    from aurora_flow.supervision.faults import angle_reference

    system, rom, controller = loop
    n, start, onset, window, hop = 1500, 0, 300, 50, 10
    Ts = controller.sample_time
    signals = ScenarioSignals("c2", system, Ts, np.arange(n) * Ts, np.ones((n, system.p)), None, None, None, None,
                              {"start": 0.0}, n * Ts)
    span = (angle_reference(rom, None), 1, math.radians(theta_thr_deg), {"noise_level": 0.0, "rtol": 1e-2})
    fault = {"category": "C2", "seed": 0, "magnitude": 1}
    ramp = sc._size_ramp(fault, signals, controller, start, onset, window, hop, 0.005, 0.0, span)
    assert ramp["degrades"] and ramp["in_span"] is in_span
    assert len(ramp["probes"]) == (1 if in_span else 2)  # one parameter, both directions
    assert all(p["theta_deg"] is not None for p in ramp["probes"])


@pytest.mark.parametrize("stride,error_scale", [(1, 0.0), (3, 0.0), (4, 0.7)])
def test_offline_window_errors_equal_the_monitors_e_bar(stride, error_scale):
    """The sizing's offline ē_w (``scenario._window_errors``, window and hop in control steps)
    is the monitor's ē_w window by window: same normalizer (running-maximum floor, error-scale
    floor), same windows of W·M steps closing every hop·M, whatever the stride."""
    from aurora_flow.supervision import scenario as sc
    from aurora_flow.supervision.monitor import WindowMonitor

    rng = np.random.default_rng(11)
    n, p, W = 900, 2, 12
    t = np.arange(n)
    # a reference that grows, crosses zero and steps: the running-maximum floor and set-point changes matter
    Y_ref = np.column_stack([np.sin(t / 40.0) * np.minimum(t / 300.0, 1.0), np.where(t > 500, 1.5, 0.2)])
    Y = Y_ref + 0.1 * rng.standard_normal((n, p))
    A, B, C = 0.9 * np.eye(3), rng.standard_normal((3, 1)), rng.standard_normal((p, 3))
    mon = WindowMonitor(A, B, C, window=W, overlap=0.8, stride=stride)
    mon.set_error_scale(error_scale)
    online = [m.e_bar for k in range(n) if (m := mon.update(k, None, Y[k], np.zeros(1), Y_ref[k], np.zeros(3)))]
    offline = sc._window_errors(Y, Y_ref, 0, W * stride, mon.hop * stride, error_scale)
    assert len(online) == offline.size > 10
    np.testing.assert_allclose(online, offline, rtol=1e-12)


def test_c3_uses_the_limit_cut_where_limits_exist_and_the_reference_shift_where_none_do():
    limits = np.array([1.0])
    assert c3_injection({}, limits) == "limit_cut" and c3_injection({}, None) == "reference_shift"
    assert c3_injection({"c3_injection": "reference_shift"}, limits) == "reference_shift"
    with pytest.raises(ValueError, match="'limit_cut' or 'reference_shift'"):
        c3_injection({"c3_injection": "reference"}, limits)


def test_shift_frequencies_climb_by_root_two_to_ten_steps_per_half_period():
    Ts = 0.01
    w = shift_frequencies(0.5, Ts)
    top = np.pi / (10 * Ts)
    assert w[0] == 0.5 and np.allclose(w[1:] / w[:-1], SHIFT_FREQUENCY_RATIO)
    assert w[-1] <= top < w[-1] * SHIFT_FREQUENCY_RATIO
    assert list(shift_frequencies(2 * top, Ts)) == [top]  # a loop faster than the grid: the top alone


def test_shift_amplitudes_take_each_channels_level_and_the_seeds_bits_as_signs():
    Y = np.zeros((10, 3))
    Y[2:, 0], Y[2:, 1], Y[2:, 2] = -2.0, 0.5, 1.0
    np.testing.assert_array_equal(shift_amplitudes(Y, 6, 0), [2.0, 0.5, 1.0])
    np.testing.assert_array_equal(shift_amplitudes(Y, 6, 1), [2.0, -0.5, 1.0])
    np.testing.assert_array_equal(shift_amplitudes(Y, 6, 3), [2.0, -0.5, -1.0])
    np.testing.assert_array_equal(shift_amplitudes(np.zeros((10, 2)), 6, 5), [0.0, 0.0])  # nothing to shift


def test_c3_reference_shift_changes_the_reference_only(loop):
    """The plan of a system without limits: a sinusoid of the sized frequency and amplitude on
    the reference from the onset, faded in over one window; limits, reference scale and plant
    untouched. It needs the scenario's sizing."""
    system, rom, controller = loop
    Ts = controller.sample_time
    n, onset, window = 1000, 600, 50
    Y_ref = np.ones((n, system.p))
    kw = {"system": system, "rom": rom, "controller": controller, "Ts": Ts, "n_steps": n, "onset": onset,
          "window": window, "Y_ref": Y_ref, "u_max": None}
    with pytest.raises(ValueError, match="sized shift"):
        build_plan({"category": "C3", "seed": 0, "magnitude": 1}, **kw)
    omega = 2 * np.pi / (window * Ts)
    plan = build_plan({"category": "C3", "seed": 0, "magnitude": 1}, reference_shift=(omega, 0.2), **kw)
    assert plan.limit_factor == plan.reference_factor == plan.disturbance_factor == 1.0
    assert plan.G is None and plan.ramp_parameter is None
    shifted = plan.reference(Y_ref)
    np.testing.assert_array_equal(shifted[:onset + 1], Y_ref[:onset + 1])
    k = np.arange(onset + window, n)
    np.testing.assert_allclose(shifted[onset + window:, 0] - 1.0, 0.2 * np.sin(omega * Ts * (k - onset)), atol=1e-12)
    assert np.max(np.abs(shifted[onset:onset + window // 2, 0] - 1.0)) < 0.2 * 0.5  # faded in


def test_reference_shift_is_sized_at_the_lowest_frequency_then_the_least_amplitude(loop):
    """The shift's frequency is the lowest of the grid whose full-amplitude shift lifts ē_w
    (median of three) to (1 + 0.5·mag)·max(τ̂, e_hi), and its amplitude the least that still
    does — by superposition, checked here against direct simulations of the shifted loop."""
    from aurora_flow.stages.runner import ScenarioSignals
    from aurora_flow.supervision import scenario as sc
    from aurora_flow.supervision.faults import shift_profile
    from aurora_flow.supervision.plan import FaultPlan

    system, _, controller = loop
    n, onset, window, hop = 2000, 400, 50, 10
    Y_ref = np.ones((n, system.p))
    Ts = controller.sample_time
    signals = ScenarioSignals("c3", system, Ts, np.arange(n) * Ts, Y_ref, None, None, None, None, {"start": 0.0}, n * Ts)
    fault, levels = {"category": "C3", "seed": 0, "magnitude": 1}, (0.04, 0.05)
    shift = sc._size_reference_shift(fault, signals, controller, 0, onset, window, hop, levels, 0.0)
    target = 1.5 * 0.05
    assert shift["degrades"] and shift["target"] == pytest.approx(target) and 0 < shift["relative"] <= REFERENCE_SHIFT
    amplitude = shift_amplitudes(Y_ref, onset, 0)

    def windows(omega, relative):
        plan = FaultPlan("C3", onset, reference_offset=shift_profile(n, onset, window, omega, Ts, amplitude, relative))
        res, _ = sc._simulate(signals, controller, 0, n, modifier=plan)
        e = sc._window_errors(res.Y[: res.steps], plan.reference(Y_ref), 0, window, hop)
        return e[window + hop * np.arange(e.size) > onset]

    assert first_degraded(windows(shift["omega"], shift["relative"]), target) is not None
    assert first_degraded(windows(shift["omega"], 0.99 * shift["relative"]), target) is None
    tried = [t["omega"] for t in shift["tried"]]
    assert tried[0] == shift["omega0"] and tried[-1] == shift["omega"] and len(tried) > 1
    for lower in tried[:-1]:  # every lower frequency falls short even at the full amplitude
        assert first_degraded(windows(lower, REFERENCE_SHIFT), target) is None
    # a target no frequency reaches: the largest peak's frequency at full amplitude, reported as such
    missed = sc._size_reference_shift({**fault, "magnitude": 2}, signals, controller, 0, onset, window, hop, (1.0, 0.1), 0.0)
    peaks = {t["omega"]: t["peak_e_bar"] for t in missed["tried"]}
    assert not missed["degrades"] and missed["relative"] == REFERENCE_SHIFT and len(peaks) == len(shift_frequencies(
        missed["omega0"], Ts)) and peaks[missed["omega"]] == max(peaks.values())
