"""What a fault plan does to the run, from its definition: the C2 ramp's held operator updates,
and the C3 reference shift and disturbance scaling from the onset on (the signals before it
untouched, the caller's arrays never modified)."""

from __future__ import annotations

import numpy as np
import pytest

from aurora_flow.supervision.plan import FaultPlan


def test_a_ramp_holds_at_its_last_operator_update_before_ramp_steps():
    # updates every 10 steps from the onset (103: neither it nor twice it a multiple of 10);
    # ramp_steps = 25 is not a multiple of 10: the last update is at onset + 20, so θ/θ₀ holds at
    # 1 + rate·20·Ts
    plan = FaultPlan("C2", onset=103, ramp_parameter="mass", ramp_rate=0.5, ramp_every=10, ramp_steps=25)
    Ts = 0.01
    assert plan.ramp_scale(102, Ts) == 1.0 == plan.ramp_scale(103, Ts)
    assert plan.ramp_scale(122, Ts) == pytest.approx(1.0 + 0.5 * 10 * Ts)
    assert plan.ramp_scale(128, Ts) == pytest.approx(1.0 + 0.5 * 20 * Ts) == plan.ramp_scale(10_000, Ts)
    assert [k for k in range(90, 200) if plan.parameters_at(k, Ts)] == [103, 113, 123]


@pytest.mark.parametrize("factor", [0.5, 2.0])
def test_the_reference_is_scaled_from_the_onset_only(factor):
    Y = np.arange(12.0).reshape(6, 2) + 1.0
    kept = Y.copy()
    shifted = FaultPlan("C3", onset=4, reference_factor=factor).reference(Y)
    np.testing.assert_array_equal(shifted[:4], kept[:4])
    np.testing.assert_allclose(shifted[4:], factor * kept[4:])
    np.testing.assert_array_equal(Y, kept)  # the scenario's reference is not modified
    assert FaultPlan("C3", onset=4).reference(Y) is Y  # factor 1: nothing to copy


@pytest.mark.parametrize("factor", [0.25, 3.0])
def test_the_scenario_disturbance_is_scaled_from_the_onset_only(factor):
    W = np.linspace(-1.0, 1.0, 10).reshape(5, 2)
    kept = W.copy()
    scaled = FaultPlan("C3", onset=2, disturbance_factor=factor).disturbance(W)
    np.testing.assert_array_equal(scaled[:2], kept[:2])
    np.testing.assert_allclose(scaled[2:], factor * kept[2:])
    np.testing.assert_array_equal(W, kept)
    assert FaultPlan("C3", onset=2).disturbance(W) is W
