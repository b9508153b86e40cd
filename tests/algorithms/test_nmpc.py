"""Tests of aurora_flow.algorithms.nmpc: closed loop, bounds, RTI = IPOPT at convergence,
linear limit (Riccati, LinearMPC), soft bounds, shifting and warm start, failure reporting."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("casadi")

from aurora_flow.algorithms.lqr import dlqr  # noqa: E402
from aurora_flow.algorithms.mpc import LinearMPC  # noqa: E402
from aurora_flow.algorithms.nmpc import (  # noqa: E402
    DiscreteModel,
    NMPCPlan,
    NonlinearMPC,
    quadratic_model,
    shift_plan,
)

TS, A_G, C_D, B_U = 0.1, 2.0, 0.5, 1.0  # pendulum: sample time, g/l, damping, input gain


def pendulum() -> DiscreteModel:
    """Damped pendulum, sin θ ≈ θ − θ³/6, explicit Euler: r = (θ, ω), y = θ.

    Written once with @, +, * and ** only, so it runs on numpy arrays and CasADi symbols.
    """
    A = np.array([[1.0, TS], [-TS * A_G, 1.0 - TS * C_D]])
    B = np.array([[0.0], [TS * B_U]])
    e1 = np.array([[1.0, 0.0]])
    d = np.array([[0.0], [TS * A_G / 6.0]])

    def step(r, u):
        return A @ r + B @ u + d @ ((e1 @ r) ** 3)

    return DiscreteModel(step, lambda r: e1 @ r, 2, 1, 1)


def pendulum_target(theta: float) -> tuple[np.ndarray, np.ndarray]:
    """Equilibrium (r_ss, u_ss) with θ = theta: ω = 0, b u = a (θ − θ³/6)."""
    return np.array([theta, 0.0]), np.array([A_G * (theta - theta**3 / 6.0) / B_U])


def pendulum_terminal(theta: float, Q: float, R: float) -> np.ndarray:
    """DARE solution of the linearization at the target (state weight Cᵀ Q C + 1e-6 I)."""
    A = np.array([[1.0, TS], [-TS * A_G * (1.0 - theta**2 / 2.0), 1.0 - TS * C_D]])
    B = np.array([[0.0], [TS * B_U]])
    return dlqr(A, B, np.diag([Q, 0.0]) + 1e-6 * np.eye(2), np.array([[R]])).P


def pendulum_mpc(mode: str, **kw) -> NonlinearMPC:
    Q, R, theta = 10.0, 0.1, 0.4
    return NonlinearMPC(pendulum(), 15, [[Q]], [[R]], pendulum_terminal(theta, Q, R),
                        u_bounds=(-1.0, 1.0), mode=mode, **kw)  # fmt: skip


def test_model_callables_give_the_same_map_on_numpy_and_casadi():
    rng = np.random.default_rng(0)
    n, m, p = 4, 2, 3
    A, B, C = rng.standard_normal((n, n)), rng.standard_normal((n, m)), rng.standard_normal((p, n))
    H, c = 0.1 * rng.standard_normal((n, n * n)), rng.standard_normal(n)
    model = quadratic_model(A, B, C, H, c)
    r, u = rng.standard_normal(n), rng.standard_normal(m)
    expected = A @ r + B @ u + H @ np.kron(r, r) + c
    np.testing.assert_allclose(model.step(r, u), expected, rtol=1e-13)
    first_inputs = []
    for symbolic in ("MX", "SX"):  # through the CasADi Functions built from the same callables
        mpc = NonlinearMPC(model, 3, np.eye(p), np.eye(m), np.eye(n), symbolic=symbolic)
        np.testing.assert_allclose(mpc.step(r, u), expected, rtol=1e-13)
        first_inputs.append(mpc.solve(r, np.ones(p)).u0)
    np.testing.assert_allclose(first_inputs[0], first_inputs[1], rtol=1e-10)
    x = pendulum().step(np.array([0.3, -0.2]), np.array([0.5]))
    theta, omega = 0.3, -0.2
    acc = -A_G * (theta - theta**3 / 6) - C_D * omega + B_U * 0.5
    np.testing.assert_allclose(x, [theta + TS * omega, omega + TS * acc], rtol=1e-14)


def test_shift_plan_drops_first_stage_and_extends_by_the_model():
    model = pendulum()
    U = np.array([[0.1], [0.2], [0.3]])
    R = np.array([[0.0, 0.0], [1.0, 0.5], [2.0, 0.1], [3.0, -0.2]])
    shifted = shift_plan(NMPCPlan(U=U, R=R, slack=np.array([0.7])), model.step)
    np.testing.assert_array_equal(shifted.U, [[0.2], [0.3], [0.3]])
    np.testing.assert_array_equal(shifted.R[:3], R[1:])
    np.testing.assert_allclose(shifted.R[3], model.step(R[3], U[2]))
    np.testing.assert_array_equal(shifted.slack, [0.7])


@pytest.mark.parametrize("mode", ["rti", "ipopt"])
def test_default_warm_start_is_the_shifted_previous_plan(mode):
    r_ss, u_ss = pendulum_target(0.4)
    y_ref, r0 = np.array([0.4]), np.array([0.0, 0.0])
    a = pendulum_mpc(mode, S=[[0.05]])
    first = a.solve(r0, y_ref, u_ss, r_ss, u_prev=u_ss)
    r1 = pendulum().step(r0, first.u0) + np.array([0.01, -0.02])  # a disturbed next state
    second = a.solve(r1, y_ref, u_ss, r_ss, u_prev=first.u0)
    b = pendulum_mpc(mode, S=[[0.05]])
    explicit = b.solve(r1, y_ref, u_ss, r_ss, u_prev=first.u0,
                       warm_start=shift_plan(first.plan, pendulum().step))  # fmt: skip
    cold = b.solve(r1, y_ref, u_ss, r_ss, u_prev=first.u0, warm_start=b.initial_plan(r1, u_ss))
    assert first.converged and second.converged and explicit.converged
    np.testing.assert_array_equal(second.plan.U, explicit.plan.U)
    if mode == "rti":  # one Gauss–Newton step depends on where it linearizes
        assert np.abs(cold.plan.U - explicit.plan.U).max() > 1e-4
    else:  # the warm start saves IPOPT iterations over the cold start
        assert second.iterations < cold.iterations


@pytest.mark.parametrize("mode", ["rti", "ipopt"])  # IPOPT relaxes bounds by ≈ 1e-8 internally
def test_closed_loop_tracks_reference_and_applied_inputs_keep_bounds(mode):
    theta = 0.4
    r_ss, u_ss = pendulum_target(theta)
    mpc = pendulum_mpc(mode, S=[[0.01]])
    model = pendulum()
    r, inputs = np.array([0.0, 0.0]), []
    for _ in range(80):
        sol = mpc.solve(r, [theta], u_ss, r_ss)
        assert sol.converged and (sol.iterations == 1 or mode == "ipopt")
        inputs.append(sol.u0[0])
        r = model.step(r, sol.u0)  # the true nonlinear model
    inputs = np.array(inputs)
    assert np.all(inputs <= 1.0) and np.all(inputs >= -1.0)  # exactly, no tolerance
    assert np.sum(inputs == 1.0) >= 2  # the bound was active in the transient
    assert abs(r[0] - theta) < 1e-4 and abs(r[1]) < 1e-4
    assert abs(inputs[-1] - u_ss[0]) < 1e-3


@pytest.mark.parametrize("y_max", [np.inf, 0.41])
def test_iterated_rti_converges_to_the_ipopt_solution(y_max):
    r_ss, u_ss = pendulum_target(0.4)
    kw = dict(S=[[0.05]], y_bounds=(-np.inf, y_max))
    rti = pendulum_mpc("rti", sqp_iterations=100, sqp_tol=1e-11, **kw)
    ipopt = pendulum_mpc("ipopt", **kw)
    r0 = np.array([-0.3, 0.5])
    a = rti.solve(r0, [0.4], u_ss, r_ss, u_prev=[0.2])
    b = ipopt.solve(r0, [0.4], u_ss, r_ss, u_prev=[0.2])
    assert a.converged and b.converged, (a.status, b.status)
    assert 2 < a.iterations < 100  # Gauss–Newton took several steps (linear convergence)
    assert np.any(np.abs(b.plan.U) >= 1.0 - 1e-6)  # the input bound is active
    np.testing.assert_allclose(a.plan.U, b.plan.U, atol=1e-5)
    np.testing.assert_allclose(a.plan.R, b.plan.R, atol=1e-5)
    if np.isfinite(y_max):  # the overshoot bound is met and active: no slack
        assert np.max(a.plan.R[1:, 0]) == pytest.approx(y_max, abs=1e-6)
        assert a.plan.slack[0] < 1e-7 and b.plan.slack[0] < 1e-7


def test_a_previewed_reference_is_tracked_stage_by_stage_in_both_modes():
    """y_ref per stage (N, p): a constant one is the vector reference; a ramp moves the plan,
    and iterated RTI and IPOPT reach the same optimum on it."""
    rti = pendulum_mpc("rti", sqp_iterations=100, sqp_tol=1e-11)
    ipopt = pendulum_mpc("ipopt")
    r0 = np.array([0.1, 0.0])
    flat = rti.solve(r0, [0.3])
    rti.reset()
    staged = rti.solve(r0, np.full((rti.N, 1), 0.3))
    np.testing.assert_allclose(staged.plan.U, flat.plan.U, atol=1e-12)
    ramp = np.linspace(0.1, 0.5, rti.N)[:, None]
    rti.reset()
    a, b = rti.solve(r0, ramp), ipopt.solve(r0, ramp)
    assert a.converged and b.converged, (a.status, b.status)
    np.testing.assert_allclose(a.plan.U, b.plan.U, atol=1e-5)
    assert np.max(np.abs(a.plan.U - flat.plan.U)) > 1e-3


def test_set_input_bounds_moves_the_box_of_the_next_solve():
    mpc = pendulum_mpc("rti")
    mpc.set_input_bounds([-0.05], [0.05])
    sol = mpc.solve(np.array([0.0, 0.0]), [0.4])
    assert sol.converged and np.max(np.abs(sol.plan.U)) <= 0.05 + 1e-12
    assert np.max(np.abs(sol.plan.U)) == pytest.approx(0.05)


def _finite_horizon_lqr_gain(A, B, Qx, R, P, N, S=None):
    """u_0 = −K_0 x_0 of Σ_{k<N} x_kᵀQx x_k + u_kᵀR u_k + Δu_kᵀS Δu_k + x_NᵀP x_N by the backward
    Riccati recursion; with S the state is augmented by u_{k−1} (ξ = [x; u_prev]) and the rate
    term gives the cross weight −S between u_{k−1} and u_k."""
    n, m = B.shape
    if S is None:
        Aa, Ba, Qa, Ra, Na, Pk = A, B, Qx, R, np.zeros((n, m)), P
    else:
        Aa = np.block([[A, np.zeros((n, m))], [np.zeros((m, n + m))]])
        Ba = np.vstack([B, np.eye(m)])
        Qa = np.block([[Qx, np.zeros((n, m))], [np.zeros((m, n)), S]])
        Ra, Na = R + S, np.vstack([np.zeros((n, m)), -S])
        Pk = np.block([[P, np.zeros((n, m))], [np.zeros((m, n + m))]])
    for _ in range(N):
        K = np.linalg.solve(Ra + Ba.T @ Pk @ Ba, Ba.T @ Pk @ Aa + Na.T)
        Pk = Qa + Aa.T @ Pk @ Aa - (Aa.T @ Pk @ Ba + Na) @ K
    return K


@pytest.mark.parametrize("mode", ["rti", "ipopt"])
@pytest.mark.parametrize("with_rate", [False, True])
def test_linear_model_first_input_is_the_finite_horizon_lqr(mode, with_rate):
    rng = np.random.default_rng(3)
    n, m, p, N = 4, 2, 3, 8
    A = rng.standard_normal((n, n))
    A *= 1.1 / max(abs(np.linalg.eigvals(A)))  # open-loop unstable
    B, C = rng.standard_normal((n, m)), rng.standard_normal((p, n))
    Qy, R = np.diag([1.0, 2.0, 0.5]), np.diag([0.3, 0.1])
    P = 2.0 * np.eye(n) + 0.1 * np.ones((n, n))
    S = np.array([[0.4, 0.1], [0.1, 0.2]]) if with_rate else None
    mpc = NonlinearMPC(quadratic_model(A, B, C), N, Qy, R, P, S=S, mode=mode)
    r0, u_prev = rng.standard_normal(n), rng.standard_normal(m)
    sol = mpc.solve(r0, np.zeros(p), u_prev=u_prev)
    K = _finite_horizon_lqr_gain(A, B, C.T @ Qy @ C, R, P, N, S)
    x0 = r0 if S is None else np.concatenate([r0, u_prev])
    assert sol.converged
    np.testing.assert_allclose(sol.u0, -K @ x0, atol=1e-8 if mode == "rti" else 1e-6)


@pytest.mark.parametrize("mode", ["rti", "ipopt"])
def test_linear_model_matches_linear_mpc_with_active_constraints(mode):
    rng = np.random.default_rng(4)
    n, m, p, N = 5, 2, 2, 12
    A = rng.standard_normal((n, n))
    A *= 0.97 / max(abs(np.linalg.eigvals(A)))
    B, C = rng.standard_normal((n, m)), rng.standard_normal((p, n))
    Qy, R, Rd, rho = np.eye(p), 0.2 * np.eye(m), 0.1 * np.eye(m), 1e3
    P = dlqr(A, B, C.T @ Qy @ C + 1e-3 * np.eye(n), R).P
    r_ss, u_ss = 0.1 * rng.standard_normal(n), np.array([0.05, -0.05])
    r0, u_prev, u_lim, y_lim = 3.0 * rng.standard_normal(n), np.array([0.1, 0.0]), 0.6, 0.5
    ref = LinearMPC(A, B, C.T @ Qy @ C, R, Np=N, Nc=N, u_min=-u_lim, u_max=u_lim,
                    P_terminal=P, output_matrix=C, y_min=-y_lim, y_max=y_lim, slack_weight=rho,
                    R_delta=Rd)  # fmt: skip
    u_lin = ref.solve(r0, r_ss, u_ss, u_prev=u_prev)
    mpc = NonlinearMPC(quadratic_model(A, B, C), N, Qy, R, P, S=Rd, u_bounds=(-u_lim, u_lim),
                       y_bounds=(-y_lim, y_lim), mode=mode, rho=rho, rho_l1=rho)  # fmt: skip
    sol = mpc.solve(r0, C @ r_ss, u_ss, r_ss, u_prev=u_prev)
    assert sol.converged and not ref.events
    assert np.any(np.abs(ref.last_inputs) >= u_lim - 1e-6)  # box active
    assert np.any(ref.last_slack > 1e-3)  # output band out of reach: slack active
    np.testing.assert_allclose(sol.u0, u_lin, atol=1e-5)
    np.testing.assert_allclose(sol.plan.slack, ref.last_slack, atol=1e-6)
    # Clarabel's relative gap (1e-8) leaves ≈ 2e-5 in the flattest direction of the later plan.
    np.testing.assert_allclose(sol.plan.U, ref.last_inputs, atol=1e-4)


@pytest.mark.parametrize("mode", ["rti", "ipopt"])
def test_slack_is_positive_only_when_the_output_bound_is_infeasible(mode):
    # r+ = 0.9 r + 0.1 u, y = r, |u| <= 1, from r0 = 2: y_1 >= 1.7 whatever u_0.
    model = quadratic_model([[0.9]], [[0.1]], [[1.0]])

    def solve(y_bounds):
        mpc = NonlinearMPC(model, 10, [[1.0]], [[0.01]], [[1.0]], u_bounds=(-1.0, 1.0),
                           y_bounds=y_bounds, mode=mode)  # fmt: skip
        return mpc.solve([2.0], [0.0])

    feasible = solve((0.8, np.inf))  # the cost pulls y to 0, the bound y >= 0.8 holds it
    y = feasible.plan.R[1:, 0]
    assert feasible.converged and feasible.plan.slack[0] < 1e-7
    assert y.min() == pytest.approx(0.8, abs=1e-6)  # active, and met without slack
    infeasible = solve((-np.inf, 1.5))
    assert infeasible.converged
    assert infeasible.plan.slack[0] == pytest.approx(0.2, abs=1e-6)  # the least violation, at k = 1
    assert infeasible.u0[0] == pytest.approx(-1.0, abs=1e-7)


def test_failed_rti_solve_returns_the_shifted_plan_without_raising():
    r_ss, u_ss = pendulum_target(0.4)
    mpc = pendulum_mpc("rti")
    first = mpc.solve([0.0, 0.0], [0.4], u_ss, r_ss)
    bad = mpc.solve([np.nan, 0.0], [0.4], u_ss, r_ss)  # a broken estimate
    assert first.converged and not bad.converged and bad.status == "non-finite QP data"
    np.testing.assert_array_equal(bad.u0, first.plan.U[1])
    np.testing.assert_array_equal(bad.plan.U, shift_plan(first.plan, pendulum().step).U)
    again = mpc.solve([0.05, 0.0], [0.4], u_ss, r_ss)  # recovers on the next sample
    assert again.converged


def test_diverging_model_reports_not_converged():
    # r+ = r + r² escapes to infinity; from r0 = 1e100 the rollout overflows at once.
    model = quadratic_model([[1.0]], [[1.0]], [[1.0]], H=[[1.0]])
    for mode in ("rti", "ipopt"):
        mpc = NonlinearMPC(model, 5, [[1.0]], [[1.0]], [[1.0]], u_bounds=(-0.5, 0.5), mode=mode)
        sol = mpc.solve([1e100], [0.0], u_ref=[2.0])
        assert not sol.converged, mode
        np.testing.assert_array_equal(sol.u0, [0.5])  # the warm start's input: clip(u_ref)


def test_ipopt_iteration_limit_and_rti_non_convergence_are_reported():
    r_ss, u_ss = pendulum_target(0.4)
    ipopt = pendulum_mpc("ipopt", ipopt_options={"ipopt.max_iter": 2})
    sol = ipopt.solve([0.0, 0.0], [0.4], u_ss, r_ss)
    assert not sol.converged and sol.status == "Maximum_Iterations_Exceeded"
    np.testing.assert_array_equal(sol.u0, np.clip(u_ss, -1.0, 1.0))  # the initial plan's input
    previous = pendulum_mpc("ipopt").solve([0.0, 0.0], [0.4], u_ss, r_ss).plan
    sol = ipopt.solve([0.1, 0.2], [0.4], u_ss, r_ss,
                      warm_start=shift_plan(previous, pendulum().step))  # fmt: skip
    assert not sol.converged
    np.testing.assert_array_equal(sol.u0, previous.U[1])  # the shifted previous plan's input
    rti = pendulum_mpc("rti", sqp_iterations=2, sqp_tol=1e-12)  # two steps cannot reach 1e-12
    sol = rti.solve([-0.3, 0.5], [0.4], u_ss, r_ss)
    assert not sol.converged and sol.iterations == 2 and "not converged in 2 steps" in sol.status
    np.testing.assert_array_equal(sol.u0, np.clip(u_ss, -1.0, 1.0))  # the warm start's input


def test_invalid_setup_raises():
    model = pendulum()
    with pytest.raises(ValueError, match="lower <= upper"):
        NonlinearMPC(model, 5, [[1.0]], [[1.0]], np.eye(2), u_bounds=(1.0, -1.0))
    with pytest.raises(ValueError, match="mode"):
        NonlinearMPC(model, 5, [[1.0]], [[1.0]], np.eye(2), mode="sqp")
    with pytest.raises(ValueError, match="must be"):
        NonlinearMPC(model, 5, np.eye(2), [[1.0]], np.eye(2))


def test_module_import_does_not_import_casadi():
    code = "import sys, aurora_flow.algorithms.nmpc; assert 'casadi' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
