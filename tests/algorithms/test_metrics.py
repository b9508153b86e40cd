"""Tests of aurora_flow.algorithms.metrics: analytic J_track cases and eigenvalue helpers."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sps

from aurora_flow.algorithms.metrics import (
    continuous_eigenvalues,
    dominant_time_constant,
    j_track,
    median_and_p95,
    spectral_radius,
)


def test_constant_offset_gives_known_percentage():
    t = np.linspace(0, 10, 101)
    ref = np.full((101, 1), 2.0)
    assert j_track(t, ref + 0.2, ref, t_trans=0.0) == pytest.approx(10.0, rel=1e-12)
    # two outputs, offset on one: 100 · sqrt(0.1² / (1² + 1²))
    ref2 = np.ones((101, 2))
    y2 = ref2 + np.array([0.1, 0.0])
    assert j_track(t, y2, ref2, t_trans=0.0) == pytest.approx(100 * 0.1 / np.sqrt(2))


def test_sinusoid_scaled_reference():
    t = np.linspace(0, 2 * np.pi, 4001)
    ref = np.sin(t)
    assert j_track(t, 1.1 * ref, ref, t_trans=0.0) == pytest.approx(10.0, rel=1e-9)


def test_t_trans_excludes_transient():
    t = np.linspace(0, 10, 1001)
    ref = np.ones(1001)
    y = ref + 5.0 * (t < 2.0)  # large error only during the transient
    assert j_track(t, y, ref, t_trans=2.0) == pytest.approx(0.0, abs=1e-12)
    assert j_track(t, y, ref, t_trans=0.0) > 50.0


def test_window_start_between_samples_is_interpolated():
    t = np.linspace(0, 1, 11)  # step 0.1
    ref = np.ones(11)
    y = 1.0 + t  # error e(t) = t, linear: interpolation is exact
    t_trans = 0.55
    fine_t = np.concatenate([[t_trans], t[t > t_trans]])
    expected = j_track(fine_t, 1.0 + fine_t, np.ones_like(fine_t), t_trans=t_trans)
    assert j_track(t, y, ref, t_trans=t_trans) == pytest.approx(expected, rel=1e-12)
    # and differs from simply dropping the samples before t_trans
    assert j_track(t[6:], y[6:], ref[6:], t_trans=t_trans) != pytest.approx(expected, rel=1e-3)


def test_output_weights():
    t = np.linspace(0, 1, 11)
    ref = np.ones((11, 2))
    y = ref + np.array([0.1, 0.3])
    w = np.array([1.0, 0.0])  # ignore the second output entirely
    assert j_track(t, y, ref, t_trans=0.0, W_y=w) == pytest.approx(10.0)
    assert j_track(t, y, ref, t_trans=0.0, W_y=np.diag(w)) == pytest.approx(10.0)


def test_zero_reference_raises():
    t = np.linspace(0, 1, 11)
    with pytest.raises(ValueError, match="zero energy"):
        j_track(t, np.ones(11), np.zeros(11), t_trans=0.0)
    with pytest.raises(ValueError):
        j_track(t, np.ones(11), np.ones(11), t_trans=2.0)  # empty window
    with pytest.raises(ValueError):
        j_track(t, np.ones((11, 2)), np.ones((11, 3)), t_trans=0.0)


def test_dominant_time_constant():
    lam = np.array([-1.0, -0.2 + 3j, -0.2 - 3j, -5.0])
    assert dominant_time_constant(lam) == pytest.approx(5.0)
    assert dominant_time_constant(lam, relevant=[True, False, False, True]) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="not strictly stable"):
        dominant_time_constant(np.array([-1.0, 0.0]))
    with pytest.raises(ValueError):
        dominant_time_constant(lam, relevant=[False] * 4)


def test_continuous_eigenvalues_invert_zoh_map():
    s = np.array([-0.5 + 2j, -3.0])
    Ts = 0.1
    np.testing.assert_allclose(continuous_eigenvalues(np.exp(s * Ts), Ts), s, rtol=1e-12)


def test_spectral_radius_dense_and_sparse():
    rng = np.random.default_rng(30)
    A = rng.standard_normal((40, 40))
    ref = max(abs(np.linalg.eigvals(A)))
    assert spectral_radius(A) == pytest.approx(ref, rel=1e-12)
    D = sps.diags(np.linspace(-0.5, 0.97, 200), format="csr")
    assert spectral_radius(D) == pytest.approx(0.97, rel=1e-8)
    assert spectral_radius(np.array([[0.0, 1.0], [-1.0, 0.0]])) == pytest.approx(1.0)


def test_closed_loop_time_constant_of_a_sampled_loop():
    from aurora_flow.algorithms.metrics import closed_loop_time_constant

    Ts = 0.1
    Acl = np.diag([np.exp(-Ts / 5.0), np.exp(-Ts / 0.5), 0.0])  # τ = 5 s, 0.5 s, and a deadbeat mode
    assert closed_loop_time_constant(Acl, Ts) == pytest.approx(5.0, rel=1e-12)


def test_median_and_nearest_rank_p95():
    """1 … 21 in any order: median 11, p95 the sorted sample at ⌊0.95·20⌋ = 19, i.e. 20; an even
    sample's median is the mean of the middle two; an empty one is refused."""
    assert median_and_p95(list(range(21, 0, -1))) == (11.0, 20.0)
    assert median_and_p95([4.0, 1.0, 3.0, 2.0]) == (2.5, 3.0)
    with pytest.raises(ValueError, match="empty"):
        median_and_p95([])



def test_solve_stats_reports_milliseconds_and_fallbacks():
    from aurora_flow.algorithms.metrics import solve_stats

    assert solve_stats([], 0) == {}
    stats = solve_stats([0.001, 0.003, 0.002], 1)
    assert stats == {"solves": 3, "solve_ms_median": pytest.approx(2.0), "solve_ms_p95": pytest.approx(2.0),
                     "fallbacks": 1}
