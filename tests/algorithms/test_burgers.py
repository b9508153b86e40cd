"""Burgers full-order model against the PDE, finite differences, exact decay rates and convergence orders."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from aurora_flow.algorithms import burgers
from aurora_flow.algorithms.burgers import (
    BurgersStepper,
    NewtonConvergenceError,
    burgers_operators,
    equilibrium,
    jacobian,
    linearize,
    nonlinear_argument,
    nonlinear_term,
    rhs,
)
from aurora_flow.algorithms.simulation import simulate


def _energy(ops: burgers.BurgersOperators, X: np.ndarray) -> np.ndarray:
    """½ h ‖x‖² of each column of X (N, K)."""
    return 0.5 * ops.h * np.sum(X**2, axis=0)


def test_operators_shapes_actuator_mass_and_sensor_averages() -> None:
    ops = burgers_operators(200, 0.01)
    assert (ops.n, ops.m, ops.p) == (200, 4, 4)
    assert ops.h == pytest.approx(1.0 / 201)
    for M, shape in [(ops.L, (200, 200)), (ops.D, (200, 200)), (ops.B, (200, 4)), (ops.C, (4, 200))]:
        assert isinstance(M, sp.csr_array) and M.shape == shape
    B, C = ops.B.toarray(), ops.C.toarray()
    centres, sensors = np.array([0.125, 0.375, 0.625, 0.875]), np.array([0.2, 0.4, 0.6, 0.8])
    np.testing.assert_allclose(ops.h * B.sum(axis=0), 1.0, rtol=1e-13)  # unit mass per unit input
    np.testing.assert_allclose(ops.h * ops.xi @ B, centres, atol=ops.h**2)  # symmetric bumps
    assert np.all(B >= 0) and np.all(B[np.abs(ops.xi[:, None] - centres) >= 0.1] == 0)
    np.testing.assert_allclose(C @ np.ones(200), 1.0, rtol=1e-14)
    np.testing.assert_allclose(C @ ops.xi, sensors, atol=ops.h)  # the mean of ξ over a window is its centre
    assert np.all(C[np.abs(ops.xi[None, :] - sensors[:, None]) > 0.05] == 0)
    assert np.all(np.abs((C > 0).sum(axis=1) - 0.1 / ops.h) <= 1.0)

    custom = burgers_operators(50, 0.1, actuator_centres=[0.3, 0.5, 0.7], actuator_width=0.2,
                               sensor_centres=[0.5, 0.9], sensor_width=0.1)
    assert custom.B.shape == (50, 3) and custom.C.shape == (2, 50)
    with pytest.raises(ValueError, match="no grid point"):
        burgers_operators(9, 0.1, sensor_centres=[0.25], sensor_width=0.01)
    with pytest.raises(ValueError, match=r"\(0, 1\)"):
        burgers_operators(50, 0.1, actuator_centres=[0.5, 1.2])


def test_rhs_is_second_order_consistent_with_the_pde() -> None:
    nu, u = 0.05, np.array([0.5, -1.0, 2.0, 0.3])
    errors = []
    for n in (100, 200):
        ops = burgers_operators(n, nu)
        s = ops.xi
        v = np.sin(np.pi * s) + 0.5 * np.sin(2 * np.pi * s)
        v_x = np.pi * np.cos(np.pi * s) + np.pi * np.cos(2 * np.pi * s)
        v_xx = -np.pi**2 * np.sin(np.pi * s) - 2 * np.pi**2 * np.sin(2 * np.pi * s)
        exact = nu * v_xx - v * v_x + ops.B @ u
        errors.append(np.max(np.abs(rhs(ops, v, u) - exact)))
        np.testing.assert_allclose(rhs(ops, np.zeros(n), u), ops.B @ u, rtol=1e-15)
    assert errors[0] < 1e-2
    assert 3.6 < errors[0] / errors[1] < 4.4


def test_discrete_energy_identity() -> None:
    # d/dt ½h‖x‖² = h xᵀ f(x, 0) = −Σ δ²(ν/h − δ/12), δ the jumps including the boundary zeros:
    # pins the scaling of L and the sign and scaling of D g(x).
    ops = burgers_operators(80, 0.02)
    x = np.random.default_rng(0).uniform(-2.0, 2.0, 80)
    delta = np.diff(np.concatenate([[0.0], x, [0.0]]))
    expected = -np.sum(delta**2 * (ops.nu / ops.h - delta / 12.0))
    assert ops.h * x @ rhs(ops, x, np.zeros(4)) == pytest.approx(expected, rel=1e-12)
    np.testing.assert_allclose(nonlinear_argument(x), 0.5 * x**2)
    np.testing.assert_allclose(nonlinear_term(ops, np.stack([x, 2 * x], axis=1))[:, 1], 4 * nonlinear_term(ops, x))


def test_jacobian_matches_finite_differences() -> None:
    n = 60
    ops = burgers_operators(n, 0.03)
    rng = np.random.default_rng(1)
    x, u = rng.standard_normal(n), rng.standard_normal(4)
    J = jacobian(ops, x)
    assert isinstance(J, sp.csr_array) and J.shape == (n, n)
    eps = 1e-6
    J_fd = np.column_stack(
        [(rhs(ops, x + eps * e, u) - rhs(ops, x - eps * e, u)) / (2 * eps) for e in np.eye(n)]
    )
    assert np.linalg.norm(J.toarray() - J_fd) <= 1e-6 * np.linalg.norm(J_fd)
    # the nonlinear part alone is −D diag(x), not ±D diag(x)/2 or its transpose
    J_nl = J.toarray() - ops.nu * ops.L.toarray()
    np.testing.assert_allclose(J_nl, -ops.D.toarray() * x[None, :], rtol=1e-13, atol=1e-12)


def test_small_amplitude_sine_decays_at_the_laplacian_rate() -> None:
    n, nu, eps, Ts, K = 100, 0.1, 1e-8, 0.01, 100
    ops = burgers_operators(n, nu)
    mode = np.sin(np.pi * ops.xi)
    stepper = BurgersStepper(ops, Ts)
    X = stepper.simulate(eps * mode, np.zeros((K, 4)))
    T = K * Ts
    decay_pde = np.exp(-nu * np.pi**2 * T)
    lam_h = -4.0 / ops.h**2 * np.sin(np.pi * ops.h / 2) ** 2  # L sin(πξ) = λ_h sin(πξ) exactly
    decay_fd = np.exp(nu * lam_h * T)
    err_pde = np.max(np.abs(X[:, -1] / eps - decay_pde * mode)) / decay_pde
    err_fd = np.max(np.abs(X[:, -1] / eps - decay_fd * mode)) / decay_fd
    # spatial: ν π² T · π²h²/12 ≈ 8e-5; temporal (CN, |λ| Ts ≈ 0.01): ≈ 1e-5
    assert err_pde < 2e-4
    assert err_fd < 2e-5
    np.testing.assert_allclose(rhs(ops, eps * mode, np.zeros(4)) / eps, nu * lam_h * mode, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("scheme", ["crank_nicolson", "bdf2"])
def test_temporal_convergence_order_two(scheme: str) -> None:
    ops = burgers_operators(100, 0.05)
    Ts, K = 0.1, 10
    U = np.random.default_rng(2).uniform(-1.0, 1.0, (K, 4))
    x0 = np.sin(np.pi * ops.xi)
    reference = BurgersStepper(ops, Ts, substeps=256).simulate(x0, U)
    errors = [
        np.max(np.abs(BurgersStepper(ops, Ts, substeps=s, scheme=scheme).simulate(x0, U) - reference))
        for s in (8, 16, 32)
    ]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 1.8) & (orders < 2.3)), orders
    assert errors[-1] < 5e-4


@pytest.mark.parametrize("scheme", ["crank_nicolson", "bdf2"])
def test_energy_decreases_monotonically_without_input(scheme: str) -> None:
    ops = burgers_operators(200, 0.01)
    x0 = np.sin(np.pi * ops.xi) + 0.5 * np.sin(2 * np.pi * ops.xi)
    X = BurgersStepper(ops, 0.01, scheme=scheme).simulate(x0, np.zeros((150, 4)))
    E = _energy(ops, X)
    assert np.all(np.diff(E) < 0)
    assert E[-1] < 0.9 * E[0]
    # the nonlinearity acted: the front steepened well beyond the initial slope
    assert np.max(np.abs(np.diff(X[:, -1]))) > 2 * np.max(np.abs(np.diff(x0)))


def test_simplified_newton_reuses_factorizations_and_matrix_is_exact(monkeypatch: pytest.MonkeyPatch) -> None:
    ops = burgers_operators(200, 0.01)
    x0 = np.sin(np.pi * ops.xi)
    U = np.repeat(np.random.default_rng(3).uniform(-1, 1, (5, 4)), 10, axis=0)
    reused = BurgersStepper(ops, 0.01)
    X = reused.simulate(x0, U)
    assert reused.factorizations < len(U) / 2
    # exact Newton (refactorized every iteration) converges quadratically only with the exact Jacobian
    monkeypatch.setattr(burgers, "SLOW_CONTRACTION", 0.0)
    exact = BurgersStepper(ops, 0.01)
    X_exact = exact.simulate(x0, U)
    assert exact.newton_iterations <= 4 * len(U)
    np.testing.assert_allclose(X, X_exact, rtol=0, atol=1e-9)


def test_equilibrium_from_zero_guess_and_linearization() -> None:
    ops = burgers_operators(200, 0.05)
    u_bar = np.array([1.0, -0.5, 0.8, 0.3])
    x_bar = equilibrium(ops, u_bar)
    assert np.linalg.norm(rhs(ops, x_bar, u_bar)) <= 1e-8 * np.linalg.norm(ops.B @ u_bar)
    stokes = spla.spsolve(sp.csc_array(ops.nu * ops.L), -(ops.B @ u_bar))
    assert np.max(np.abs(x_bar - stokes)) > 0.05 * np.max(np.abs(stokes))  # the trim is nonlinear
    np.testing.assert_array_equal(equilibrium(ops, np.zeros(4)), np.zeros(200))
    # the stepper settles on the same trim (BDF2: L-stable, so the stiff modes excited by the
    # input switch-on die out; Crank–Nicolson would keep them ringing at |R| ≈ 1)
    X = BurgersStepper(ops, 0.2, scheme="bdf2").simulate(np.zeros(200), np.tile(u_bar, (150, 1)))
    np.testing.assert_allclose(X[:, -1], x_bar, rtol=0, atol=1e-7 * np.max(np.abs(x_bar)))

    A, B, C = linearize(ops, x_bar)
    assert isinstance(A, sp.csr_array) and A.shape == (200, 200)
    assert B is ops.B and C is ops.C
    assert np.max(np.linalg.eigvals(A.toarray()).real) < 0
    # f is quadratic: f(x̄ + d) − f(x̄) − A d is exactly the nonlinear term of d
    d = 1e-2 * np.random.default_rng(4).standard_normal(200)
    np.testing.assert_allclose(rhs(ops, x_bar + d, u_bar) - A @ d, nonlinear_term(ops, d), rtol=0, atol=1e-9)


def test_newton_failure_raises() -> None:
    ops = burgers_operators(100, 0.01)
    x0 = 5.0 * np.sin(np.pi * ops.xi)
    assert issubclass(NewtonConvergenceError, RuntimeError)
    with pytest.raises(NewtonConvergenceError, match="did not converge in 1 iterations"):
        BurgersStepper(ops, 10.0, max_newton=1).step(x0, np.ones(4))
    with pytest.raises(NewtonConvergenceError, match="equilibrium"):
        equilibrium(ops, np.ones(4), max_newton=1)
    with pytest.raises(NewtonConvergenceError, match="not finite"):
        BurgersStepper(ops, 0.01).step(np.full(100, np.nan), np.zeros(4))


def test_simulate_layout_bdf2_history_and_validation() -> None:
    ops = burgers_operators(60, 0.05)
    x0 = np.sin(np.pi * ops.xi)
    U = np.random.default_rng(5).uniform(-1, 1, (6, 4))
    stepper = BurgersStepper(ops, 0.05, substeps=3, scheme="bdf2")
    X = stepper.simulate(x0, U)
    assert X.shape == (60, 7)
    np.testing.assert_array_equal(X[:, 0], x0)
    np.testing.assert_allclose(simulate(stepper, x0, U), X.T, rtol=0, atol=1e-9)  # Newton tol 1e-10
    x = x0
    stepper.reset()
    for u in U:
        x = stepper.step(x, u)
    np.testing.assert_allclose(x, X[:, -1], rtol=0, atol=1e-9)
    # a step from a state it did not return last restarts (Crank–Nicolson first) as a fresh stepper
    # does, instead of using the stale history; that differs from the continued BDF2 run
    restarted = stepper.step(X[:, -2].copy(), U[-1])
    fresh = BurgersStepper(ops, 0.05, substeps=3, scheme="bdf2").step(X[:, -2].copy(), U[-1])
    np.testing.assert_allclose(restarted, fresh, rtol=0, atol=1e-9)
    assert np.max(np.abs(restarted - X[:, -1])) > 1e-6
    with pytest.raises(ValueError, match="scheme"):
        BurgersStepper(ops, 0.05, scheme="euler")
    with pytest.raises(ValueError, match="shape"):
        stepper.simulate(x0, np.zeros((3, 2)))
