"""Control stage verification: full-order closed-loop check (dense vs matrix-free paths) and
the time limit turning a run-away check into a named failure."""

from __future__ import annotations

import time

import numpy as np
from aurora_flow_plugins.controllers.lqr import LQR, LQRParams

from aurora_flow.algorithms.discretization import zoh
from aurora_flow.spec import ControlVerificationSpec
from aurora_flow.stages import control
from aurora_flow.testing import tiny_dataset, tiny_rom, tiny_system


def system_zoh(system, Ts):
    """(Φ, Γ) of the tiny system's exact ZOH at Ts."""
    return zoh(system.A, system.B, Ts, E=system.E)


def _design(**params):
    system = tiny_system()
    data = tiny_dataset(system)
    rom = tiny_rom(system, data)
    return system, rom, LQR().design(rom, data, system.metadata, LQRParams(**params))


def test_full_order_radius_dense_matches_matrix_free():
    system, rom, c = _design(integral=True)
    dense, how_d = control.full_order_spectral_radius(system, c.compensator_state_space(), rom.sample_time)
    sparse, how_s = control.full_order_spectral_radius(system, c.compensator_state_space(), rom.sample_time,
                                                       dense_limit=10)
    assert "dense" in how_d and "ARPACK" in how_s
    assert dense < 1.0
    # Crank–Nicolson vs exact ZOH of the slow dominant modes: O((λ Ts)³) per step
    assert abs(dense - sparse) < 1e-3


def test_full_order_radius_of_a_cascade_is_its_loop_held_over_the_period():
    """An inner law u = F_ref v − F_y y with period 1 is the same loop as the compensator composed
    with it; over D samples the radius is that of the plant closed by the inner law, held over D
    samples, with the compensator acting once (an independent product of the D one-sample maps)."""
    system, rom, c = _design(integral=False)
    AK, BK, CK, DK = c.compensator_state_space()
    m, p = system.m, system.p
    rng = np.random.default_rng(0)
    F_ref, F_y = np.eye(m) + 0.1 * rng.standard_normal((m, m)), 0.05 * rng.standard_normal((m, p))
    composed = (AK, BK, F_ref @ CK, F_ref @ DK - F_y)
    plain, _ = control.full_order_spectral_radius(system, composed, rom.sample_time)
    once, how = control.full_order_spectral_radius(system, (AK, BK, CK, DK), rom.sample_time,
                                                   inner=(F_ref, F_y), period=1)
    assert abs(once - plain) < 1e-12 and "held over 1 samples" in how
    D = 3
    held, _ = control.full_order_spectral_radius(system, (AK, BK, CK, DK), rom.sample_time,
                                                 inner=(F_ref, F_y), period=D)
    Phi, Gam = system_zoh(system, rom.sample_time)
    C = np.asarray(system.C.toarray() if hasattr(system.C, "toarray") else system.C, dtype=float)
    n, nk = Phi.shape[0], AK.shape[0]
    monodromy = np.zeros((n + nk, n + nk))
    for j in range(n + nk):  # the map over D samples, column by column: v computed once, then held
        x, xi = np.eye(n + nk)[j, :n], np.eye(n + nk)[j, n:]
        v = CK @ xi + DK @ (C @ x)
        xi_next = AK @ xi + BK @ (C @ x)
        for _ in range(D):
            x = Phi @ x + Gam @ (F_ref @ v - F_y @ (C @ x))
        monodromy[:, j] = np.concatenate([x, xi_next])
    assert abs(held - max(abs(np.linalg.eigvals(monodromy)))) < 1e-10
    free, how = control.full_order_spectral_radius(system, (AK, BK, CK, DK), rom.sample_time, dense_limit=1,
                                                   inner=(F_ref, F_y), period=D)
    assert "ARPACK" in how and abs(free - held) < 1e-3  # Crank–Nicolson against the exact ZOH


def test_full_order_check_flags_an_unstable_loop():
    system, rom, c = _design(integral=False)
    AK, BK, CK, DK = c.compensator_state_space()
    rho, _ = control.full_order_spectral_radius(system, (AK, BK, -50.0 * CK, -50.0 * DK), rom.sample_time)
    assert rho > 1.0  # positive feedback of large gain


def test_verify_reports_full_order_check():
    system, rom, c = _design()
    checks = {ch.name: ch for ch in control.verify(c, rom, system, ControlVerificationSpec().model_dump())}
    assert checks["full_order_spectral_radius"].passed
    assert checks["full_order_spectral_radius"].value < 1.0


def test_forced_hang_is_a_named_failed_check(monkeypatch):
    system, rom, c = _design()

    def hang(*args, **kwargs):
        time.sleep(60)

    monkeypatch.setattr(control, "robustness_measures", hang)
    monkeypatch.setattr(control, "full_order_spectral_radius", hang)
    limits = ControlVerificationSpec(time_limit=0.5).model_dump()
    t0 = time.perf_counter()
    checks = {ch.name: ch for ch in control.verify(c, rom, system, limits)}
    assert time.perf_counter() - t0 < 10.0
    for name in ("sigma_min_return_difference", "full_order_spectral_radius"):
        assert not checks[name].passed
        assert "time limit exceeded" in checks[name].detail
        assert np.isnan(checks[name].value)
    assert checks["closed_loop_spectral_radius"].passed


def test_rom_loop_check_runs_the_design_on_its_nonlinear_rom():
    """A computed-torque design on the rigid Panda ROM tracks the training run on that ROM; the
    same law with its sign flipped leaves the outputs' range, and the check fails."""
    import pytest

    pytest.importorskip("pinocchio")
    from aurora_flow.testing import tiny_lagrangian
    from aurora_flow_plugins.controllers.computed_torque import ComputedTorque, ComputedTorqueParams

    system, data, rom = tiny_lagrangian()
    design = ComputedTorque().design(rom, data, system.metadata, ComputedTorqueParams())
    rng = np.random.default_rng(1)
    moved = data.train.Y + 0.02 * np.sin(np.linspace(0, 3, data.train.Y.shape[0]))[:, None] * rng.standard_normal(
        data.train.Y.shape[1])
    run = type(data.train)(t=data.train.t, U=data.train.U, X=data.train.X, Y=moved)
    data = type(data)(train=run, validation=run, sample_time=data.sample_time, excitation="moved")
    good = control.rom_loop_check(design, rom, data, system.metadata, 10.0)
    assert good.passed and good.value < 10.0 and "J_track" in good.detail

    class Flipped:
        def __init__(self, policy):
            self.inner = policy

        def reset(self, y0, x0=None):
            self.inner.reset(y0, x0)

        def step(self, y, y_ref, x=None, *, t=0.0):
            return -50.0 * self.inner.step(y, y_ref, x, t=t)

    class Destabilized:
        needs_full_state = False

        def policy(self):
            return Flipped(design.policy())

    bad = control.rom_loop_check(Destabilized(), rom, data, system.metadata, 10.0)
    assert not bad.passed
