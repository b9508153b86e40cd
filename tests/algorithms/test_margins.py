"""Tests of aurora_flow.algorithms.margins: analytic loops, brute-force grids, LQR identities."""

from __future__ import annotations

import numpy as np
import pytest

from aurora_flow.algorithms.lqr import dlqr
from aurora_flow.algorithms.estimation import steady_state_kalman
from aurora_flow.algorithms.margins import (
    discrete_loop_frd,
    frequency_grid,
    loop_state_space,
    mimo_min_singular_value,
    siso_margins,
)


def test_first_order_loop_analytic_margins():
    a, b, k, Ts = 0.8, 1.0, 0.5, 0.1  # L(z) = k b / (z − a)
    m = siso_margins(*loop_state_space([[a]], [[b]], [[k]]), Ts)
    # phase crossover at z = −1: GM = (1 + a) / (k b)
    assert m.gain_margin_db == pytest.approx(20 * np.log10((1 + a) / (k * b)), rel=1e-10)
    assert m.phase_crossover == pytest.approx(np.pi / Ts)
    # gain crossover |e^{jθ} − a| = k b
    theta = np.arccos((1 + a**2 - (k * b) ** 2) / (2 * a))
    pm = 180.0 - np.degrees(np.angle(np.exp(1j * theta) - a))
    assert m.phase_margin_deg == pytest.approx(pm, rel=1e-9)
    assert m.gain_crossover == pytest.approx(theta / Ts, rel=1e-9)
    assert m.stability_margin == pytest.approx(1 - k * b / (1 + a), rel=1e-9)


def test_integrator_loop_analytic_margins():
    c, Ts = 0.4, 0.01  # L(z) = c / (z − 1): pole on the unit circle at z = 1
    m = siso_margins(*loop_state_space([[1.0]], [[1.0]], [[c]]), Ts)
    assert m.gain_margin_db == pytest.approx(20 * np.log10(2 / c), rel=1e-10)  # at z = −1
    theta = 2 * np.arcsin(c / 2)  # |e^{jθ} − 1| = c
    assert m.phase_margin_deg == pytest.approx(90 - np.degrees(theta) / 2, rel=1e-9)
    assert m.gain_crossover == pytest.approx(theta / Ts, rel=1e-9)


def _third_order_loop():
    # three discrete lags in series, output feedback gain k: L = k C (zI − A)⁻¹ B
    A = np.array([[0.9, 0.0, 0.0], [0.1, 0.8, 0.0], [0.0, 0.2, 0.7]])
    B = np.array([[1.0], [0.0], [0.0]])
    C = np.array([[0.0, 0.0, 1.0]])
    return A, B, 1.5 * C


@pytest.mark.filterwarnings("ignore::UserWarning", "ignore::scipy.signal.BadCoefficients")
def test_siso_margins_match_python_control_and_brute_force_grid():
    control = pytest.importorskip("control")
    A, B, K = _third_order_loop()
    Ts = 0.05
    m = siso_margins(*loop_state_space(A, B, K), Ts)
    gm, pm, wpc, wgc = control.margin(control.ss(A, B, K, 0, Ts))
    assert np.isfinite(gm) and wpc < np.pi / Ts  # crossing inside the band here
    # python-control falls back to an interpolated FRD for this loop: agree to ~1e-6
    assert m.gain_margin_db == pytest.approx(20 * np.log10(gm), rel=1e-5)
    assert m.phase_margin_deg == pytest.approx(pm, rel=1e-5)
    # brute force on a fine grid with our own frequency response
    w = np.linspace(1e-3, np.pi / Ts, 200001)
    L = discrete_loop_frd(A, B, None, K, Ts, w)[:, 0, 0]
    i = np.flatnonzero(np.diff(np.sign(np.abs(L) - 1)))[0]
    assert w[i] == pytest.approx(m.gain_crossover, abs=2 * (w[1] - w[0]))
    assert 180 + np.degrees(np.angle(L[i])) == pytest.approx(m.phase_margin_deg, abs=0.01)
    j = np.flatnonzero((np.diff(np.sign(L.imag)) != 0) & (L.real[:-1] < 0))[0]
    assert w[j] == pytest.approx(m.phase_crossover, abs=2 * (w[1] - w[0]))
    assert -20 * np.log10(abs(L[j])) == pytest.approx(m.gain_margin_db, abs=0.01)


def test_loop_frd_matches_direct_inverse_and_python_control():
    control = pytest.importorskip("control")
    rng = np.random.default_rng(20)
    A = rng.standard_normal((5, 5))
    A *= 0.95 / max(abs(np.linalg.eigvals(A)))
    B = rng.standard_normal((5, 2))
    K = rng.standard_normal((2, 5))
    Ts = 0.1
    w = frequency_grid(w_min=1e-2, Ts=Ts, n=50)
    L = discrete_loop_frd(A, B, None, K, Ts, w, chunk=7)
    z = np.exp(1j * w * Ts)
    direct = np.array([K @ np.linalg.inv(zi * np.eye(5) - A) @ B for zi in z])
    np.testing.assert_allclose(L, direct, rtol=1e-10, atol=1e-12)
    resp = control.ss(A, B, K, 0, Ts)(z)  # (2, 2, F)
    np.testing.assert_allclose(L, np.moveaxis(resp, -1, 0), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("break_at", ["input", "output"])
def test_observer_loop_closes_to_separation_eigenvalues(break_at):
    rng = np.random.default_rng(21)
    n, m, p = 4, 2, 3
    A = rng.standard_normal((n, n))
    A *= 1.05 / max(abs(np.linalg.eigvals(A)))
    B, C = rng.standard_normal((n, m)), rng.standard_normal((p, n))
    K = dlqr(A, B, np.eye(n), np.eye(m)).K
    Lo = steady_state_kalman(A, C, np.eye(n), np.eye(p)).L
    AL, BL, CL, DL = loop_state_space(A, B, K, Cd=C, L_obs=Lo, break_at=break_at)
    assert BL.shape[1] == CL.shape[0] == (m if break_at == "input" else p)
    closed = np.linalg.eigvals(AL - BL @ CL)  # negative unity feedback, D_L = 0
    expected = np.concatenate([np.linalg.eigvals(A - B @ K), np.linalg.eigvals(A - Lo @ C)])
    np.testing.assert_allclose(np.sort_complex(closed), np.sort_complex(expected), atol=1e-8)


def test_mimo_lqr_return_difference():
    rng = np.random.default_rng(22)
    n, m, Ts = 6, 3, 0.05
    A = rng.standard_normal((n, n))
    A *= 0.99 / max(abs(np.linalg.eigvals(A)))
    B = rng.standard_normal((n, m))
    Q, R = np.eye(n), np.diag([0.5, 1.0, 2.0])
    gain = dlqr(A, B, Q, R)
    w = frequency_grid(poles=np.log(np.linalg.eigvals(A).astype(complex)) / Ts, Ts=Ts, n=300)
    L = discrete_loop_frd(A, B, None, gain.K, Ts, w)
    smin = mimo_min_singular_value(L)
    # direct computation
    direct = min(np.linalg.svd(np.eye(m) + Li, compute_uv=False)[-1] for Li in L)
    assert smin == pytest.approx(direct, rel=1e-12)
    # discrete return-difference identity (Kalman):
    # (I + L)ᴴ (R + BᵀPB) (I + L) = R + Gᴴ Q G with G = (zI − A)⁻¹ B
    W = R + B.T @ gain.P @ B
    for wi, Li in zip(w[::37], L[::37]):
        G = np.linalg.solve(np.exp(1j * wi * Ts) * np.eye(n) - A, B)
        lhs = (np.eye(m) + Li).conj().T @ W @ (np.eye(m) + Li)
        np.testing.assert_allclose(lhs, R + G.conj().T @ Q @ G, rtol=1e-8, atol=1e-10)
    # hence σ_min(I + L) ≥ sqrt(λ_min(R) / λ_max(R + BᵀPB))
    bound = np.sqrt(np.linalg.eigvalsh(R).min() / np.linalg.eigvalsh(W).max())
    assert smin >= bound * (1 - 1e-12)


def test_mimo_min_singular_value_detects_near_instability():
    # L = −0.9 I: I + L = 0.1 I
    L = np.tile(-0.9 * np.eye(2), (5, 1, 1)).astype(complex)
    assert mimo_min_singular_value(L) == pytest.approx(0.1)
    assert mimo_min_singular_value(np.array([1.0, -0.5, 2.0])) == pytest.approx(0.5)


def test_frequency_grid_contents():
    poles = np.array([-0.01 + 2j, -0.01 - 2j, -5.0])
    w = frequency_grid(poles=poles, Ts=0.1, n=100)
    assert np.all(np.diff(w) > 0)
    assert w[0] == pytest.approx(2.0 * 1e-2, rel=1e-9)  # 10^-2 · min|p|, min|p| ≈ 2
    assert w[-1] == pytest.approx(np.pi / 0.1)  # capped at Nyquist
    assert np.any(np.isclose(w, 2.0)) and np.any(np.isclose(w, abs(poles[0])))
    with pytest.raises(ValueError):
        frequency_grid()
