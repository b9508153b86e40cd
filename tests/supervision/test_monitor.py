"""WindowMonitor: window bookkeeping, each metric against an independent computation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aurora_flow.algorithms.subspace import largest_principal_angle, numerical_rank
from aurora_flow.supervision import WindowMonitor


def _rom(r=4, m=2, p=2, seed=0):
    rng = np.random.default_rng(seed)
    A = 0.9 * np.linalg.qr(rng.standard_normal((r, r)))[0]
    return A, rng.standard_normal((r, m)), rng.standard_normal((p, r))


def test_windows_close_every_hop_after_w_samples() -> None:
    A, B, C = _rom()
    mon = WindowMonitor(A, B, C, window=50, overlap=0.8)
    steps = [k for k in range(120) if mon.update(k, None, np.ones(2), np.zeros(2), np.ones(2), np.zeros(4))]
    assert steps == [49, 59, 69, 79, 89, 99, 109, 119]


def test_tracking_error_and_saturation_by_hand() -> None:
    A, B, C = _rom()
    rng = np.random.default_rng(3)
    W = 20
    mon = WindowMonitor(A, B, C, window=W, overlap=0.5, u_max=np.array([1.0, 2.0]), rel_floor=0.0)
    Y, R, U = rng.standard_normal((W, 2)), rng.standard_normal((W, 2)) + 3, rng.uniform(-2.2, 2.2, (W, 2))
    for k in range(W):
        met = mon.update(k, None, Y[k], U[k], R[k], np.zeros(4))
    e_ref = np.mean(np.linalg.norm(Y - R, axis=1) / np.linalg.norm(R, axis=1))
    s_ref = np.mean(np.sum(np.abs(U) > 0.95 * np.array([1.0, 2.0]), axis=1) / 2)
    assert met.e_bar == pytest.approx(e_ref, rel=1e-12)
    assert met.s_bar == pytest.approx(s_ref, rel=1e-12)


def test_residual_is_window_open_loop_prediction() -> None:
    """ρ̄_w equals the mean relative error of the ROM simulated from Φᵀx at the window start
    with the applied inputs (computed here directly, for the last window after wrap-around)."""
    rng = np.random.default_rng(5)
    N, r, W = 30, 4, 20
    A, B, C = _rom(r)
    Phi = np.linalg.qr(rng.standard_normal((N, r)))[0]
    mon = WindowMonitor(A, B, C, Phi, window=W, overlap=0.8, rel_floor=0.0)
    K = 77
    X = rng.standard_normal((K, N))
    Y = rng.standard_normal((K, 2)) + 2.0
    U = rng.standard_normal((K, 2))
    out = [mon.update(k, X[k], Y[k], U[k], Y[k]) for k in range(K)]
    last = [m for m in out if m is not None][-1]
    k0 = last.step - W + 1
    rs, errs = Phi.T @ X[k0], []
    for k in range(k0, last.step + 1):
        errs.append(np.linalg.norm(Y[k] - C @ rs) / np.linalg.norm(Y[k]))
        rs = A @ rs + B @ U[k]
    assert last.rho_bar == pytest.approx(np.mean(errs), rel=1e-10)


def test_rank_and_angle_match_subspace_module_after_wraparound() -> None:
    rng = np.random.default_rng(7)
    N, r, W = 80, 5, 30
    A, B, C = _rom(r)
    Phi = np.linalg.qr(rng.standard_normal((N, r)))[0]
    mon = WindowMonitor(A, B, C, Phi, window=W, overlap=0.8, rank_rtol=1e-6)
    # snapshots: span(Φ) plus two outside directions at a tilt
    out_dirs = np.linalg.qr(rng.standard_normal((N, 2)))[0]
    K = 97
    coeffs = rng.standard_normal((K, r + 2))
    X = coeffs[:, :r] @ Phi.T + 0.3 * coeffs[:, r:] @ out_dirs.T
    mets = [m for k in range(K) if (m := mon.update(k, X[k], np.ones(2), np.zeros(2), np.ones(2)))]
    last = mets[-1]
    block = X[last.step - W + 1 : last.step + 1].T
    assert last.rank == numerical_rank(block, rtol=1e-6) == r + 2
    assert last.theta_max == pytest.approx(largest_principal_angle(Phi, block), abs=1e-7)
    # in-span snapshots: rank r, zero angle
    mon.reset()
    Xin = coeffs[:, :r] @ Phi.T
    mets = [m for k in range(K) if (m := mon.update(k, Xin[k], np.ones(2), np.zeros(2), np.ones(2)))]
    assert mets[-1].rank == r and mets[-1].theta_max < 1e-6


def test_noise_aware_rank_ignores_snapshot_noise() -> None:
    rng = np.random.default_rng(8)
    N, r, W = 400, 3, 50
    A, B, C = _rom(r)
    Phi = np.linalg.qr(rng.standard_normal((N, r)))[0]
    sigma = 1e-3
    X = rng.standard_normal((W, r)) @ Phi.T + sigma * rng.standard_normal((W, N))
    mon = WindowMonitor(A, B, C, Phi, window=W, snapshot_noise=sigma, rank_rtol=1e-6)
    m = [mon.update(k, X[k], np.ones(2), np.zeros(2), np.ones(2)) for k in range(W)][-1]
    assert m.rank == r and m.theta_deg < 1.0
    plain = WindowMonitor(A, B, C, Phi, window=W, rank_rtol=1e-6)
    m0 = [plain.update(k, X[k], np.ones(2), np.zeros(2), np.ones(2)) for k in range(W)][-1]
    assert m0.rank > r + 10  # without the noise model every noise direction counts


@pytest.mark.parametrize("rho_true", [0.8, 0.97, 1.05])
def test_closed_loop_radius_recovers_affine_dynamics(rho_true: float) -> None:
    rng = np.random.default_rng(11)
    r, W = 4, 50
    Q = np.linalg.qr(rng.standard_normal((r, r)))[0]
    Acl = Q @ np.diag([rho_true, 0.5, -0.3, 0.1]) @ Q.T
    c = rng.standard_normal(r)
    A, B, C = _rom(r)
    mon = WindowMonitor(A, B, C, window=W)
    x = rng.standard_normal(r)
    for k in range(W):
        m = mon.update(k, None, np.ones(2), np.zeros(2), np.ones(2), x)
        x = Acl @ x + c
    # the default 1 % regressor cut drops the fast modes' decayed tail: tiny bias only
    assert m.rho_hat == pytest.approx(rho_true, rel=1e-4)


def test_reference_change_inside_window_does_not_fake_instability() -> None:
    rng = np.random.default_rng(12)
    r, W = 4, 50
    Q = np.linalg.qr(rng.standard_normal((r, r)))[0]
    Acl, Bcl = Q @ np.diag([0.9, 0.6, 0.3, 0.1]) @ Q.T, rng.standard_normal((r, 2))
    A, B, C = _rom(r)
    mon = WindowMonitor(A, B, C, window=W)
    x = np.zeros(r)
    for k in range(W):
        yr = np.array([1.0, 0.5]) * (1.0 if k < 25 else 3.0)
        m = mon.update(k, None, np.ones(2), np.zeros(2), yr, x)
        x = Acl @ x + Bcl @ yr
    assert m.rho_hat == pytest.approx(0.9, rel=1e-4)


def test_quasi_static_window_gives_no_radius_and_zero_ref_is_nan() -> None:
    A, B, C = _rom()
    mon = WindowMonitor(A, B, C, window=10, overlap=0.0)
    for k in range(10):
        m = mon.update(k, None, np.ones(2), np.zeros(2), np.zeros(2), np.ones(4) * (1 + 1e-6 * k))
    assert math.isnan(m.rho_hat) and math.isnan(m.e_bar)


def test_bad_configuration_raises() -> None:
    A, B, C = _rom()
    with pytest.raises(ValueError):
        WindowMonitor(A, B, C, window=2)
    with pytest.raises(ValueError):
        WindowMonitor(A, B, C, overlap=1.0)
    with pytest.raises(ValueError):
        WindowMonitor(A, B, C, np.ones((10, 4)))  # not orthonormal, no left basis
    with pytest.raises(ValueError):
        WindowMonitor(A, B, C, u_max=np.ones(3))


def test_nominal_slow_loop_with_high_order_estimate_never_reads_instability() -> None:
    """Ts ≪ loop time constants (per-step λ ≈ 0.999) and a 32-state estimate in a W = 50 window,
    driven by innovation noise and a square reference: the one-step fit on the full state is
    nearly square and scattered above 1.02; the lagged, reduced fit must stay below it."""
    rng = np.random.default_rng(21)
    r, W = 32, 50
    Q = np.linalg.qr(rng.standard_normal((r, r)))[0]
    lam = np.concatenate([[0.999, 0.998, 0.995], rng.uniform(0.2, 0.95, r - 3)])
    Acl, Bcl = Q @ np.diag(lam) @ Q.T, rng.standard_normal((r, 1))
    A, B, C = _rom(r, m=1, p=1)
    mon = WindowMonitor(A, B, C, window=W)
    x = np.zeros(r)
    rho = []
    for k in range(4000):
        yr = np.array([1.0 if (k // 400) % 2 == 0 else -1.0])
        m = mon.update(k, None, np.ones(1), np.zeros(1), yr, x)
        if m is not None and np.isfinite(m.rho_hat):
            rho.append(m.rho_hat)
        x = Acl @ x + 0.05 * Bcl @ yr + 0.02 * rng.standard_normal(r)
    assert len(rho) > 300
    assert max(rho) < 1.02


def _reference_windows(mon_args, W, hop, ROM, X, Psi, Y, U, Yref, Rhat, rcond):
    """Every window's ē_w, ρ̄_w, s̄_w and ρ̂_w computed directly from the definitions over the
    stored run (chronological arrays, no ring buffers, numpy.linalg SVD/lstsq/eigvals)."""
    A, B, C = ROM
    Wy, u_lo, u_hi, rel, absf = mon_args
    K = Y.shape[0]
    ref_n = np.linalg.norm(Yref @ Wy.T, axis=1)
    ref_scale = np.maximum.accumulate(ref_n)
    e = np.full(K, np.nan)
    ok = ref_scale > absf
    e[ok] = np.linalg.norm((Y - Yref) @ Wy.T, axis=1)[ok] / np.maximum(ref_n, rel * ref_scale)[ok]
    y_n = np.linalg.norm(Y, axis=1)
    y_scale = np.maximum.accumulate(y_n)
    sat = ((u_hi > 0) & (U > 0.95 * u_hi)) | ((u_lo < 0) & (U < 0.95 * u_lo))
    proj = None if X is None else X @ Psi
    Rfit = np.array([Rhat[k] if Rhat[k] is not None else proj[k] if proj is not None
                     else np.full(A.shape[0], np.nan) for k in range(K)])
    out = []
    for k1 in range(W - 1, K, hop):
        k0 = k1 - W + 1
        anchor = proj[k0] if proj is not None else Rhat[k0]
        rho_bar = np.nan
        if anchor is not None:
            rs, ratios = np.array(anchor, dtype=float), []
            for k in range(k0, k1 + 1):
                if y_scale[k] > absf:
                    ratios.append(np.linalg.norm(Y[k] - C @ rs) / max(y_n[k], rel * y_scale[k]))
                rs = A @ rs + B @ U[k]
            rho_bar = np.mean(ratios) if ratios else np.nan
        ew = e[k0 : k1 + 1]
        e_bar = np.mean(ew[np.isfinite(ew)]) if np.any(np.isfinite(ew)) else np.nan
        s_bar = np.mean(sat[k0 : k1 + 1].sum(axis=1) / U.shape[1])
        # ρ̂_w: lag-L pairs without a set-point change in (i, i+L], centred, k dominant directions
        Rw, Yw, L, r, p = Rfit[k0 : k1 + 1], Yref[k0 : k1 + 1], min(hop, W // 5), A.shape[0], Y.shape[1]
        pairs = [i for i in range(W - L) if all(np.array_equal(Yw[j], Yw[i]) for j in range(i + 1, i + L + 1))]
        rho_hat = np.nan
        if np.all(np.isfinite(Rw)) and len(pairs) >= r + p + 2:
            R0 = Rw[pairs] - Rw[pairs].mean(axis=0)
            R1 = Rw[[i + L for i in pairs]] - Rw[[i + L for i in pairs]].mean(axis=0)
            Yc = Yw[pairs] - Yw[pairs].mean(axis=0)
            _, sv, Vt = np.linalg.svd(R0)
            kk = min(int(np.sum(sv > rcond * sv[0])), max(1, (len(pairs) - p - 1) // 3))
            Mt = np.linalg.lstsq(np.hstack([R0 @ Vt[:kk].T, Yc]), R1 @ Vt[:kk].T, rcond=rcond)[0]
            rho_hat = np.max(np.abs(np.linalg.eigvals(Mt[:kk]))) ** (1.0 / L)
        out.append((k1, e_bar, rho_bar, s_bar, rho_hat))
    return out


@pytest.mark.parametrize("snapshots", [False, True])
@pytest.mark.parametrize("rcond", [1e-2, 1e-8])
def test_every_window_matches_direct_computation(snapshots: bool, rcond: float) -> None:
    """ē_w, ρ̄_w, s̄_w (to 1e-12) and ρ̂_w (to 1e-9) of every window of a random run — output
    weight, asymmetric limits, active normalizer floors, leading zero samples, missing
    estimates, set-point steps, Petrov–Galerkin snapshots — against the plain definitions."""
    rng = np.random.default_rng(31)
    N, r, m, p, W, K = 40, 5, 3, 2, 20, 233
    A = 0.9 * np.linalg.qr(rng.standard_normal((r, r)))[0]
    B, C = rng.standard_normal((r, m)), rng.standard_normal((p, r))
    Phi = rng.standard_normal((N, r))  # not orthonormal: Ψ = Φ(ΦᵀΦ)⁻¹, r = Ψᵀx
    Psi = Phi @ np.linalg.inv(Phi.T @ Phi)
    Wy = rng.standard_normal((3, p))
    u_hi, u_lo = np.array([1.0, 2.0, -0.5]), np.array([-1.5, 0.5, -3.0])  # some limits never count
    mon = WindowMonitor(A, B, C, Phi if snapshots else None, left_basis=Psi if snapshots else None,
                        window=W, overlap=0.75, u_max=u_hi, u_min=u_lo, W_y=Wy, rel_floor=0.3,
                        abs_floor=1e-9, rcond=rcond)
    hop = mon.hop
    assert hop == 5
    X = rng.standard_normal((K, N)) if snapshots else None
    Y = rng.standard_normal((K, p)) * np.linspace(0.2, 3.0, K)[:, None]
    Y[:2] = 0.0  # y_scale still 0: not counted in ρ̄
    Yref = np.repeat(rng.standard_normal((K // 15 + 1, p)), 15, axis=0)[:K]  # set-point steps
    Yref[:3] = 0.0  # ref_scale still 0: ē sample left out
    U = rng.uniform(-3.5, 3.5, (K, m))
    Rhat = [None if k % 37 == 0 else rng.standard_normal(r) for k in range(K)]
    mets = [mon.update(k, None if X is None else X[k], Y[k], U[k], Yref[k], Rhat[k]) for k in range(K)]
    mets = [m_ for m_ in mets if m_ is not None]
    ref = _reference_windows((Wy, u_lo, u_hi, 0.3, 1e-9), W, hop, (A, B, C), X, Psi, Y, U, Yref, Rhat, rcond)
    assert [m_.step for m_ in mets] == [row[0] for row in ref]
    n_rho_bar_nan = n_rho_hat = 0
    for m_, (_, e_bar, rho_bar, s_bar, rho_hat) in zip(mets, ref):
        assert m_.e_bar == pytest.approx(e_bar, rel=1e-12, nan_ok=True)
        assert m_.rho_bar == pytest.approx(rho_bar, rel=1e-12, nan_ok=True)
        assert m_.s_bar == pytest.approx(s_bar, rel=1e-12, abs=1e-15)
        assert m_.rho_hat == pytest.approx(rho_hat, rel=1e-9, nan_ok=True)
        n_rho_bar_nan += math.isnan(rho_bar)
        n_rho_hat += not math.isnan(rho_hat)
        if snapshots:
            block = X[m_.step - W + 1 : m_.step + 1].T
            assert m_.rank == numerical_rank(block, rtol=1e-2)
            assert m_.theta_max == pytest.approx(largest_principal_angle(Phi, block), abs=1e-7)
    assert math.isnan(mets[0].e_bar) is False and n_rho_hat > 10  # the run exercises the fit
    assert n_rho_bar_nan == (0 if snapshots else 2)  # windows anchored at a missing estimate
