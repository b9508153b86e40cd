"""Closed-loop simulation: disturbance channel, saturation, divergence detection."""

import numpy as np
import scipy.sparse as sp

from aurora_flow.algorithms.closed_loop import run_closed_loop
from aurora_flow.algorithms.simulation import make_stepper, simulate


class _ConstantPolicy:
    def __init__(self, u):
        self.u = np.asarray(u, dtype=float)

    def reset(self, y0, x0=None):
        pass

    def step(self, y, y_ref, x=None, *, t=0.0):
        return self.u


def _heat_rod(n=30):
    h = 1.0 / (n + 1)
    A = sp.diags([np.ones(n - 1), -2 * np.ones(n), np.ones(n - 1)], [-1, 0, 1]) / h**2 * 0.01
    B = np.zeros((n, 1)); B[n // 3, 0] = 1.0
    G = np.zeros((n, 1)); G[2 * n // 3, 0] = 1.0
    C = np.ones((1, n)) / n
    return sp.csc_matrix(A), B, G, C


def test_disturbance_enters_through_its_own_channel():
    A, B, G, C = _heat_rod()
    K = 200
    w = np.full((K, 1), 0.7)
    stepper = make_stepper(A, np.hstack([B, G]), 0.05)
    result = run_closed_loop(stepper, C, _ConstantPolicy([0.3]), np.zeros((K, 1)), disturbance=w)
    reference = simulate(make_stepper(A, np.hstack([B, G]), 0.05), np.zeros(A.shape[0]),
                         np.hstack([np.full((K, 1), 0.3), w]))
    assert result.U.shape == (K, 1)
    np.testing.assert_allclose(result.Y[:, 0], (reference[:K] @ C.T)[:, 0], rtol=1e-12, atol=1e-15)
    without = run_closed_loop(make_stepper(A, B, 0.05), C, _ConstantPolicy([0.3]), np.zeros((K, 1)))
    assert np.max(np.abs(result.Y - without.Y)) > 1e-3


def test_inputs_are_clipped_and_divergence_is_flagged():
    A, B, _, C = _heat_rod()
    clipped = run_closed_loop(make_stepper(A, B, 0.05), C, _ConstantPolicy([5.0]), np.zeros((20, 1)),
                              u_min=np.array([-1.0]), u_max=np.array([1.0]))
    assert np.all(np.abs(clipped.U) <= 1.0)
    unstable = make_stepper(sp.identity(3, format="csc") * 50.0, np.ones((3, 1)), 0.1)
    diverged = run_closed_loop(unstable, np.ones((1, 3)), _ConstantPolicy([1.0]), np.zeros((500, 1)))
    assert not diverged.stable and diverged.steps < 500


def test_a_policy_whose_estimate_diverges_ends_the_run_as_unstable():
    """The plant is still bounded, but the policy's internal model blew up: unstable, stopped."""
    from aurora_flow.contracts import Diverged

    class _BlowsUp(_ConstantPolicy):
        def step(self, y, y_ref, x=None, *, t=0.0):
            if t > 0.5:
                raise Diverged("estimate no longer finite")
            return self.u

    A, B, _, C = _heat_rod()
    result = run_closed_loop(make_stepper(A, B, 0.05), C, _BlowsUp([0.1]), np.zeros((100, 1)))
    assert not result.stable and result.steps == 12  # steps 0..10 ran, step 11 (t = 0.55 s) raised
    assert np.all(np.isfinite(result.Y[:11])) and np.all(np.isnan(result.Y[11:]))
