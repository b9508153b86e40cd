"""Tests of aurora_flow.algorithms.mpc: constraints, soft feasibility, fallback, LQR limit."""

from __future__ import annotations

import time

import numpy as np
import pytest

cp = pytest.importorskip("cvxpy")

from aurora_flow.algorithms.lqr import dlqr  # noqa: E402
from aurora_flow.algorithms.mpc import (  # noqa: E402
    LinearMPC,
    condense_prediction,
    horizons,
    output_constraint_steps,
)


def _system(seed=0, n=6, m=2, rho=1.02):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A *= rho / max(abs(np.linalg.eigvals(A)))
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((1, n))
    return A, B, C, rng


def test_horizons_paper_rule():
    assert horizons(0.1, 0.01) == (30, 10)
    assert horizons(1.0, 0.3) == (10, 4)
    assert horizons(0.05, 0.1) == (2, 1)
    with pytest.raises(ValueError):
        horizons(0.0, 0.1)


def test_condensed_prediction_matches_simulation():
    A, B, _, rng = _system(1, n=4, m=2)
    Np, Nc = 7, 3
    Sx, Gamma = condense_prediction(A, B, Np, Nc)
    r0 = rng.standard_normal(4)
    U = rng.standard_normal((Nc, 2))
    r, pred = r0, []
    for i in range(Np):
        r = A @ r + B @ U[min(i, Nc - 1)]
        pred.append(r)
    np.testing.assert_allclose(Sx @ r0 + Gamma @ U.ravel(), np.concatenate(pred), atol=1e-12)


def test_problem_is_dpp_with_all_parameters():
    A, B, C, _ = _system()
    mpc = LinearMPC(
        A, B, np.eye(6), np.eye(2), Np=10, Nc=4, u_min=-1, u_max=1,
        output_matrix=C, y_min=-1, y_max=1, R_delta=0.1 * np.eye(2), backend="cvxpy",
    )  # fmt: skip
    assert mpc.is_dpp()
    names = {p.name() for p in mpc.problem.parameters()}
    assert names == {"r0", "r_ss", "u_ss", "u_prev"}


def _reference_sparse_mpc(A, B, Q, R, P, r0, r_ss, u_ss, Np, Nc, u_lim, C, y_lim, rho, u_prev,
                          R_delta, steps=None):  # fmt: skip
    """Independent non-condensed formulation (dynamics as equality constraints); output bounds
    at the prediction steps ``steps`` (1-based; None: all)."""
    n, m = B.shape
    U = cp.Variable((Nc, m))
    X = cp.Variable((Np + 1, n))
    eps = cp.Variable(C.shape[0], nonneg=True)
    cons = [X[0] == r0]
    cost = 0
    for i in range(Np):
        ui = U[min(i, Nc - 1)]
        cons += [X[i + 1] == A @ X[i] + B @ ui, ui <= u_lim, ui >= -u_lim]
        if steps is None or i + 1 in steps:
            cons += [C @ X[i + 1] <= y_lim + eps, C @ X[i + 1] >= -y_lim - eps]
        cost += cp.quad_form(X[i] - r_ss, Q) + cp.quad_form(ui - u_ss, R)
    for j in range(Nc):
        du = U[j] - (u_prev if j == 0 else U[j - 1])
        cost += cp.quad_form(du, R_delta)
    cost += cp.quad_form(X[Np] - r_ss, P) + rho * (cp.sum(eps) + cp.sum_squares(eps))
    cp.Problem(cp.Minimize(cost), cons).solve(solver="CLARABEL")
    return U.value, eps.value


@pytest.mark.parametrize("backend", ["daqp", "direct", "cvxpy"])
def test_condensed_qp_matches_sparse_reference(backend):
    A, B, C, rng = _system(2)
    Q, R, Rd = np.eye(6), 0.5 * np.eye(2), 0.2 * np.eye(2)
    P = dlqr(A, B, Q, R).P
    Np, Nc, rho = 12, 4, 1e3
    r0 = 3 * rng.standard_normal(6)
    r_ss, u_ss, u_prev = 0.1 * rng.standard_normal(6), np.array([0.1, -0.1]), np.array([0.3, 0])
    mpc = LinearMPC(
        A, B, Q, R, Np=Np, Nc=Nc, u_min=-0.8, u_max=0.8, output_matrix=C, y_min=-0.5,
        y_max=0.5, slack_weight=rho, R_delta=Rd, backend=backend,
    )  # fmt: skip
    u = mpc.solve(r0, r_ss, u_ss, u_prev=u_prev)
    U_ref, eps_ref = _reference_sparse_mpc(
        A, B, Q, R, P, r0, r_ss, u_ss, Np, Nc, 0.8, C, 0.5, rho, u_prev, Rd
    )
    np.testing.assert_allclose(mpc.last_inputs, U_ref, atol=1e-5)
    np.testing.assert_allclose(mpc.last_slack, eps_ref, atol=1e-5)
    np.testing.assert_allclose(u, U_ref[0], atol=1e-5)
    assert not mpc.events


def test_direct_and_cvxpy_paths_agree_over_closed_loop():
    A, B, C, rng = _system(3)
    kw = dict(Np=15, Nc=5, u_min=[-0.5, -1.0], u_max=[0.5, 1.0], output_matrix=C,
              y_min=-2.0, y_max=2.0)  # fmt: skip
    direct = LinearMPC(A, B, np.eye(6), np.eye(2), backend="direct", **kw)
    ref = LinearMPC(A, B, np.eye(6), np.eye(2), backend="cvxpy", **kw)
    r = 4 * rng.standard_normal(6)
    for _ in range(15):
        u1, u2 = direct.solve(r), ref.solve(r)
        np.testing.assert_allclose(u1, u2, atol=1e-6)
        r = A @ r + B @ u1
    assert not direct.events and not ref.events


@pytest.mark.parametrize("backend", ["daqp", "direct", "cvxpy"])
def test_input_limits_hold_where_lqr_saturates(backend):
    A, B, _, rng = _system(4)
    Q, R = np.eye(6), 0.01 * np.eye(2)
    K = dlqr(A, B, Q, R).K
    u_max = 0.3
    mpc = LinearMPC(A, B, Q, R, Np=20, Nc=7, u_min=-u_max, u_max=u_max, backend=backend)
    r = 5 * rng.standard_normal(6)
    assert np.abs(K @ r).max() > 3 * u_max  # unconstrained LQR would saturate
    saturated = 0
    for _ in range(60):
        u = mpc.solve(r)
        assert np.all(np.abs(u) <= u_max + 1e-7)
        saturated += np.any(np.abs(u) > u_max - 1e-6)
        r = A @ r + B @ u
    assert saturated >= 3  # the limit was active
    assert np.linalg.norm(r) < 1e-2  # and the closed loop still converges
    assert not mpc.events


@pytest.mark.parametrize("backend", ["daqp", "direct", "cvxpy"])
def test_infeasible_output_constraints_stay_feasible_with_slack(backend):
    A, B, C, rng = _system(5, rho=0.9)
    mpc = LinearMPC(
        A, B, np.eye(6), np.eye(2), Np=10, Nc=3, u_min=-0.1, u_max=0.1,
        output_matrix=C, y_min=50.0, y_max=51.0, backend=backend,  # unreachable band
    )  # fmt: skip
    r = rng.standard_normal(6)
    for _ in range(5):
        u = mpc.solve(r)
        assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= 0.1 + 1e-7)
        assert mpc.last_slack[0] > 1.0
        r = A @ r + B @ u
    assert not [e for e in mpc.events if e["kind"] == "fallback"]


def test_feasible_soft_constraints_are_met_exactly():
    A, B, C, rng = _system(6, rho=0.95)
    Q, R, Np = np.eye(6), 0.01 * np.eye(2), 15
    Sx, Gamma = condense_prediction(A, B, Np, Np)
    r0 = rng.standard_normal(6)

    def predicted_outputs(mpc):
        return (Sx @ r0 + Gamma @ mpc.last_inputs.ravel()).reshape(Np, 6) @ C.T

    free = LinearMPC(A, B, Q, R, Np=Np, Nc=Np)
    free.solve(r0)
    band = 0.5 * np.abs(predicted_outputs(free)).max()  # the free plan leaves this band
    mpc = LinearMPC(A, B, Q, R, Np=Np, Nc=Np, output_matrix=C, y_min=-band, y_max=band,
                    u_min=-100, u_max=100)  # fmt: skip
    mpc.solve(r0)
    assert mpc.last_slack[0] < 1e-6
    assert np.all(np.abs(predicted_outputs(mpc)) <= band * (1 + 1e-6))


def test_unconstrained_mpc_equals_lqr():
    A, B, _, rng = _system(7)
    Q, R = np.eye(6), 0.3 * np.eye(2)
    lqr = dlqr(A, B, Q, R)
    # LQR on deviations is optimal only for a consistent target r_ss = A r_ss + B u_ss
    r0, u_ss = rng.standard_normal(6), np.array([0.1, 0.2])
    r_ss = np.linalg.solve(np.eye(6) - A, B @ u_ss)
    u_lqr = u_ss - lqr.K @ (r0 - r_ss)
    # with terminal cost P∞ and Nc = Np the finite horizon is exact for any Np
    short = LinearMPC(A, B, Q, R, Np=5, Nc=5)
    np.testing.assert_allclose(short.solve(r0, r_ss, u_ss), u_lqr, rtol=1e-7, atol=1e-9)
    # without terminal cost a long horizon converges to LQR
    long = LinearMPC(A, B, Q, R, Np=120, Nc=120, P_terminal=np.zeros((6, 6)))
    np.testing.assert_allclose(long.solve(r0, r_ss, u_ss), u_lqr, rtol=1e-5, atol=1e-7)
    # Clarabel with an inactive box gives the same
    boxed = LinearMPC(A, B, Q, R, Np=30, Nc=30, u_min=-1e3, u_max=1e3)
    np.testing.assert_allclose(boxed.solve(r0, r_ss, u_ss), u_lqr, rtol=1e-5, atol=1e-6)


def test_fallback_on_invalid_solver_records_event():
    A, B, _, rng = _system(8)
    K = dlqr(A, B, np.eye(6), np.eye(2)).K
    mpc = LinearMPC(A, B, np.eye(6), np.eye(2), Np=10, Nc=3, u_min=-0.2, u_max=0.2,
                    K_fallback=K, solver="NOT_A_SOLVER")  # fmt: skip
    assert mpc.backend == "cvxpy"
    r, r_ss, u_ss = rng.standard_normal(6), np.zeros(6), np.array([0.05, 0.0])
    u = mpc.solve(r, r_ss, u_ss)
    np.testing.assert_allclose(u, np.clip(u_ss - K @ r, -0.2, 0.2))
    mpc.solve(r, r_ss, u_ss)
    assert [e["step"] for e in mpc.events] == [0, 1]
    assert all(e["kind"] == "fallback" for e in mpc.events)
    assert "NOT_A_SOLVER" in mpc.events[0]["reason"]


def test_fallback_on_direct_solver_exception_and_bad_status(monkeypatch):
    A, B, _, rng = _system(9)
    mpc = LinearMPC(A, B, np.eye(6), np.eye(2), Np=10, Nc=3, u_min=-0.2, u_max=0.2, backend="direct")
    r = rng.standard_normal(6)
    mpc.solve(r)
    assert not mpc.events

    class _FakeSolver:  # the compiled Clarabel object's methods are read-only
        def __init__(self, solve):
            self.solve = solve

        def update(self, **_):
            pass

    def boom():
        raise RuntimeError("injected failure")

    monkeypatch.setattr(mpc, "_clarabel", _FakeSolver(boom))
    u = mpc.solve(r)
    np.testing.assert_allclose(u, np.clip(-mpc.K_fallback @ r, -0.2, 0.2))
    assert mpc.events == [
        {"step": 1, "kind": "fallback", "reason": "RuntimeError: injected failure"}
    ]
    assert mpc.last_inputs is None

    class _Sol:
        status = "MaxIterations"
        x = [0.0] * 6

    monkeypatch.setattr(mpc, "_clarabel", _FakeSolver(lambda: _Sol()))
    mpc.last_solve_seconds = float("nan")  # the fallback call itself must set it
    t0 = time.perf_counter()
    mpc.solve(r)
    elapsed = time.perf_counter() - t0
    assert mpc.events[-1]["step"] == 2 and "MaxIterations" in mpc.events[-1]["reason"]
    # last_solve_seconds is this call's wall time (fallback included), not a sum over calls
    assert 0.0 < mpc.last_solve_seconds <= elapsed


def test_fallback_on_daqp_failure_and_reset_restarts_the_active_set(monkeypatch):
    A, B, C, rng = _system(9)
    mpc = LinearMPC(A, B, np.eye(6), np.eye(2), Np=10, Nc=3, u_min=-0.2, u_max=0.2, output_matrix=C,
                    y_min=-0.5, y_max=0.5)  # fmt: skip
    assert mpc.backend == "daqp"
    states = [3 * rng.standard_normal(6) for _ in range(6)]
    first = [mpc.solve(r) for r in states]
    mpc.reset()
    again = [mpc.solve(r) for r in states]
    np.testing.assert_array_equal(first, again)  # a run does not depend on the one before it
    assert not mpc.events

    class _FailingModel:  # DAQP's iteration limit (exit flag -4)
        def update(self, **_):
            return 0

        def solve(self):
            return np.zeros(mpc.qp.H.shape[0]), 0.0, -4, {"iterations": 10000, "lam": np.zeros(mpc.qp.b0.size)}

    monkeypatch.setattr(mpc, "_daqp", _FailingModel())
    u = mpc.solve(states[0])
    np.testing.assert_allclose(u, np.clip(-mpc.K_fallback @ states[0], -0.2, 0.2))
    assert mpc.events == [{"step": 6, "kind": "fallback", "reason": "solver status DAQP exit flag -4"}]


def _tracking_case(seed=10, p=3):
    """Stable system, two-sided output band that is active in the transient."""
    rng = np.random.default_rng(seed)
    n, m = 8, 3
    A = rng.standard_normal((n, n))
    A *= 0.95 / max(abs(np.linalg.eigvals(A)))
    B, C = rng.standard_normal((n, m)), rng.standard_normal((p, n))
    return A, B, C, rng


@pytest.mark.parametrize("with_rate", [False, True])
def test_working_set_equals_full_qp_and_cvxpy_over_closed_loop(with_rate):
    """Constraint generation returns the full QP's optimum; the working set stays small."""
    A, B, C, rng = _tracking_case()
    kw = dict(Np=18, Nc=6, u_min=-0.6, u_max=0.6, output_matrix=C, y_min=-0.8, y_max=0.8,
              slack_weight=1e3, R_delta=0.05 * np.eye(3) if with_rate else None)  # fmt: skip
    ws = LinearMPC(A, B, np.eye(8), 0.1 * np.eye(3), backend="direct", **kw)
    full = LinearMPC(A, B, np.eye(8), 0.1 * np.eye(3), backend="direct", working_set=False, **kw)
    ref = LinearMPC(A, B, np.eye(8), 0.1 * np.eye(3), backend="cvxpy", **kw)
    active_set = LinearMPC(A, B, np.eye(8), 0.1 * np.eye(3), backend="daqp", **kw)
    assert ws.working_set and not full.working_set
    H = ws.qp.H

    def objective(mpc, r0, u_prev):
        z = np.concatenate([mpc.last_inputs.ravel(), mpc.last_slack])
        return 0.5 * z @ H @ z + mpc.qp.linear_term(r0, np.zeros(8), np.zeros(3), u_prev) @ z

    r, u_prev, sizes, rounds = 3 * rng.standard_normal(8), np.zeros(3), [], []
    for _ in range(25):
        u = ws.solve(r, u_prev=u_prev)
        sizes.append(ws.last_working_set)
        rounds.append(ws.last_rounds)
        for other in (full, ref, active_set):
            np.testing.assert_allclose(other.solve(r, u_prev=u_prev), u, atol=1e-5)
            # same optimal value; the tail of the plan is weakly determined (flat objective)
            J, J_ws = objective(other, r, u_prev), objective(ws, r, u_prev)
            assert abs(J - J_ws) <= 1e-7 * max(1.0, abs(J))
            np.testing.assert_allclose(other.last_inputs, ws.last_inputs, atol=5e-4)
            np.testing.assert_allclose(other.last_slack, ws.last_slack, atol=1e-5)
        assert full.last_working_set == full.qp.n_output_rows
        r, u_prev = A @ r + B @ u, u
    assert max(sizes) > 0  # output rows were active ...
    assert max(rounds) > 1  # ... and had to be generated
    assert np.median(sizes) < 0.2 * ws.qp.n_output_rows  # but only a few of them
    assert not ws.events and not full.events and not ref.events and not active_set.events


def test_recurring_working_sets_reuse_cached_solvers(monkeypatch):
    """A repeated sequence of states meets the same working sets: the second pass sets no
    Clarabel solver up (cache), and every input still equals the cvxpy reference."""
    import aurora_flow.algorithms.mpc as mpc_mod

    monkeypatch.setattr(mpc_mod, "SOLVER_CACHE_SIZE", 100)
    A, B, C, rng = _tracking_case(13)
    kw = dict(Np=18, Nc=6, u_min=-0.6, u_max=0.6, output_matrix=C, y_min=-0.8, y_max=0.8,
              slack_weight=1e3)  # fmt: skip
    ws = LinearMPC(A, B, np.eye(8), 0.1 * np.eye(3), backend="direct", **kw)
    ref = LinearMPC(A, B, np.eye(8), 0.1 * np.eye(3), backend="cvxpy", **kw)
    builds = []
    original = LinearMPC._build_clarabel
    monkeypatch.setattr(LinearMPC, "_build_clarabel",
                        lambda self, *a: (builds.append(1), original(self, *a))[1])  # fmt: skip
    r_active, r_quiet = 3 * rng.standard_normal(8), 1e-3 * rng.standard_normal(8)
    per_pass, sizes = [], []
    for _ in range(2):
        n0 = len(builds)
        for r0 in (r_active, r_active, r_quiet, r_quiet):
            u_prev = np.zeros(3)
            u = ws.solve(r0, u_prev=u_prev)
            sizes.append(ws.last_working_set)
            np.testing.assert_allclose(ref.solve(r0, u_prev=u_prev), u, atol=1e-5)
        per_pass.append(len(builds) - n0)
    assert max(sizes) > 0 and min(sizes) == 0  # working sets changed within a pass
    assert per_pass[0] > 0 and per_pass[1] == 0
    assert not ws.events


def test_working_set_result_satisfies_every_output_row():
    A, B, C, rng = _tracking_case(11)
    mpc = LinearMPC(A, B, np.eye(8), 0.1 * np.eye(3), Np=15, Nc=5, u_min=-2, u_max=2,
                    output_matrix=C, y_min=-0.3, y_max=0.3)  # fmt: skip
    Sx, Gamma = condense_prediction(A, B, 15, 5)
    for _ in range(5):
        r0 = 3 * rng.standard_normal(8)
        mpc.solve(r0)
        Y = (Sx @ r0 + Gamma @ mpc.last_inputs.ravel()).reshape(15, 8) @ C.T
        eps = mpc.last_slack
        assert np.all(Y <= 0.3 + eps + 1e-6) and np.all(Y >= -0.3 - eps - 1e-6)
        assert mpc.last_working_set < mpc.qp.n_output_rows


def test_infeasible_band_is_violated_only_by_the_minimal_slack():
    """One output, band out of reach: ε equals the least achievable worst violation
    min_U max_i dist(Cy r_i, [y_min, y_max]) (an independent LP) for a large slack weight."""
    A, B, _, rng = _tracking_case(12)
    C = rng.standard_normal((1, 8))
    Np, Nc, lo, hi = 12, 4, 40.0, 41.0
    Sx, Gamma = condense_prediction(A, B, Np, Nc)
    r0 = rng.standard_normal(8)
    mpc = LinearMPC(A, B, np.eye(8), 0.01 * np.eye(3), Np=Np, Nc=Nc, u_min=-0.5, u_max=0.5,
                    output_matrix=C, y_min=lo, y_max=hi, slack_weight=1e6)  # fmt: skip
    u = mpc.solve(r0)
    U, t = cp.Variable(Nc * 3), cp.Variable()
    y = (np.kron(np.eye(Np), C) @ Gamma) @ U + np.kron(np.eye(Np), C) @ Sx @ r0
    cp.Problem(cp.Minimize(t), [y >= lo - t, y <= hi + t, cp.abs(U) <= 0.5]).solve(solver="CLARABEL")
    assert t.value > 1.0  # the band is unreachable
    np.testing.assert_allclose(mpc.last_slack[0], t.value, rtol=1e-4)
    assert np.all(np.abs(u) <= 0.5 + 1e-7)
    assert not mpc.events


def test_output_constraint_steps_and_validation():
    np.testing.assert_array_equal(output_constraint_steps(8, None), np.arange(1, 9))
    np.testing.assert_array_equal(output_constraint_steps(8, 3), [1, 2, 3, 8])
    np.testing.assert_array_equal(output_constraint_steps(8, 8), np.arange(1, 9))
    np.testing.assert_array_equal(output_constraint_steps(1, 1), [1])
    for bad in (0, 9, -1, 2.5, True):
        with pytest.raises(ValueError):
            output_constraint_steps(8, bad)
    A, B, C, _ = _system()
    with pytest.raises(ValueError):
        LinearMPC(A, B, np.eye(6), np.eye(2), Np=10, Nc=4, output_matrix=C, y_max=1.0,
                  constraint_horizon=11)  # fmt: skip


def test_constraint_horizon_np_is_the_full_horizon_qp():
    A, B, C, rng = _tracking_case(13)
    kw = dict(Np=12, Nc=4, u_min=-0.6, u_max=0.6, output_matrix=C, y_min=-0.8, y_max=0.8)
    full = LinearMPC(A, B, np.eye(8), 0.1 * np.eye(3), **kw)
    same = LinearMPC(A, B, np.eye(8), 0.1 * np.eye(3), constraint_horizon=12, **kw)
    assert (full.qp.A_ineq != same.qp.A_ineq).nnz == 0
    np.testing.assert_array_equal(full.qp.b0, same.qp.b0)
    r = 3 * rng.standard_normal(8)
    for _ in range(8):
        u = full.solve(r)
        np.testing.assert_allclose(same.solve(r), u, atol=1e-9)
        r = A @ r + B @ u


@pytest.mark.parametrize("backend", ["daqp", "direct", "cvxpy"])
def test_constraint_horizon_matches_sparse_reference_and_holds_on_its_steps(backend):
    """Bounds at {1..N_y} ∪ {Np} only: equals an independent sparse QP with the same constrained
    steps, the constrained steps hold within the slack, and the band binds (the result differs
    from the full-horizon QP, which constrains more steps)."""
    A, B, C, rng = _system(2)
    Q, R, Rd = np.eye(6), 0.5 * np.eye(2), 0.2 * np.eye(2)
    P = dlqr(A, B, Q, R).P
    Np, Nc, Ny, rho, y_lim = 12, 4, 2, 1e3, 0.5
    r0 = 3 * rng.standard_normal(6)
    r_ss, u_ss, u_prev = 0.1 * rng.standard_normal(6), np.array([0.1, -0.1]), np.array([0.3, 0])
    kw = dict(Np=Np, Nc=Nc, u_min=-0.8, u_max=0.8, output_matrix=C, y_min=-y_lim, y_max=y_lim,
              slack_weight=rho, R_delta=Rd, backend=backend)  # fmt: skip
    mpc = LinearMPC(A, B, Q, R, constraint_horizon=Ny, **kw)
    np.testing.assert_array_equal(mpc.qp.output_steps, [1, 2, 12])
    assert mpc.qp.n_output_rows == 2 * 3
    mpc.solve(r0, r_ss, u_ss, u_prev=u_prev)
    U_ref, eps_ref = _reference_sparse_mpc(
        A, B, Q, R, P, r0, r_ss, u_ss, Np, Nc, 0.8, C, y_lim, rho, u_prev, Rd, steps={1, 2, 12}
    )
    np.testing.assert_allclose(mpc.last_inputs, U_ref, atol=1e-5)
    np.testing.assert_allclose(mpc.last_slack, eps_ref, atol=1e-5)
    Sx, Gamma = condense_prediction(A, B, Np, Nc)
    Y = ((Sx @ r0 + Gamma @ mpc.last_inputs.ravel()).reshape(Np, 6) @ C.T)[:, 0]
    on = np.abs(Y[[0, 1, 11]])
    assert np.all(on <= y_lim + mpc.last_slack[0] + 1e-6)
    assert np.max(on) > y_lim - 1e-4  # the band is active on the constrained steps
    full = LinearMPC(A, B, Q, R, **kw)
    full.solve(r0, r_ss, u_ss, u_prev=u_prev)
    assert np.abs(full.last_inputs - mpc.last_inputs).max() > 1e-3
    assert not mpc.events


def test_previewed_targets_equal_constant_ones_when_they_do_not_move():
    A, B, _, rng = _system(4, n=5, m=2)
    Q, R = np.eye(5), 0.1 * np.eye(2)
    mpc = LinearMPC(A, B, Q, R, Np=8, Nc=3, u_min=-np.ones(2), u_max=np.ones(2))
    r0, r_ss, u_ss = rng.standard_normal(5), rng.standard_normal(5), rng.standard_normal(2)
    u_const = mpc.solve(r0, r_ss, u_ss)
    u_stacked = mpc.solve(r0, np.tile(r_ss, (8, 1)), np.tile(u_ss, (3, 1)))
    assert np.allclose(u_const, u_stacked, atol=1e-7)


def test_previewed_target_is_the_optimum_of_the_per_step_cost():
    """Unconstrained: u_0 of the condensed QP with per-step targets equals the least-squares
    plan min Σ‖Q^½(r_i − r̄_i)‖² + ‖R^½(u_j − ū_j)‖² (counts of the last block) solved by hand."""
    A, B, _, rng = _system(5, n=4, m=1, rho=0.9)
    Np, Nc = 6, 6
    Q, R = np.diag([1.0, 2.0, 0.5, 1.0]), 0.3 * np.eye(1)
    mpc = LinearMPC(A, B, Q, R, Np=Np, Nc=Nc, P_terminal=Q, K_fallback=np.zeros((1, 4)))
    r0, r_bar, u_bar = rng.standard_normal(4), rng.standard_normal((Np, 4)), rng.standard_normal((Nc, 1))
    Sx, Gamma = condense_prediction(A, B, Np, Nc)
    Qh, Rh = np.kron(np.eye(Np), np.sqrt(Q)), np.sqrt(0.3) * np.eye(Nc)
    lhs = np.vstack([Qh @ Gamma, Rh])
    rhs = np.concatenate([Qh @ (r_bar.ravel() - Sx @ r0), Rh @ u_bar.ravel()])
    U, *_ = np.linalg.lstsq(lhs, rhs, rcond=None)
    assert np.allclose(mpc.solve(r0, r_bar, u_bar), U[:1], atol=1e-8)


def test_previewed_target_needs_the_direct_backend():
    A, B, _, _ = _system(6, n=3, m=1)
    mpc = LinearMPC(A, B, np.eye(3), np.eye(1), Np=4, Nc=2, backend="cvxpy")
    with pytest.raises(ValueError, match="direct backend"):
        mpc.solve(np.zeros(3), np.zeros((4, 3)), np.zeros(1))
