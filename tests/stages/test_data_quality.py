"""The Data stage's snapshot-conditioning check: κ = (σ₁/σ_r)² over the r modes holding 99.5 % of
the snapshot energy, on snapshot matrices whose singular values are known by construction."""

from __future__ import annotations

import numpy as np
import pytest

from aurora_flow.contracts import Trajectory
from aurora_flow.stages.data import quality_checks, snapshot_singular_values
from aurora_flow.testing import tiny_system


def _with_singular_values(sigma: np.ndarray, N: int, T: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    U = np.linalg.qr(rng.standard_normal((N, sigma.size)))[0]
    V = np.linalg.qr(rng.standard_normal((T, sigma.size)))[0]
    return (U * sigma) @ V.T


@pytest.mark.parametrize("shape", [(40, 300), (300, 40)])
def test_snapshot_singular_values_equal_the_svds_on_either_side_of_the_gram(shape):
    sigma = np.geomspace(10.0, 1e-3, 25)
    X = _with_singular_values(sigma, *shape)
    s = snapshot_singular_values(X)
    assert s.shape == (min(shape),) and np.all(np.diff(s) <= 0)
    np.testing.assert_allclose(s[:25], sigma, rtol=1e-9)
    np.testing.assert_allclose(s[:25], np.linalg.svd(X, compute_uv=False)[:25], rtol=1e-9)
    assert np.all(s[25:] < 1e-6)


def test_the_condition_check_reads_the_modes_that_hold_the_energy():
    """One strong mode and fifty equal weak ones holding 4–8 % of the energy: 99.5 % needs most of
    the weak ones, so κ = (σ₁/σ_weak)², and the check passes below condition_max = 1e3 only."""
    system = tiny_system()
    N, T = 80, 400
    zeros = np.zeros((T, system.p))
    quality = {"snr_db_min": 0.0, "condition_max": 1e3, "sampling_factor_min": 0.0}
    for weak, passes in ((0.04, True), (0.03, False)):  # κ = 625, 1111
        X = _with_singular_values(np.array([1.0, *np.full(50, weak)]), N, T)
        train = Trajectory(np.arange(T), np.zeros((T - 1, system.m)), X, zeros)
        check = next(c for c in quality_checks(train, zeros, zeros + 1.0, 0.01, system, quality)
                     if c.name == "snapshot_condition")
        assert check.value == pytest.approx(weak**-2, rel=1e-8)
        assert check.passed is passes
