"""Excitation plugins: band, amplitude, structure and seeds of prbs, multisine, step and impulse."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from aurora_flow.registry import default_registry


def generate(name: str, n_inputs: int = 2, n_steps: int = 4096, Ts: float = 0.01, seed: int = 0,
             amplitude=(1.0, 2.0), **params) -> np.ndarray:
    plugin = default_registry().get("excitation", name)
    signal = plugin.generate(plugin.Params.model_validate(params), n_inputs, n_steps, Ts, seed,
                             np.asarray(amplitude[:n_inputs], dtype=float))
    assert signal.U.shape == (n_steps, n_inputs) and signal.sample_time == Ts
    return signal.U


def band_fraction(x: np.ndarray, band: float) -> float:
    """Share of the (non-DC) power of x below band · Nyquist."""
    P = np.abs(np.fft.rfft(x - x.mean())) ** 2
    edge = int(band * (P.size - 1))
    return float(P[1:edge + 1].sum() / P[1:].sum())


def test_prbs_is_binary_at_amplitude_and_band_limited():
    U = generate("prbs", band=0.1)
    np.testing.assert_array_equal(np.unique(np.abs(U[:, 0])), [1.0])
    np.testing.assert_array_equal(np.unique(np.abs(U[:, 1])), [2.0])
    # bits held 1/band samples: sinc² spectrum, −3 dB near band · Nyquist, first null at 2 band
    assert band_fraction(U[:, 0], 0.1) > 0.7 and band_fraction(U[:, 0], 0.2) > 0.85
    assert band_fraction(generate("prbs", band=1.0)[:, 0], 0.1) < 0.2  # white-ish without hold


@pytest.mark.parametrize("nbits", [3, 4, 8, 12, 13, 16, 19, 24])
def test_prbs_sequence_is_scipys_maximum_length_sequence(nbits):
    from aurora_flow_plugins.excitations.prbs import max_length_sequence
    from scipy.signal import max_len_seq

    rng = np.random.default_rng(nbits)
    state = rng.integers(0, 2, size=nbits)
    state[0] = 1
    length = min(3 * (2**nbits - 1), 20000)
    expected, _ = max_len_seq(nbits, state=state.copy(), length=length)
    np.testing.assert_array_equal(max_length_sequence(nbits, state, length), expected)
    if nbits <= 12:  # period exactly 2^nbits − 1: one period holds 2^(nbits−1) ones
        period = 2**nbits - 1
        seq = max_length_sequence(nbits, state, 2 * period)
        assert seq[:period].sum() == 2 ** (nbits - 1)
        np.testing.assert_array_equal(seq[:period], seq[period:])
        shorter = [d for d in range(1, period) if period % d == 0 and np.array_equal(seq[d:period], seq[:period - d])]
        assert shorter == []  # no shorter period


def test_multisine_power_only_in_band_with_peak_amplitude():
    U = generate("multisine", band=0.2, band_low=0.05)
    np.testing.assert_allclose(np.abs(U).max(axis=0), [1.0, 2.0])
    half = U.shape[0] // 2
    for j in range(2):
        P = np.abs(np.fft.rfft(U[:, j])) ** 2
        excited = np.flatnonzero(P > 1e-12 * P.max())
        assert excited.min() >= 0.05 * half and excited.max() <= 0.2 * half
    # zippered bins: the two channels share no frequency, so they are orthogonal over the period
    P0, P1 = (np.abs(np.fft.rfft(U[:, j])) > 1e-9 for j in range(2))
    assert not np.any(P0 & P1)
    assert abs(U[:, 0] @ U[:, 1]) < 1e-9 * np.linalg.norm(U[:, 0]) * np.linalg.norm(U[:, 1])


def test_multisine_schroeder_phases_keep_crest_factor_low():
    x = generate("multisine", n_inputs=1, band=0.5)[:, 0]
    crest = np.abs(x).max() / np.sqrt(np.mean(x**2))
    assert crest < 2.0  # random/zero phases give ≈ 3-4 (zero phases: √(2F))
    F = np.count_nonzero(np.abs(np.fft.rfft(x)) > 1e-9)
    assert F == int(0.5 * 2048)


def test_multisine_seeds_shift_but_keep_the_spectrum():
    a, b = generate("multisine", seed=0, band=0.3), generate("multisine", seed=1, band=0.3)
    assert not np.allclose(a, b)
    np.testing.assert_allclose(np.abs(np.fft.rfft(a, axis=0)), np.abs(np.fft.rfft(b, axis=0)), atol=1e-9)
    np.testing.assert_array_equal(a, generate("multisine", seed=0, band=0.3))


def test_multisine_rejects_empty_band():
    with pytest.raises(ValidationError):
        default_registry().get("excitation", "multisine").Params(band=0.1, band_low=0.2)


def test_step_delay_duration_and_sequential_segments():
    U = generate("step", n_steps=100, Ts=0.1, delay=1.0, duration=2.0)
    expected = np.zeros(100)
    expected[10:30] = 1.0
    np.testing.assert_array_equal(U[:, 0], expected)
    np.testing.assert_array_equal(U[:, 1], 2.0 * expected)
    S = generate("step", n_steps=100, Ts=0.1, mode="sequential")
    np.testing.assert_array_equal(S[:50, 0], 1.0)
    np.testing.assert_array_equal(S[50:, 0], 0.0)
    np.testing.assert_array_equal(S[:50, 1], 0.0)
    np.testing.assert_array_equal(S[50:, 1], 2.0)


def test_impulse_width_area_and_sequential():
    U = generate("impulse", n_steps=200, Ts=0.01, width=3, delay=0.05)
    np.testing.assert_array_equal(np.flatnonzero(U[:, 0]), [5, 6, 7])
    assert U[:, 1].sum() * 0.01 == pytest.approx(2.0 * 3 * 0.01)  # area amplitude · width · Ts
    S = generate("impulse", n_steps=200, mode="sequential")
    np.testing.assert_array_equal(np.flatnonzero(S[:, 0]), [0])
    np.testing.assert_array_equal(np.flatnonzero(S[:, 1]), [100])


@pytest.mark.parametrize("name", ["step", "impulse"])
def test_transient_seeds_only_draw_signs(name):
    plain = [generate(name, n_inputs=2, seed=s) for s in range(4)]
    assert all(np.array_equal(plain[0], p) for p in plain)
    signed = [generate(name, n_inputs=2, seed=s, random_sign=True) for s in range(8)]
    assert all(np.array_equal(np.abs(s), plain[0]) for s in signed)
    assert len({tuple(np.sign(s.sum(axis=0))) for s in signed}) > 1
