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
    # the channels that exceed 0.95 of their limit at some step of the window, as a fraction of m
    s_ref = np.sum(np.any(np.abs(U) > 0.95 * np.array([1.0, 2.0]), axis=0)) / 2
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


# ------------------------------------------------------------------- by-hand reference
def _reference_windows(M, W, hop, ROM, X, Psi, Y, U, Yref, Rhat, opts):
    """Every window of a stride-M monitor (M = 1: the per-step monitor) from the definitions:
    blocks of M control steps, samples at each block's first step, ē/s̄/ρ̄ over all W·M steps of the window, ρ̂ on the W
    samples with lag L samples and root 1/(L M), pairs dropped when y_ref changed at any step
    between the two samples. Chronological arrays, no rings, numpy.linalg SVD/lstsq/eigvals."""
    A, B, C = ROM
    Wy, u_lo, u_hi, rel, absf, rcond, exc = opts
    K, r, p = Y.shape[0], A.shape[0], Y.shape[1]
    ref_n = np.linalg.norm(Yref @ Wy.T, axis=1)
    ref_scale = np.maximum.accumulate(ref_n)
    e = np.full(K, np.nan)
    ok = ref_scale > absf
    e[ok] = np.linalg.norm((Y - Yref) @ Wy.T, axis=1)[ok] / np.maximum(ref_n, rel * ref_scale)[ok]
    y_n = np.linalg.norm(Y, axis=1)
    y_scale = np.maximum.accumulate(y_n)
    sat = ((u_hi > 0) & (U > 0.95 * u_hi)) | ((u_lo < 0) & (U < 0.95 * u_lo))
    n_blocks = K // M
    S = np.arange(n_blocks) * M  # sample steps
    proj = [None if X[k] is None else Psi.T @ X[k] for k in range(K)]
    Rs = np.array([Rhat[k] if Rhat[k] is not None else proj[k] if proj[k] is not None
                   else np.full(r, np.nan) for k in S])
    r_norm = np.where(np.isfinite(Rs).all(axis=1), np.linalg.norm(np.nan_to_num(Rs), axis=1), 0.0)
    r_scale = np.maximum.accumulate(r_norm)
    L = max(1, min(hop, W // 5))
    out = []
    for b1 in range(W - 1, n_blocks, hop):
        b0 = b1 - W + 1
        k0, k1 = b0 * M, (b1 + 1) * M - 1
        anchor = proj[k0] if proj[k0] is not None else Rhat[k0]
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
        s_bar = np.sum(np.any(sat[k0 : k1 + 1], axis=0)) / U.shape[1]
        Rw, Sw = Rs[b0 : b1 + 1], S[b0 : b1 + 1]
        Yw = Yref[Sw]
        pairs = [i for i in range(W - L)
                 if all(np.array_equal(Yref[k], Yref[Sw[i]]) for k in range(Sw[i], Sw[i + L] + 1))]
        rho_hat = np.nan
        if np.all(np.isfinite(Rw)) and len(pairs) >= r + p + 2:
            R0 = Rw[pairs] - Rw[pairs].mean(axis=0)
            R1 = Rw[[i + L for i in pairs]] - Rw[[i + L for i in pairs]].mean(axis=0)
            Yc = Yw[pairs] - Yw[pairs].mean(axis=0)
            if np.linalg.norm(R0) / math.sqrt(len(pairs)) > exc * r_scale[b1]:
                _, sv, Vt = np.linalg.svd(R0)
                kk = min(int(np.sum(sv > rcond * sv[0])), max(1, (len(pairs) - p - 1) // 3))
                Mt = np.linalg.lstsq(np.hstack([R0 @ Vt[:kk].T, Yc]), R1 @ Vt[:kk].T, rcond=rcond)[0]
                rho_hat = np.max(np.abs(np.linalg.eigvals(Mt[:kk]))) ** (1.0 / (L * M))
        snaps = [X[k] for k in Sw]
        block = None if any(s is None for s in snaps) else np.array(snaps).T
        out.append((k1, e_bar, rho_bar, s_bar, rho_hat, block, pairs))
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
    snaps = [None] * K if X is None else list(X)
    ref = _reference_windows(1, W, hop, (A, B, C), snaps, Psi, Y, U, Yref, Rhat, (Wy, u_lo, u_hi, 0.3, 1e-9, rcond, 3e-2))
    assert [m_.step for m_ in mets] == [row[0] for row in ref]
    n_rho_bar_nan = n_rho_hat = 0
    for m_, (_, e_bar, rho_bar, s_bar, rho_hat, _, _) in zip(mets, ref):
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


@pytest.mark.parametrize("M", [1, 4])
def test_strided_windows_match_direct_computation(M: int) -> None:
    """A random closed loop (N = 40 plant, estimate-feedback controller with clipping, process
    and measurement noise) seen by a stride-M monitor: every window's ē_w, ρ̄_w, s̄_w (1e-12),
    ρ̂_w (1e-9), rank and angle (subspace module on the block snapshots) against the definitions.
    The run has set-point steps off the block grid, a set-point pulse inside one block (visible
    at no sample), missing estimates and snapshots (at block starts and inside blocks),
    Petrov–Galerkin projection, output weight, asymmetric limits and a trailing partial block."""
    rng = np.random.default_rng(41)
    N, r, m, p, W = 40, 5, 3, 2, 20
    Qp = np.linalg.qr(rng.standard_normal((N, N)))[0]
    Ap = Qp @ np.diag(rng.uniform(0.6, 0.97, N)) @ Qp.T
    Bp = 0.3 * rng.standard_normal((N, m))
    Phi = Qp[:, :r] @ rng.standard_normal((r, r))  # not orthonormal: Ψ = Φ(ΦᵀΦ)⁻¹
    Psi = Phi @ np.linalg.inv(Phi.T @ Phi)
    A, B, C = Psi.T @ Ap @ Phi, Psi.T @ Bp, rng.standard_normal((p, N)) @ Phi
    Kfb, Kff = 0.2 * rng.standard_normal((m, r)), rng.standard_normal((m, p))
    Wy = rng.standard_normal((3, p))
    u_hi, u_lo = np.array([1.0, 2.0, -0.5]), np.array([-1.5, 0.5, -3.0])
    opts = (Wy, u_lo, u_hi, 0.3, 1e-9, 1e-2, 3e-2)
    mon = WindowMonitor(A, B, C, Phi, left_basis=Psi, window=W, overlap=0.75, u_max=u_hi, u_min=u_lo,
                        W_y=Wy, rel_floor=0.3, abs_floor=1e-9, stride=M)
    assert mon.stride == M and mon.hop == 5
    K = 97 * 4 + 3
    Yref = np.repeat(rng.standard_normal((K // 97 + 1, p)), 97, axis=0)[:K]
    Yref[:3] = 0.0
    pulse = 35 * M + 1  # a two-step pulse strictly inside block 35 (M = 4)
    Yref[pulse : pulse + 2] += 2.0
    x = np.zeros(N)
    X, Y, U, Rhat = [], np.empty((K, p)), np.empty((K, m)), []
    for k in range(K):
        rh = Psi.T @ x + 0.01 * rng.standard_normal(r)
        U[k] = np.clip(Kff @ Yref[k] - Kfb @ rh + 0.5 * rng.standard_normal(m), -3.5, 3.5)
        Y[k] = C @ (Psi.T @ x) + 0.05 * rng.standard_normal(p)
        Y[k] *= k > 1  # y_scale still 0: not counted in ρ̄
        # no snapshot at the start of block 10 (a ρ̄ anchor: the estimate anchors) and inside blocks
        X.append(None if k in (10 * M, 13 * M + 1, 18 * M + 2) else x + 1e-3 * rng.standard_normal(N))
        Rhat.append(None if k % 37 == 0 else rh)
        x = Ap @ x + Bp @ U[k] + 0.1 * rng.standard_normal(N)
    mets = [mon.update(k, X[k], Y[k], U[k], Yref[k], Rhat[k]) for k in range(K)]
    mets = [m_ for m_ in mets if m_ is not None]
    ref = _reference_windows(M, W, mon.hop, (A, B, C), X, Psi, Y, U, Yref, Rhat, opts)
    assert [m_.step for m_ in mets] == [row[0] for row in ref]
    n_hat = n_rank = 0
    for m_, (_, e_bar, rho_bar, s_bar, rho_hat, block, _) in zip(mets, ref):
        assert m_.e_bar == pytest.approx(e_bar, rel=1e-12, nan_ok=True)
        assert m_.rho_bar == pytest.approx(rho_bar, rel=1e-12, nan_ok=True)
        assert m_.s_bar == pytest.approx(s_bar, rel=1e-12, abs=1e-15)
        assert m_.rho_hat == pytest.approx(rho_hat, rel=1e-9, nan_ok=True)
        n_hat += not math.isnan(rho_hat)
        if block is None:
            assert m_.rank is None and m_.theta_max is None
        else:
            # angle against the rank-k dominant left singular subspace of the block snapshots
            n_rank += 1
            kk = numerical_rank(block, rtol=1e-2)
            Uk = np.linalg.svd(block, full_matrices=False)[0][:, :kk]
            assert m_.rank == kk
            assert m_.theta_max == pytest.approx(largest_principal_angle(Phi, Uk), abs=1e-7)
    assert n_hat > 5 and 0 < n_rank < len(mets)
    assert all(np.isfinite(m_.rho_bar) for m_ in mets) and np.isfinite(mets[0].e_bar)
    if M == 4:  # the in-block pulse is invisible at the samples, yet its pairs are left out
        S = np.arange(K // M) * M
        assert np.array_equal(Yref[S[35]], Yref[S[36]]) and not np.array_equal(Yref[pulse], Yref[S[35]])
        L = min(mon.hop, W // 5)
        b0 = ref[5][0] // M - W + 1  # window 5 spans blocks 25..44 and fits ρ̂ without the
        assert b0 == 25 and np.isfinite(ref[5][4])  # L pairs whose interval holds block 35
        assert all(35 - b0 - i not in ref[5][6] for i in range(L)) and 35 - b0 - L in ref[5][6]


@pytest.mark.parametrize("noise", [0.0, 1e-3])
def test_stride_on_faster_sampled_system_reports_per_step_radius(noise: float) -> None:
    """The same loop sampled M = 5 times faster (per-step eigenvalues λ^{1/M}) and seen with
    stride M gives the same fit on the same samples as a stride-1 monitor of the slow loop, so
    ρ̂_fast^M = ρ̂_slow, and ρ̂_fast ≈ the fast loop's per-step spectral radius. Set-point steps
    fall between samples."""
    rng = np.random.default_rng(13)
    r, W, M = 4, 50, 5
    Q = np.linalg.qr(rng.standard_normal((r, r)))[0]
    lam_fast = np.array([0.995, 0.97, 0.9, 0.6])
    A_fast, B_fast = Q @ np.diag(lam_fast) @ Q.T, 0.01 * rng.standard_normal((r, 1))
    A, B, C = _rom(r, m=1, p=1)
    fast = WindowMonitor(A, B, C, window=W, stride=M)
    slow = WindowMonitor(A, B, C, window=W)
    x = rng.standard_normal(r)
    rho_fast, rho_slow = [], []
    for k in range(12 * W * M):
        yr = np.array([1.0 if (k // 1003) % 2 == 0 else -1.0])
        m_f = fast.update(k, None, np.ones(1), np.zeros(1), yr, x)
        if k % M == 0:
            m_s = slow.update(k // M, None, np.ones(1), np.zeros(1), yr, x)
            if m_s is not None:
                rho_slow.append(m_s.rho_hat)
        if m_f is not None:
            assert m_f.step == k and (k + 1) % (fast.hop * M) == 0
            rho_fast.append(m_f.rho_hat)
        x = A_fast @ x + B_fast @ yr + noise * rng.standard_normal(r)
    rho_fast, rho_slow = np.array(rho_fast), np.array(rho_slow)
    assert rho_fast.size == rho_slow.size > 50 and np.isfinite(rho_fast).sum() > 30  # NaN: settled
    np.testing.assert_allclose(rho_fast**M, rho_slow, rtol=1e-12)
    fin = rho_fast[np.isfinite(rho_fast)]
    dev = np.abs(fin - lam_fast[0])  # largest right after a set-point step (fewer pairs)
    assert np.max(dev) < (1e-3 if noise == 0.0 else 3e-3)
    assert np.median(dev) < (1e-6 if noise == 0.0 else 1e-3)


def test_stride_validation_window_timing_and_reset() -> None:
    A, B, C = _rom()
    for bad in (0, -2, 2.5, True):
        with pytest.raises(ValueError):
            WindowMonitor(A, B, C, stride=bad)
    mon = WindowMonitor(A, B, C, window=50, overlap=0.8, stride=4)
    assert mon.stride == 4 and mon.hop == 10

    def closes(n):
        return [k for k in range(n) if mon.update(k, None, np.ones(2), np.zeros(2), np.ones(2), np.zeros(4))]

    assert closes(300) == [199, 239, 279]
    mon.reset()
    assert closes(7) == [] and closes(200) == [192]  # 200 steps after the reset
    mon.set_rom(A, B, C)
    assert closes(200) == [199]


def test_u_model_drives_the_prediction_and_u_the_saturation() -> None:
    rng = np.random.default_rng(17)
    A, B, C = _rom()
    K, W = 90, 20
    Y, U, Yr = rng.standard_normal((K, 2)) + 2.0, rng.uniform(-0.9, 0.9, (K, 2)), np.ones((K, 2))
    Um = U + rng.standard_normal((K, 2))  # e.g. a measured input disturbance: it exceeds the limits, U never does
    Rh = rng.standard_normal((K, 4))
    kw = dict(window=W, u_max=np.ones(2), stride=2)
    mon, ref_rho, ref_sat = WindowMonitor(A, B, C, **kw), WindowMonitor(A, B, C, **kw), WindowMonitor(A, B, C, **kw)
    for k in range(K):
        m = mon.update(k, None, Y[k], U[k], Yr[k], Rh[k], u_model=Um[k])
        m1 = ref_rho.update(k, None, Y[k], Um[k], Yr[k], Rh[k])
        m2 = ref_sat.update(k, None, Y[k], U[k], Yr[k], Rh[k])
        if m is not None:
            assert m.rho_bar == m1.rho_bar != m2.rho_bar and m.s_bar == m2.s_bar != m1.s_bar


def test_error_scale_defines_the_regulation_error():
    """y_ref ≡ 0: ē_w is NaN without a scale and ‖y‖ / scale with one."""
    rng = np.random.default_rng(5)
    A, B, C = 0.9 * np.eye(3), rng.standard_normal((3, 1)), rng.standard_normal((2, 3))
    mon = WindowMonitor(A, B, C, window=10, overlap=0.0)
    Y = rng.standard_normal((20, 2))
    out = [mon.update(k, None, Y[k], np.zeros(1), np.zeros(2)) for k in range(10)]
    assert math.isnan(out[-1].e_bar)
    mon.set_error_scale(2.0)
    out = [mon.update(k, None, Y[k], np.zeros(1), np.zeros(2)) for k in range(10, 20)]
    assert out[-1].e_bar == pytest.approx(np.mean(np.linalg.norm(Y[10:], axis=1)) / 2.0, rel=1e-12)
    with pytest.raises(ValueError):
        mon.set_error_scale(-1.0)


# ------------------------------------------------------------------- ROM objects (for_rom)
def _linear_rom(r=5, m=2, p=3, N=30, seed=0, petrov=False):
    from aurora_flow.contracts import LinearROM

    rng = np.random.default_rng(seed)
    A, B, C = _rom(r, m, p, seed)
    Phi = np.linalg.qr(rng.standard_normal((N, r)))[0]
    Psi = Phi
    if petrov:  # oblique: Φ scaled, Ψ its dual basis (ΨᵀΦ = I)
        Phi = Phi @ np.diag(rng.uniform(0.5, 2.0, r))
        Psi = np.linalg.pinv(Phi).T
    return LinearROM("test", Phi, Psi, np.zeros((r, r)), np.zeros((r, m)), C, np.zeros((p, m)), A, B, 0.1)


class _MapROM:
    """A ReducedModel with r_{k+1} = A r + B u − γ r³ (elementwise), y = C r: not a LinearROM,
    so the monitor runs its nonlinear path. Counts its step calls."""

    method, sample_time, info = "map", 0.1, {}

    def __init__(self, A, B, C, basis=None, left_basis=None, gamma=0.0):
        self.A, self.B, self.C, self.gamma = A, B, C, gamma
        self.basis, self.left_basis = basis, basis if left_basis is None else left_basis
        self.calls = 0

    @property
    def order(self):
        return self.A.shape[0]

    def step(self, r, u):
        self.calls += 1
        out = self.A @ r + self.B @ u
        return out - self.gamma * r**3 if self.gamma else out

    def output(self, r):
        return self.C @ r

    def project(self, x):
        return self.left_basis.T @ x

    def lift(self, r):
        return self.basis @ r

    def linearize(self, r0, u0):
        raise NotImplementedError


def _loop_data(rom, K, seed, gamma=None, noise=0.0):
    """Full states x_k = Φ r_k of the map r_{k+1} = A r + B u − γ r³ (γ: the ROM's unless given;
    plus process noise), its outputs and inputs."""
    rng = np.random.default_rng(seed)
    A, B, C = (rom.Ad, rom.Bd, rom.Cr) if hasattr(rom, "Ad") else (rom.A, rom.B, rom.C)
    g = getattr(rom, "gamma", 0.0) if gamma is None else gamma
    U = rng.uniform(-1, 1, (K, B.shape[1]))
    r, X, Y = 0.5 * rng.standard_normal(A.shape[0]), [], []
    for k in range(K):
        X.append(rom.basis @ r)
        Y.append(C @ r)
        r = A @ r + B @ U[k] - g * r**3 + noise * rng.standard_normal(r.size)
    return np.array(X), np.array(Y), U


def _metrics(mon, X, Y, U, yref=None):
    yref = np.ones(Y.shape[1]) if yref is None else yref
    return [m.to_dict() for k in range(len(Y)) if (m := mon.update(k, X[k], Y[k], U[k], yref)) is not None]


def _same(a, b, skip=()):
    """== entry by entry, NaN equal to NaN (bitwise for floats)."""
    assert len(a) == len(b) > 0
    for x, y in zip(a, b):
        for key in x.keys() - set(skip):
            v, w = x[key], y[key]
            assert v == w or (isinstance(v, float) and math.isnan(v) and math.isnan(w)), (key, v, w)


@pytest.mark.parametrize("petrov", [False, True])
def test_for_rom_of_linear_rom_is_the_constructor_bit_for_bit(petrov: bool) -> None:
    rom = _linear_rom(petrov=petrov)
    X, Y, U = _loop_data(rom, 300, seed=1, noise=0.3)
    kw = {"window": 20, "overlap": 0.8, "u_max": 0.99 * np.ones(2), "stride": 2}
    # the runtime's rule: Ψ = None for a Galerkin ROM (left basis is the basis), else Ψ
    direct = WindowMonitor(rom.Ad, rom.Bd, rom.Cr, rom.basis, left_basis=rom.left_basis if petrov else None, **kw)
    ref = _metrics(direct, X, Y, U)
    mon = WindowMonitor.for_rom(rom, **kw)
    _same(_metrics(mon, X, Y, U), ref)
    assert all(np.isfinite(m["rho_bar"]) and m["rank"] is not None for m in ref)
    # set_reduced_model: the same path back from a nonlinear ROM
    mon.set_reduced_model(_MapROM(rom.Ad, rom.Bd, rom.Cr, rom.basis, rom.left_basis))
    mon.set_reduced_model(rom)
    _same(_metrics(mon, X, Y, U), ref)


def test_nonlinear_path_with_a_linear_map_agrees_with_linear_monitor() -> None:
    rom = _linear_rom(petrov=True, seed=2)
    X, Y, U = _loop_data(rom, 300, seed=3, noise=0.3)
    kw = {"window": 20, "overlap": 0.8, "u_max": 0.99 * np.ones(2)}
    ref = _metrics(WindowMonitor.for_rom(rom, **kw), X, Y, U)
    wrapped = _MapROM(rom.Ad, rom.Bd, rom.Cr, rom.basis, rom.left_basis)
    mon = WindowMonitor.for_rom(wrapped, **kw)
    calls0 = wrapped.calls
    got = _metrics(mon, X, Y, U)
    assert wrapped.calls - calls0 >= 4 * 300  # ⌈W/hop⌉ = 5 predictions, ≥ 4 started at any step
    assert len(got) == len(ref)
    for a, b in zip(got, ref):
        assert np.isfinite(b["rho_bar"]) and b["rho_bar"] > 0.05
        assert a["rho_bar"] == pytest.approx(b["rho_bar"], rel=1e-12, abs=1e-14)
    _same(got, ref, skip=("rho_bar",))  # the other metrics do not depend on the predictions


def test_nonlinear_rom_residual_is_zero_on_its_own_map_and_not_on_another() -> None:
    rng = np.random.default_rng(4)
    A, B, C = np.diag([0.8, 0.6, 0.5, 0.3]), 0.4 * rng.standard_normal((4, 2)), rng.standard_normal((2, 4))
    Phi = np.linalg.qr(rng.standard_normal((30, 4)))[0]
    rom = _MapROM(A, B, C, Phi, gamma=0.3)  # r_{k+1} = A r + B u − 0.3 r³
    kw = {"window": 20, "overlap": 0.8}
    X, Y, U = _loop_data(rom, 200, seed=5)
    R = X @ Phi
    assert np.abs(R).max() < 2 and np.abs(0.3 * R**3).max() > 0.2  # bounded, and the cubic term matters
    same = _metrics(WindowMonitor.for_rom(rom, **kw), X, Y, U)
    assert len(same) == 46 and max(m["rho_bar"] for m in same) <= 1e-10
    # the plant's γ halved, and the linear part alone (γ = 0) on the ROM's own data
    X2, Y2, U2 = _loop_data(rom, 200, seed=5, gamma=0.15)
    other = _metrics(WindowMonitor.for_rom(rom, **kw), X2, Y2, U2)
    lin = _metrics(WindowMonitor.for_rom(_MapROM(A, B, C, Phi), **kw), X, Y, U)
    assert min(m["rho_bar"] for m in other) > 1e-2 and min(m["rho_bar"] for m in lin) > 1e-2


def test_for_rom_validation_and_divergence() -> None:
    A, B, C = _rom(4, 2, 2)

    class NoStep:
        order, basis, left_basis = 4, None, None

    with pytest.raises(TypeError, match="step"):
        WindowMonitor.for_rom(NoStep())
    with pytest.raises(TypeError, match="left basis"):
        WindowMonitor.for_rom(_MapROM(A, B, C), left_basis=np.eye(4))
    bad = _MapROM(A, B, C)
    bad.step = lambda r, u: np.zeros(3)
    with pytest.raises(ValueError, match="shape"):
        WindowMonitor.for_rom(bad)
    with pytest.raises(ValueError, match="u_max"):
        WindowMonitor.for_rom(_MapROM(A, B, C), n_inputs=2, u_max=np.ones(3))
    no_b = _MapROM(A, B, C)
    del no_b.B
    no_b.step = lambda r, u: A @ r
    with pytest.raises(ValueError, match="n_inputs"):
        WindowMonitor.for_rom(no_b)
    # no basis: no rank/angle (a controller estimate anchors the predictions); m from B
    mon = WindowMonitor.for_rom(_MapROM(A, B, C), window=10, overlap=0.0)
    assert (mon.m, mon.p, mon.r, mon.N) == (2, 2, 4, None)
    mets = [m for k in range(10) if (m := mon.update(k, None, np.ones(2), np.zeros(2), np.ones(2), np.ones(4)))]
    assert mets[-1].rank is None and mets[-1].theta_max is None and np.isfinite(mets[-1].rho_bar)
    # a prediction that blows up scores +∞ (no NaN, no warning)
    boom = _MapROM(A, B, C, gamma=-1.0)  # r + r³: escapes to ∞ from r = 10
    mon = WindowMonitor.for_rom(boom, window=10, overlap=0.0)
    with np.errstate(all="raise"):
        mets = [m for k in range(10) if (m := mon.update(k, None, np.ones(2), np.zeros(2), np.ones(2), 10 * np.ones(4)))]
    assert mets[-1].rho_bar == math.inf


def test_a_prediction_that_blows_up_leaves_the_others_in_flight_untouched() -> None:
    """Overlapping windows: predictions started from r = 10 on r + r³ escape to ∞ (their windows
    score +∞), and the ones started later from the fixed point r = 0 keep being stepped and
    scored every sample: with y ≡ (1, 1) and ŷ ≡ 0 each of their windows scores exactly 1."""
    A, B, C = _rom(4, 2, 2)
    mon = WindowMonitor.for_rom(_MapROM(A, B, C, gamma=-1.0), window=10, overlap=0.8)
    rho = []
    with np.errstate(all="raise"):
        for k in range(40):
            r = 10 * np.ones(4) if k < 3 else np.zeros(4)
            if (m := mon.update(k, None, np.ones(2), np.zeros(2), np.ones(2), r)) is not None:
                rho.append(m.rho_bar)
    assert rho[0] == math.inf and all(v == pytest.approx(1.0, abs=1e-15) for v in rho[2:])


def test_rom_bases_a_non_orthonormal_galerkin_basis_is_its_own_projector() -> None:
    from aurora_flow.supervision.monitor import _rom_bases

    class Rom:
        order = 2

        def __init__(self, basis, left):
            self.basis, self.left_basis = basis, left

    Q = np.linalg.qr(np.random.default_rng(0).standard_normal((6, 2)))[0]
    skew = Q @ np.array([[2.0, 0.3], [0.0, 0.5]])
    assert _rom_bases(Rom(Q, Q))[1] is None  # orthonormal Galerkin: Ψ = Φ implied
    assert _rom_bases(Rom(skew, skew))[1] is skew  # Ψ must be given: Φ itself
    assert _rom_bases(Rom(Q, skew))[1] is skew  # Petrov–Galerkin: its own Ψ


def test_excitation_tol_decides_which_windows_estimate_a_radius() -> None:
    """A window whose centred motion is 10 % of ‖r‖ estimates ρ̂_w at the default 3 % and not at 50 %."""
    A, B, C = _rom()
    rho = {}
    for tol in (3e-2, 0.5):
        mon = WindowMonitor(A, B, C, window=10, overlap=0.0, excitation_tol=tol)
        for k in range(10):
            m = mon.update(k, None, np.ones(2), np.zeros(2), np.ones(2), np.ones(4) * (1 + 0.1 * math.sin(k)))
        rho[tol] = m.rho_hat
    assert math.isfinite(rho[3e-2]) and math.isnan(rho[0.5])


def test_negative_floors_are_refused_by_name() -> None:
    A, B, C = _rom()
    for bad in ({"snapshot_noise": -1e-3}, {"rel_floor": -0.1}, {"abs_floor": -1.0}):
        with pytest.raises(ValueError, match="snapshot_noise, rel_floor and abs_floor must be non-negative"):
            WindowMonitor(A, B, C, **bad)


def test_reset_gives_back_a_fresh_strided_monitor() -> None:
    """After reset() the same data give the same windows, bit for bit, as a new monitor's (the
    stride's block accumulators start from zero again)."""
    A, B, C = _rom()
    rng = np.random.default_rng(11)
    Y, U, R = rng.standard_normal((120, 2)), 0.1 * rng.standard_normal((120, 2)), rng.standard_normal((120, 4))

    def windows(mon):
        return [m.to_dict() for k in range(120) if (m := mon.update(k, None, Y[k], U[k], np.ones(2), R[k]))]

    fresh = windows(WindowMonitor(A, B, C, window=10, overlap=0.5, stride=3))
    used = WindowMonitor(A, B, C, window=10, overlap=0.5, stride=3)
    windows(used)
    used.reset()
    _same(windows(used), fresh)
