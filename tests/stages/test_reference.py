"""Reference signals of the Evaluation stage: the optional raised-cosine ramp-in."""

import math

import numpy as np
import pytest
from pydantic import ValidationError

from aurora_flow.spec import ReferenceSpec
from aurora_flow.stages.runner import reference_signal


def _spec(**kw):
    return ReferenceSpec(**kw).model_dump()


def test_no_ramp_is_unchanged_and_ramp_zero_is_the_same():
    t = np.linspace(0.0, 10.0, 1001)
    for kind in ("step", "square", "sine"):
        base = reference_signal(_spec(kind=kind, amplitude=2.0, start=1.0, period=4.0), t, 2)
        zero = reference_signal(_spec(kind=kind, amplitude=2.0, start=1.0, period=4.0, ramp=0.0), t, 2)
        np.testing.assert_array_equal(base, zero)
    step = reference_signal(_spec(kind="step", amplitude=[1.0, -3.0], start=1.0), t, 2)
    np.testing.assert_array_equal(step[t < 1.0], 0.0)
    np.testing.assert_array_equal(step[t >= 1.0], np.array([[1.0, -3.0]]).repeat(np.sum(t >= 1.0), 0))


def test_ramp_is_the_raised_cosine_envelope_times_the_signal():
    t = np.linspace(0.0, 20.0, 2001)
    start, ramp, period = 2.0, 5.0, 3.0
    y = reference_signal(_spec(kind="sine", amplitude=[1.0, -0.5], start=start, period=period, ramp=ramp), t, 2)
    # independent reference, written point by point
    expected = np.zeros((t.size, 2))
    for k, tk in enumerate(t):
        if tk < start:
            continue
        env = 0.5 * (1.0 - math.cos(math.pi * (tk - start) / ramp)) if tk < start + ramp else 1.0
        expected[k] = env * math.sin(2.0 * math.pi * (tk - start) / period) * np.array([1.0, -0.5])
    np.testing.assert_allclose(y, expected, atol=1e-12)
    # after the ramp: exactly the un-ramped sine
    plain = reference_signal(_spec(kind="sine", amplitude=[1.0, -0.5], start=start, period=period), t, 2)
    after = t >= start + ramp
    np.testing.assert_array_equal(y[after], plain[after])


def test_ramped_step_is_smooth_and_monotone():
    t = np.linspace(0.0, 10.0, 10001)
    y = reference_signal(_spec(kind="step", amplitude=1.0, start=1.0, ramp=4.0), t, 1)[:, 0]
    assert y[0] == 0.0 and y[-1] == 1.0
    assert np.all(np.diff(y) >= -1e-15)  # monotone
    assert np.max(np.abs(np.diff(y))) < 2e-3  # no jump (a plain step jumps by 1)
    slope = np.diff(y) / np.diff(t)
    assert abs(slope[np.searchsorted(t, 1.0)]) < 1e-3 and abs(slope[-1]) < 1e-12  # zero slope at both ends
    assert np.max(slope) == pytest.approx(math.pi / 8.0, rel=1e-3)  # peak π/(2 T_r) at mid-ramp


def test_negative_ramp_is_rejected():
    with pytest.raises(ValidationError):
        ReferenceSpec(kind="step", ramp=-1.0)


@pytest.mark.parametrize("kind", ["step", "sine"])
def test_a_rate_output_tracks_the_derivative_of_its_angle(kind):
    """Output 1 declared the rate of output 0: its reference is d/dt of output 0's, envelope included."""
    t = np.linspace(0.0, 6.0, 60001)
    spec = _spec(kind=kind, amplitude=[0.3, 99.0], start=0.5, period=2.0, ramp=1.0)
    y = reference_signal(spec, t, 2, rates=[(1, 0)])
    numeric = np.gradient(y[:, 0], t)
    inside = (t > 0.51) & (np.abs(t - 1.5) > 0.01) & (t < 5.99)  # away from the switch-on, ramp end, last sample
    np.testing.assert_allclose(y[inside, 1], numeric[inside], atol=2e-5 * np.max(np.abs(numeric)))
    assert np.max(np.abs(y[:, 1])) > 0.1  # a moving reference, and 99 (the rate's own amplitude) unused
    assert np.max(np.abs(y[:, 1])) < 2.0


def test_references_are_excursions_from_the_trim_output():
    from aurora_flow_plugins.systems.panda import Panda

    from aurora_flow.stages.runner import scenario_signals, trim_output

    plugin = Panda()
    panda = plugin.build(plugin.Params(sample_time=1e-3))
    spec = _spec(kind="step", amplitude=0.1, start=0.0)
    config = {"scenario": {"name": "s", "perturbation": {}, "seed": 0}, "reference": spec, "noise_std": 0.0,
              "duration": 0.05}
    signals = scenario_signals(config, panda, 1e-3)
    ybar = trim_output(panda)
    assert np.linalg.norm(ybar) > 1.0  # the nominal pose
    np.testing.assert_allclose(signals.offset, ybar)
    np.testing.assert_allclose(signals.Y_ref[-1, :7] - ybar[:7], 0.1)
    np.testing.assert_allclose(signals.Y_ref[:, 7:], 0.0)  # rates of a held step


def test_a_linear_model_has_no_offset():
    from aurora_flow import testing
    from aurora_flow.stages.runner import scenario_signals

    system = testing.tiny_system()
    config = {"scenario": {"name": "s", "perturbation": {}, "seed": 0}, "reference": _spec(kind="step", amplitude=1.0,
              start=0.0), "noise_std": 0.0, "duration": 1.0}
    signals = scenario_signals(config, system, system.metadata.sample_time)
    assert signals.output_offset is None and np.all(signals.Y_ref == 1.0)
