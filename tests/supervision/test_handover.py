"""Bumpless hand-over between two controllers at a switch (runtime ``_transfer``)."""

from __future__ import annotations

import numpy as np
import pytest

from aurora_flow.supervision.runtime import _transfer
from aurora_flow.testing import tiny_dataset, tiny_rom, tiny_system
from aurora_flow_plugins.controllers.lqr import LQR, LQRParams


@pytest.fixture(scope="module")
def sine_designs():
    system = tiny_system()
    data = tiny_dataset(system)
    rom = tiny_rom(system, data)
    Ts = rom.sample_time
    period = 2000 * Ts  # a slow sine: θ = ωT_s ≈ 3e-3, where a lost reference memory costs y_ref/θ
    make = LQR()
    first = make.design(rom, data, system.metadata, LQRParams(rho=1.0, estimator="kalman", reference_period=period))
    retuned = make.design(rom, data, system.metadata, LQRParams(rho=0.7, estimator="kalman", reference_period=period))
    return system, rom, first, retuned, period


def test_harmonic_feedforward_continues_across_a_switch(sine_designs):
    system, rom, first, retuned, period = sine_designs
    Ts = rom.sample_time
    k = np.arange(400)
    Y_ref = np.sin(2 * np.pi * k * Ts / period)[:, None] * np.ones((1, system.p))
    old, x, y = first.policy(), np.zeros(system.n), np.zeros(system.p)
    old.reset(y, x)
    for i in range(300):
        old.step(y, Y_ref[i])
    new = retuned.policy()
    _transfer(old, new, y, x)
    # the same reference history: the new design's feedforward is its own steady-state map, not a spike
    r_new, u_new = new.feedforward(Y_ref[300])
    fresh = retuned.policy()
    fresh.reset(y, x)
    fresh.feedforward(Y_ref[299])
    r_ref, u_ref = fresh.feedforward(Y_ref[300])
    np.testing.assert_allclose(u_new, u_ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(r_new, r_ref, rtol=1e-12, atol=1e-12)
    # what a hand-over without the reference memory would have applied
    lost = retuned.policy()
    lost.reset(y, x)
    _, u_lost = lost.feedforward(Y_ref[300])
    assert np.linalg.norm(u_lost) > 20 * np.linalg.norm(u_ref)


def test_same_basis_compares_the_left_bases_by_value():
    from types import SimpleNamespace

    from aurora_flow.supervision.runtime import _same_basis

    psi = np.arange(6.0).reshape(3, 2)
    rom = SimpleNamespace(order=2, left_basis=psi)
    assert _same_basis(rom, SimpleNamespace(order=2, left_basis=psi.copy()))  # a cached copy: equal
    assert not _same_basis(rom, SimpleNamespace(order=2, left_basis=psi + 1e-12))
    assert not _same_basis(rom, SimpleNamespace(order=1, left_basis=psi[:, :1]))
    assert not _same_basis(rom, SimpleNamespace(order=2, left_basis=None))
    # a ROM without bases (e.g. a nonlinear one) has the same 'none' basis as another such ROM
    assert _same_basis(SimpleNamespace(order=2), SimpleNamespace(order=2, left_basis=None))
    assert _same_basis(SimpleNamespace(order=2, left_basis=None), SimpleNamespace(order=2))


def test_a_handover_to_a_policy_without_the_carried_state_only_resets_it():
    from types import SimpleNamespace

    from aurora_flow.supervision.runtime import CARRIED_STATE

    calls = []
    old = SimpleNamespace(**{name: np.ones(2) for name in CARRIED_STATE})
    new = SimpleNamespace(reset=lambda y, x: calls.append((y, x)))  # none of CARRIED_STATE, no align
    y, x = np.zeros(1), np.zeros(3)
    _transfer(old, new, y, x, u_last=np.zeros(1), y_ref=np.zeros(1))
    assert calls == [(y, x)] and not any(hasattr(new, name) for name in CARRIED_STATE)


def test_switched_policy_limits_given_as_integers_with_one_side_open():
    from aurora_flow.supervision.runtime import _SwitchedPolicy

    policy = _SwitchedPolicy.__new__(_SwitchedPolicy)  # the bounds alone: no design needed
    policy.set_limits(None, [1, 2])  # integers, as a YAML file gives them
    lo, hi = policy._bounds
    np.testing.assert_array_equal(lo, [-np.inf, -np.inf])
    np.testing.assert_array_equal(hi, [1.0, 2.0])
    policy.set_limits([-3, -4], None)
    assert policy._bounds[1].shape == (2,)  # the open side has one bound per input
    np.testing.assert_array_equal(policy._bounds[1], [np.inf, np.inf])


def test_the_c3_limit_cut_narrows_declared_limits_from_the_onset_only():
    from types import SimpleNamespace

    from aurora_flow.supervision.runtime import SupervisedLoop

    def limits(k, u_min0, u_max0, factor=0.6):
        loop = SimpleNamespace(fault=SimpleNamespace(onset=10, limit_factor=factor), u_min0=u_min0, u_max0=u_max0,
                               _cut=None)
        return SupervisedLoop._limits(loop, k)

    lo, hi = np.array([-1.0, -2.0]), np.array([1.0, 2.0])
    assert limits(9, lo, hi) == (lo, hi)  # before the onset: the plant's own limits
    cut = limits(10, lo, hi)
    np.testing.assert_allclose(cut[0], 0.6 * lo)
    np.testing.assert_allclose(cut[1], 0.6 * hi)
    assert limits(12, lo, hi, factor=1.0) == (lo, hi)  # no cut asked for
    assert limits(12, None, None) == (None, None)  # nothing declared: nothing to cut
