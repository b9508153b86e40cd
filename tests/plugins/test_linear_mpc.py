"""Tests of the ``linear_mpc`` controller plugin (plugins/controllers/linear_mpc.py)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from aurora_flow.algorithms.closed_loop import run_closed_loop
from aurora_flow.algorithms.mpc import LinearMPC
from aurora_flow.algorithms.simulation import make_stepper
from aurora_flow.testing import check_plugin, tiny_dataset, tiny_rom, tiny_system
from aurora_flow_plugins.controllers.linear_mpc import LinearMPCParams, LinearMPCPlugin

REPO = Path(__file__).resolve().parents[2]
LIMIT = 5.0  # tiny_system's input box ±5


@pytest.fixture(scope="module")
def tiny():
    system = tiny_system()
    data = tiny_dataset(system)
    return system, data, tiny_rom(system, data)


def _design(tiny, **params):
    system, data, rom = tiny
    return LinearMPCPlugin().design(rom, data, system.metadata, LinearMPCParams(**params))


def _loop(system, policy, amplitude, steps, plant=None):
    plant = plant or system
    stepper = make_stepper(plant.A, plant.B, system.metadata.sample_time)
    Y_ref = np.full((steps, system.p), amplitude)
    return run_closed_loop(stepper, plant.C, policy, Y_ref, u_min=None, u_max=None)


def test_contract_checks():
    assert check_plugin(LinearMPCPlugin()) == []


def test_default_horizons_are_capped(tiny):
    c = _design(tiny)
    s = c.summary()
    # τ_dom/Ts = 50 on tiny_system: paper Np = 150, capped at 60, Nc = 20
    assert (s["horizon_paper"], s["horizon"], s["control_horizon"], s["horizon_capped"]) == (150, 60, 20, True)
    c = _design(tiny, horizon=12)
    assert (c.Np, c.Nc) == (12, 4)


def test_respects_input_limits_where_lqr_saturates(tiny):
    system, _, _ = tiny
    c = _design(tiny)
    policy = c.policy()
    res = _loop(system, policy, amplitude=3.0, steps=150)
    assert res.stable
    assert np.all(np.abs(res.U) <= LIMIT * (1 + 1e-8))
    assert np.mean(np.any(np.abs(res.U) > LIMIT * (1 - 1e-4), axis=1)) > 0.05  # the box is active
    # the unconstrained law (LQR with the same targets) asks for far more than the limit at k = 0
    r_ss, u_ss = c.Nx @ np.full(system.p, 3.0), c.Nu @ np.full(system.p, 3.0)
    assert np.max(np.abs(u_ss + c.K @ r_ss)) > 2 * LIMIT
    assert policy.events == []
    assert np.allclose(res.Y[-1], 3.0, atol=1e-2)


def test_offset_free_under_model_error(tiny):
    system, _, _ = tiny
    plant = system.at({"diffusivity": 1.3})
    with_d = _loop(system, _design(tiny).policy(), 1.0, 400, plant)
    without = _loop(system, _design(tiny, disturbance="none").policy(), 1.0, 400, plant)
    err_d = np.max(np.abs(with_d.Y[-1] - 1.0))
    err_none = np.max(np.abs(without.Y[-1] - 1.0))
    assert err_d < 1e-3 < err_none


def test_unconstrained_equals_lqr_law(tiny):
    """Nc = Np, P∞ terminal cost, inactive box → u = u_ss − K (r̂ − r_ss) exactly."""
    system, data, rom = tiny
    c = _design(tiny, horizon=15, control_horizon=15)
    c.u_limits = (np.full(system.m, -1e6), np.full(system.m, 1e6))
    policy = c.policy()
    rng = np.random.default_rng(3)
    policy.reset(np.zeros(system.p))
    for _ in range(5):
        y, y_ref = rng.standard_normal(system.p), rng.standard_normal(system.p)
        prior = policy.prior.copy()
        u = policy.step(y, y_ref)
        Aa, Ba, Ca = c.augmented_model()
        s = prior + c.M @ (y - Ca @ prior)
        r, d = s[: rom.order], s[rom.order:]
        tgt = y_ref - d
        u_lqr = c.Nu @ tgt - c.K @ (r - c.Nx @ tgt)
        np.testing.assert_allclose(u, u_lqr, rtol=1e-5, atol=1e-6 * max(1.0, np.abs(u_lqr).max()))


def test_feasible_with_infeasible_output_bounds(tiny):
    system, _, _ = tiny
    c = _design(tiny, y_min=2.0, y_max=-1.0)  # empty output set: only the slack can satisfy it
    policy = c.policy()
    res = _loop(system, policy, amplitude=1.0, steps=20)
    assert res.stable
    assert policy.mpc.last_status == "optimal"
    assert policy.mpc.last_slack is not None and np.all(policy.mpc.last_slack > 1e-3)
    assert [e for e in policy.events if e["kind"] == "fallback"] == []
    assert np.all(np.abs(res.U) <= LIMIT * (1 + 1e-8))


def test_soft_upper_bound_limits_overshoot(tiny):
    system, _, _ = tiny
    free = _loop(system, _design(tiny).policy(), 1.0, 150)
    bounded_policy = _design(tiny, y_max=0.9).policy()
    bounded = _loop(system, bounded_policy, 1.0, 150)
    assert free.Y.max() > 0.99
    assert bounded.Y.max() < 0.95  # the plan keeps the predicted measured output at ≤ 0.9


def test_solver_failure_falls_back_within_limits(tiny, monkeypatch):
    system, _, _ = tiny

    def boom(self, *args, **kwargs):
        raise RuntimeError("forced solver failure")

    monkeypatch.setattr(LinearMPC, "_solve_daqp", boom)
    policy = _design(tiny).policy()
    res = _loop(system, policy, amplitude=3.0, steps=30)
    assert len(policy.events) == 30
    assert all(e["kind"] == "fallback" and "forced solver failure" in e["reason"] for e in policy.events)
    assert np.all(np.abs(res.U) <= LIMIT)
    assert np.any(np.abs(res.U) == LIMIT)


def test_cvxpy_backend_matches_direct(tiny):
    system, _, _ = tiny
    a = _loop(system, _design(tiny, horizon=20, backend="direct").policy(), 3.0, 15)
    b = _loop(system, _design(tiny, horizon=20, backend="cvxpy").policy(), 3.0, 15)
    np.testing.assert_allclose(a.U, b.U, atol=1e-4 * LIMIT)


def test_soft_bounds_working_set_matches_cvxpy_full_qp(tiny):
    """With an active soft bound the production path (working set) equals the full QP."""
    system, _, _ = tiny
    direct = _design(tiny, horizon=20, y_max=0.9, backend="direct").policy()
    full = _design(tiny, horizon=20, y_max=0.9, backend="cvxpy").policy()
    a = _loop(system, direct, 1.0, 25)
    b = _loop(system, full, 1.0, 25)
    np.testing.assert_allclose(a.U, b.U, atol=1e-4 * LIMIT)
    assert direct.mpc.working_set and 0 < direct.mpc.last_working_set < direct.mpc.qp.n_output_rows
    assert direct.events == [] and full.events == []


@pytest.mark.parametrize("disturbance", ["none", "output"])
def test_loop_state_space_closed_loop_poles(tiny, disturbance):
    """Closing the loop, A_L − B_L C_L, gives the separation-principle poles
    eig(A_d − B_d K) ∪ eig(A_e − A_e M C_e) (current-form filter error on the estimator model)."""
    c = _design(tiny, disturbance=disturbance)
    AL, BL, CL, _ = c.loop_state_space()
    poles = np.linalg.eigvals(AL - BL @ CL)
    r = c.Ad.shape[0]
    if disturbance == "none":
        Ae, Ce, M = c.Ad, c.Cr, c.M[:r]
    else:
        Ae, _, Ce = c.augmented_model()
        M = c.M
    expected = np.concatenate([np.linalg.eigvals(c.closed_loop_matrix()), np.linalg.eigvals(Ae - Ae @ M @ Ce)])
    assert poles.size == expected.size
    for z in expected:  # each expected pole is present (multiset match up to rounding)
        assert np.min(np.abs(poles - z)) < 1e-6


@pytest.mark.slow
def test_demo_pipeline_with_linear_mpc(tmp_path):
    from aurora_flow import api

    spec = yaml.safe_load((REPO / "pipelines" / "demo.yaml").read_text())
    spec["system"]["params"]["n"] = 20
    spec["data"]["duration"] = 20.0
    spec["control"] = {"plugin": "linear_mpc", "params": {"rho": 1.0, "measurement_noise": 0.3}}
    spec["evaluation"]["duration"] = 20.0
    spec["evaluation"]["plot"] = False
    path = tmp_path / "mpc.yaml"
    path.write_text(yaml.safe_dump(spec))
    outcome = api.run(path, cache_dir=tmp_path / "cache")
    assert outcome.ok, outcome.result
    scenarios = outcome.result["evaluation"]["scenarios"]
    assert len(scenarios) == 3
    for s in scenarios:
        assert s["stable"]
        assert isinstance(s["j_track"], float) and math.isfinite(s["j_track"])
        stats = s["controller_stats"]  # run.json carries the MPC's solve times
        assert stats["solves"] > 0 and 0.0 < stats["solve_ms_median"] <= stats["solve_ms_p95"]


def test_constraint_horizon_param_validates_and_reaches_the_qp(tiny):
    system, _, _ = tiny
    with pytest.raises(ValueError):  # pydantic: ge=1
        LinearMPCParams(constraint_horizon=0)
    with pytest.raises(ValueError, match="constraint_horizon"):
        _design(tiny, horizon=20, constraint_horizon=21)
    full = _design(tiny, horizon=20, y_max=0.9)
    assert full.summary()["constraint_horizon"] == 20
    np.testing.assert_array_equal(full.make_solver().qp.output_steps, np.arange(1, 21))
    c = _design(tiny, horizon=20, y_max=0.9, constraint_horizon=7)  # Nc = 7
    assert c.summary()["constraint_horizon"] == 7
    solver = c.make_solver()
    np.testing.assert_array_equal(solver.qp.output_steps, [1, 2, 3, 4, 5, 6, 7, 20])
    assert solver.qp.n_output_rows == 8 * system.p  # upper bounds only
    # same constraint set on both backends, and the bound still limits the overshoot
    direct = c.policy()
    ref = _design(tiny, horizon=20, y_max=0.9, constraint_horizon=7, backend="cvxpy").policy()
    a, b = _loop(system, direct, 1.0, 25), _loop(system, ref, 1.0, 25)
    np.testing.assert_allclose(a.U, b.U, atol=1e-4 * LIMIT)
    assert a.Y.max() < 0.95 and direct.events == [] and ref.events == []


def test_mapped_state_bound_keeps_a_full_state_component_down(tiny):
    """x_max on full-state components via the rows Φ[j, :] (Φr ∈ X): the plan keeps the lifted
    prediction, and so the plant state (the ROM's error aside), below the bound."""
    system, _, rom = tiny

    def peak(policy, j):
        seen = []
        stepper = make_stepper(system.A, system.B, system.metadata.sample_time)
        run_closed_loop(stepper, system.C, policy, np.full((150, system.p), 1.0), u_min=None, u_max=None,
                        on_step=lambda k, x, *_: seen.append(x[j]))
        return max(seen)

    free = _design(tiny)
    j = int(np.argmax(np.abs(rom.basis @ free.Nx @ np.ones(system.p))))  # hottest state at the set-point
    free_peak = peak(free.policy(), j)
    bound = 0.8 * free_peak
    c = _design(tiny, state_indices=[j], x_max=bound)
    assert c.summary()["state_bounds"] == 1
    assert peak(c.policy(), j) < bound + 0.05 * free_peak < free_peak
    with pytest.raises(ValueError, match="state bound needs 1 or 2 entries"):
        _design(tiny, state_indices=[j, j + 1], x_max=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="state_indices must lie in"):
        _design(tiny, state_indices=[10_000], x_max=1.0)


def test_the_filter_predicts_with_the_input_an_outer_limit_let_through(tiny):
    """Actuators cut below the design's box: the loop reports the applied input, and the next
    prior is the augmented model's prediction with it, Aa ŝ + Ba u_applied."""
    system, _, _ = tiny
    c = _design(tiny)
    Aa, Ba, _ = c.augmented_model()
    seen = []
    policy = c.policy()
    predict = policy.applied

    def applied(u):  # the policy's own, then a record of what it left
        predict(u)
        seen.append((u.copy(), policy.s_hat.copy(), policy.prior.copy()))

    policy.applied = applied
    stepper = make_stepper(system.A, system.B, system.metadata.sample_time)
    cut = 0.3 * LIMIT
    res = run_closed_loop(stepper, system.C, policy, np.full((150, system.p), 3.0),
                          u_min=np.full(system.m, -cut), u_max=np.full(system.m, cut))
    assert res.stable and len(seen) > 10
    assert np.all(np.abs(res.U) <= cut + 1e-12)
    for u, s_hat, prior in seen:
        np.testing.assert_allclose(prior, Aa @ s_hat + Ba @ u, atol=1e-12)
        assert np.any(np.abs(u) >= cut - 1e-12)  # only a clipped input is reported


@pytest.mark.parametrize("disturbance", ["output", "none"])
def test_the_projection_estimate_is_the_oracle_state_and_the_output_residual(tiny, disturbance):
    """``estimator: projection``: ŝ = [Ψᵀx; y − C_r Ψᵀx] with the output disturbance model, and
    d̂ = 0 without it; the targets r_ss, u_ss are the steady-state maps of y_ref − d̂."""
    system, _, _ = tiny
    c = _design(tiny, estimator="projection", disturbance=disturbance)
    policy = c.policy()
    rng = np.random.default_rng(3)
    x, y, y_ref = rng.normal(size=system.n), rng.normal(size=system.p), np.full(system.p, 0.7)
    u = policy.step(y, y_ref, x)
    r_hat = c.left_basis.T @ x
    d_hat = y - c.Cr @ r_hat if disturbance == "output" else np.zeros(system.p)
    np.testing.assert_allclose(policy.s_hat, np.concatenate([r_hat, d_hat]), atol=1e-12)
    Aa, Ba, _ = c.augmented_model()
    np.testing.assert_allclose(policy.prior, Aa @ policy.s_hat + Ba @ u, atol=1e-12)
    # the same state and targets through the solver by hand give the same input
    target = y_ref - d_hat
    fresh = c.solver()
    np.testing.assert_allclose(u, fresh.solve(policy.s_hat, np.concatenate([c.Nx @ target, d_hat]), c.Nu @ target),
                               atol=1e-9)


def test_solve_times_reach_the_run_report(tiny):
    """One solve time per control step, summarized as the NMPC's are (median ≤ p95, ms)."""
    system, _, _ = tiny
    policy = _design(tiny).policy()
    assert policy.stats() == {}
    _loop(system, policy, amplitude=1.0, steps=40)
    stats = policy.stats()
    assert stats["solves"] == 40 and stats["fallbacks"] == 0
    assert 0.0 < stats["solve_ms_median"] <= stats["solve_ms_p95"] < 1e3


def test_reset_on_a_known_state_starts_the_estimate_there(tiny):
    """``reset(y0, x0)``: the prior and the estimate the monitor reads are [Ψᵀx0; 0] before the
    first step; without x0 they are zero."""
    system, _, _ = tiny
    c = _design(tiny)
    policy = c.policy()
    x0 = np.random.default_rng(5).normal(size=system.n)
    policy.reset(np.zeros(system.p), x0)
    expected = np.concatenate([c.left_basis.T @ x0, np.zeros(system.p)])
    np.testing.assert_allclose(policy.prior, expected, atol=1e-12)
    np.testing.assert_allclose(policy.state_estimate, c.left_basis.T @ x0, atol=1e-12)
    policy.reset(np.zeros(system.p))
    assert not policy.prior.any() and not policy.state_estimate.any()


def test_solve_time_statistics_are_the_median_and_the_nearest_rank_p95_in_ms(tiny):
    """On 21 known solve times (1 … 21 ms): median 11 ms, p95 the sample at index ⌊0.95·20⌋ = 19,
    i.e. 20 ms — the NMPC's rule."""
    policy = _design(tiny).policy()
    policy.solve_seconds = [k / 1e3 for k in range(21, 0, -1)]
    stats = policy.stats()
    assert stats["solves"] == 21
    assert stats["solve_ms_median"] == pytest.approx(11.0) and stats["solve_ms_p95"] == pytest.approx(20.0)
