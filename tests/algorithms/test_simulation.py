"""Steppers against independent references: scipy.signal.dlsim, closed-form expm, convergence order."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import scipy.io as sio
import scipy.linalg as sla
import scipy.signal as sig
import scipy.sparse as sp

from aurora_flow.algorithms.simulation import (
    BDF2Stepper,
    CrankNicolsonStepper,
    DenseZOHStepper,
    make_stepper,
    simulate,
)


def _heat_1d(n: int = 100) -> tuple[sp.csc_array, np.ndarray, np.ndarray]:
    """1-D heat equation on (0, 1), Dirichlet ends, point source at x = 1/3, output the mean."""
    h = 1.0 / (n + 1)
    A = sp.diags_array([np.ones(n - 1), -2.0 * np.ones(n), np.ones(n - 1)], offsets=[-1, 0, 1]) / h**2
    B = np.zeros((n, 1))
    B[n // 3, 0] = 1.0 / h
    C = np.full((1, n), h)
    return sp.csc_array(A), B, C


def _small_system() -> tuple[np.ndarray, np.ndarray]:
    """Non-stiff 4-state system: damped oscillator plus two real modes, two inputs."""
    A = np.array(
        [[-0.3, 2.0, 0.0, 0.0], [-2.0, -0.3, 0.0, 0.0], [0.0, 0.0, -1.0, 0.5], [0.0, 0.0, 0.0, -0.2]]
    )
    B = np.array([[1.0, 0.0], [0.0, 0.0], [0.5, 1.0], [0.0, 1.0]])
    return A, B


def _observed_orders(errors: list[float]) -> np.ndarray:
    e = np.asarray(errors)
    return np.log2(e[:-1] / e[1:])


def test_dense_zoh_matches_scipy_dlsim() -> None:
    A, B = _small_system()
    Ts, K = 0.1, 60
    U = np.random.default_rng(0).standard_normal((K, 2))
    x0 = np.array([1.0, -1.0, 0.5, 0.2])
    Ad, Bd, Cd, Dd, _ = sig.cont2discrete((A, B, np.eye(4), np.zeros((4, 2))), Ts, method="zoh")
    _, _, X_ref = sig.dlsim((Ad, Bd, Cd, Dd, Ts), U, x0=x0)
    X = simulate(DenseZOHStepper(A, B, Ts), x0, U)
    assert X.shape == (K + 1, 4)
    np.testing.assert_allclose(X[:K], X_ref, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("method", ["crank_nicolson", "bdf2"])
def test_order_two_on_stiff_heat_equation_step_response(method: str) -> None:
    """Step response of the N=100 heat equation (|λ|max Ts ≈ 400..100): halve Ts, error / 4."""
    A, B, _ = _heat_1d(100)
    T = 0.1
    errors = []
    for K in (100, 200, 400):
        Ts = T / K
        U = np.ones((K, 1))
        x_ref = simulate(DenseZOHStepper(A, B, Ts), np.zeros(100), U)[-1]
        x = simulate(make_stepper(A, B, Ts, method=method), np.zeros(100), U)[-1]
        errors.append(np.linalg.norm(x - x_ref) / np.linalg.norm(x_ref))
    orders = _observed_orders(errors)
    assert np.all((orders >= 1.8) & (orders <= 2.2)), (errors, orders)


@pytest.mark.parametrize("method", ["crank_nicolson", "bdf2"])
def test_order_two_for_a_varying_held_input(method: str) -> None:
    """Sampled smooth input held per step: both schemes stay second order w.r.t. exact ZOH.

    (BDF2 without the held-input correction term is first order here.)
    """
    A, B = _small_system()
    T = 4.0
    x0 = np.array([1.0, 0.0, -1.0, 0.5])
    errors = []
    for K in (40, 80, 160, 320):
        Ts = T / K
        t = Ts * np.arange(K)
        U = np.column_stack([np.sin(1.5 * t), np.cos(0.7 * t)])
        X_ref = simulate(DenseZOHStepper(A, B, Ts), x0, U)
        X = simulate(make_stepper(A, B, Ts, method=method), x0, U)
        errors.append(np.abs(X[:: K // 40] - X_ref[:: K // 40]).max())
    orders = _observed_orders(errors)
    assert np.all((orders >= 1.8) & (orders <= 2.2)), (errors, orders)


def test_rail_1357_step_response_against_dense_expm(benchmark_dir: Path) -> None:
    """Rail 1357 (E x' = A x + B u): output step response, 50 steps, vs closed-form expm reference.

    Ts = 1 s: the pencil spectrum is [-8.18, -1.8e-5] s^-1, so Ts resolves the fast
    surface modes (|λ|max Ts ≈ 8, within the stiff range the implicit schemes must handle)
    and 50 s covers the transient of the outputs (|y| reaches ~0.02). Reference
    (paper's ZOH form): x_{k+1} = Φ x_k + M^{-1}(Φ - I) E^{-1}B u, Φ = expm(M Ts), M = E^{-1}A.
    """
    folder = benchmark_dir / "rail_1357"
    A, B, C, E = (sp.csc_array(sio.mmread(folder / f"rail_1357_c60.{s}")) for s in "ABCE")
    C = C.toarray()
    Ts, K = 1.0, 50
    Ed, Ad, Bd = E.toarray(), A.toarray(), B.toarray()
    M = np.linalg.solve(Ed, Ad)
    F = np.linalg.solve(Ed, Bd)
    Phi = sla.expm(M * Ts)
    G = np.linalg.solve(M, (Phi - np.eye(1357)) @ F)
    u = np.ones(7)
    X_ref = np.zeros((K + 1, 1357))
    for k in range(K):
        X_ref[k + 1] = Phi @ X_ref[k] + G @ u
    Y_ref = X_ref @ C.T
    U = np.tile(u, (K, 1))

    Y_zoh = simulate(make_stepper(A, B, Ts, E, method="zoh"), np.zeros(1357), U) @ C.T
    assert np.linalg.norm(Y_zoh - Y_ref) / np.linalg.norm(Y_ref) < 1e-8

    for method, tol in (("crank_nicolson", 1e-3), ("bdf2", 1e-3)):
        start = time.perf_counter()
        Y = simulate(make_stepper(A, B, Ts, E, method=method), np.zeros(1357), U) @ C.T
        elapsed = time.perf_counter() - start
        rel = np.linalg.norm(Y - Y_ref) / np.linalg.norm(Y_ref)
        print(f"rail_1357 {method}: relative output error {rel:.2e} ({elapsed * 1e3:.1f} ms for {K} steps)")
        assert rel < tol


def test_make_stepper_auto_choice_forced_methods_and_errors() -> None:
    A, B, _ = _heat_1d(30)
    assert isinstance(make_stepper(A, B, 0.01), DenseZOHStepper)
    assert isinstance(make_stepper(A, B, 0.01, dense_limit=29), CrankNicolsonStepper)
    assert isinstance(make_stepper(A, B, 0.01, method="bdf2"), BDF2Stepper)
    assert isinstance(make_stepper(A, B, 0.01, method="zoh", dense_limit=0), DenseZOHStepper)
    stepper = make_stepper(A, B, 0.01, method="crank_nicolson")
    assert (stepper.n, stepper.m, stepper.Ts, stepper.method) == (30, 1, 0.01, "crank_nicolson")
    with pytest.raises(ValueError, match="unknown simulation method"):
        make_stepper(A, B, 0.01, method="rk4")
    with pytest.raises(ValueError, match="positive"):
        make_stepper(A, B, -1.0, method="bdf2")
    with pytest.raises(ValueError, match="rows"):
        make_stepper(A, np.ones((29, 1)), 0.01, method="crank_nicolson")
    with pytest.raises(ValueError, match="shape"):
        simulate(stepper, np.zeros(30), np.ones((5, 2)))
    with pytest.raises(ValueError, match="length 30"):
        stepper.step(np.zeros(31), np.ones(1))
    with pytest.raises(ValueError, match="columns"):
        stepper.update_operators(A, B=np.ones((30, 2)))
    with pytest.raises(ValueError, match="A has shape"):
        make_stepper(A, B, 0.01).update_operators(np.eye(29))


class _NoDensify(sp.csc_array):
    """A CSC array that fails the test if anyone densifies it."""

    def toarray(self, *args, **kwargs):  # noqa: D102
        raise AssertionError("an N x N sparse matrix was densified on the sparse path")

    todense = toarray


def test_sparse_path_never_densifies() -> None:
    A, B, _ = _heat_1d(50)
    A = _NoDensify(A)
    E = _NoDensify(sp.identity(50, format="csc") * 2.0)
    for method in ("auto", "bdf2"):
        stepper = make_stepper(A, sp.csr_array(B), 0.01, E=E, method=method, dense_limit=10)
        simulate(stepper, np.zeros(50), np.ones((3, 1)))
        stepper.update_operators(A, E=E)


@pytest.mark.parametrize("method", ["zoh", "crank_nicolson", "bdf2"])
def test_update_operators_matches_fresh_stepper(method: str) -> None:
    A, B, _ = _heat_1d(40)
    Ts, K = 2e-3, 20
    rng = np.random.default_rng(1)
    U1, U2 = rng.standard_normal((K, 1)), rng.standard_normal((K, 1))
    x0 = np.zeros(40)

    stepper = make_stepper(A, B, Ts, method=method)
    X1 = simulate(stepper, x0, U1)
    stepper.update_operators(1.2 * A, B=0.5 * B)
    stepper.reset()  # so BDF2 also restarts exactly like a fresh stepper
    X2 = simulate(stepper, X1[-1], U2)
    fresh = make_stepper(1.2 * A, 0.5 * B, Ts, method=method)
    X2_ref = simulate(fresh, X1[-1], U2)
    np.testing.assert_allclose(X2, X2_ref, rtol=1e-12, atol=1e-14)
    unchanged = simulate(make_stepper(A, B, Ts, method=method), X1[-1], U2)
    assert np.abs(X2 - unchanged).max() > 1e-3 * np.abs(unchanged).max()


def test_bdf2_history_continues_across_update_and_restarts_on_foreign_state() -> None:
    A, B, _ = _heat_1d(40)
    Ts, K = 2e-3, 30
    U = np.ones((2 * K, 1))
    # exact piecewise reference: A for K steps, then 1.2 A
    ref = DenseZOHStepper(A, B, Ts)
    X_ref = simulate(ref, np.zeros(40), U[:K])
    ref.update_operators(1.2 * A)
    x_ref_end = simulate(ref, X_ref[-1], U[K:])[-1]

    bdf = BDF2Stepper(A, B, Ts)
    x = np.zeros(40)
    for k in range(2 * K):
        if k == K:
            bdf.update_operators(1.2 * A)  # history kept: BDF2 continues
        x = bdf.step(x, U[k])
    assert np.linalg.norm(x - x_ref_end) / np.linalg.norm(x_ref_end) < 5e-3

    # a state it did not return triggers a Crank–Nicolson restart step
    x_other = np.linspace(0.0, 1.0, 40)
    cn = CrankNicolsonStepper(1.2 * A, B, Ts)
    np.testing.assert_allclose(bdf.step(x_other, U[0]), cn.step(x_other, U[0]), rtol=1e-12, atol=1e-14)


def test_zoh_stepper_of_a_decoupled_system_steps_with_the_sparse_exact_operator() -> None:
    """A 2×2-block modal form large enough for sparse steps: same trajectory as the dense ZOH."""
    from aurora_flow.algorithms.discretization import zoh
    from aurora_flow.algorithms.simulation import SPARSE_STEP_MIN_N, DenseZOHStepper

    rng = np.random.default_rng(2)
    nb = SPARSE_STEP_MIN_N // 2 + 5
    w = rng.uniform(0.5, 30.0, nb)
    A = sp.block_diag([np.array([[0.0, 1.0], [-(wi**2), -0.04 * wi]]) for wi in w], format="csr")
    B = rng.standard_normal((2 * nb, 2))
    stepper = DenseZOHStepper(A, B, 0.01)
    assert sp.issparse(stepper._Ad_step)
    Ad, Bd = zoh(A, B, 0.01)
    x = y = rng.standard_normal(2 * nb)
    for k in range(50):
        u = np.array([np.sin(0.1 * k), 1.0])
        x, y = stepper.step(x, u), Ad @ y + Bd @ u
    np.testing.assert_allclose(x, y, rtol=1e-10, atol=1e-12)
