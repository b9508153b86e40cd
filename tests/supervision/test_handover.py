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
