"""Tests of aurora_flow.algorithms.dwell_sdp: certificates checked independently in numpy."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import scipy.linalg as sla

from aurora_flow.algorithms.dwell_sdp import TightDwell, tight_dwell, verify_certificate
from aurora_flow.algorithms.lqr import lyapunov_matrix

TOL = 1e-9
GENEROUS = 30.0  # seconds: these small problems converge in well under 1 s; no timing flakiness


def _rho(A: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def _rotations(radii, angles) -> np.ndarray:
    return sla.block_diag(*[a * np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
                            for a, t in zip(radii, angles, strict=True)])


def _random_stable(rng: np.random.Generator, r: int, rho: float, cond: float) -> np.ndarray:
    """T D T⁻¹ with D real-modal (rotation blocks, a real pole if r is odd) of radius ≤ rho and
    κ(T) = cond: stable and non-normal."""
    k = r // 2
    D = _rotations(rng.uniform(0.5, rho, k), rng.uniform(0.1, 2.5, k))
    if r % 2:
        D = sla.block_diag(D, [[rng.uniform(-rho, rho)]])
    D[0:2, 0:2] *= rho / max(np.abs(np.linalg.eigvals(D[0:2, 0:2])))  # radius exactly rho
    U, _ = np.linalg.qr(rng.standard_normal((r, r)))
    V, _ = np.linalg.qr(rng.standard_normal((r, r)))
    T = U @ np.diag(np.logspace(0, np.log10(cond), r)) @ V.T
    return T @ D @ np.linalg.inv(T)


def _independent_check(A0, A1, res: TightDwell) -> None:
    """The certificate's inequalities, recomputed here without the module's helpers."""
    r0, r1 = A0.shape[0], A1.shape[0]
    E = np.eye(r1, r0)
    lam2 = res.lambda_bar**2
    for A, P in ((A0, res.P_prev), (A1, res.P_new)):
        assert np.allclose(P, P.T)
        assert np.linalg.eigvalsh(P)[0] > 0
        assert np.linalg.eigvalsh(lam2 * P - A.T @ P @ A)[0] >= -TOL * np.linalg.norm(P, 2)
    M = res.mu * res.P_prev - E.T @ res.P_new @ E
    assert np.linalg.eigvalsh(M)[0] >= -TOL * np.linalg.norm(res.mu * res.P_prev, 2)
    M = res.mu * res.P_new - E @ res.P_prev @ E.T
    assert np.linalg.eigvalsh(M)[0] >= -TOL * np.linalg.norm(res.mu * res.P_new, 2)
    assert res.lambda_bar < 1.0
    assert res.lambda_bar >= max(_rho(A0), _rho(A1)) - 1e-12
    assert res.mu >= 1.0
    assert res.tau_d == pytest.approx(math.log(res.mu) / math.log(1 / res.lambda_bar) if res.mu > 1 else 0.0)
    assert res.steps == math.floor(res.tau_d) + 1
    assert res.residual_rate >= -TOL and res.residual_mu >= -TOL


def test_common_quadratic_lyapunov_function_gives_mu_one():
    # ‖A_i‖₂ < 1 for both, so P = I is common; both are non-normal (large off-diagonal parts)
    A1 = np.array([[0.5, 0.6, 0.0, 0.1], [0.0, -0.4, 0.5, 0.0], [0.0, 0.0, 0.3, 0.6], [0.0, 0.0, 0.0, 0.2]])
    A1 *= 0.95 / np.linalg.norm(A1, 2)
    Q, _ = np.linalg.qr(np.random.default_rng(3).standard_normal((4, 4)))
    A2 = Q @ A1.T @ Q.T  # orthogonal similarity of the transpose: ‖A2‖₂ = ‖A1‖₂
    assert np.linalg.norm(A1 @ A1.T - A1.T @ A1) > 0.1  # non-normal
    res = tight_dwell(A1, A2, time_limit=GENEROUS)
    assert res.common_lyapunov and res.method == "common_lyapunov"
    assert res.mu == 1.0 and res.tau_d == 0.0 and res.steps == 1
    assert res.baseline_tau_d > 0  # today's certificate would make the loop wait
    _independent_check(A1, A2, res)
    # one matrix for both loops, up to the relative scale
    assert np.allclose(res.P_prev / np.linalg.norm(res.P_prev), res.P_new / np.linalg.norm(res.P_new), atol=1e-6)


@pytest.mark.parametrize("seed, r", [(0, 4), (1, 5), (2, 7), (3, 10)])
def test_random_non_normal_pairs_improve_on_todays_certificate(seed, r):
    rng = np.random.default_rng(seed)
    A0 = _random_stable(rng, r, 0.95, 30.0)
    A1 = _random_stable(rng, r, 0.97, 30.0)
    res = tight_dwell(A0, A1, time_limit=GENEROUS)
    assert res.method in ("sdp", "common_lyapunov")
    _independent_check(A0, A1, res)
    assert res.mu <= res.baseline_mu
    assert res.tau_d <= res.baseline_tau_d
    assert res.steps <= res.baseline_steps
    # at the SDP's own λ̄, the Lyapunov construction of today (scaled to rate λ̄, so that it is a
    # certificate there, with the best relative scale of the pair) gives a larger μ
    lam = res.lambda_bar
    P0 = sla.solve_discrete_lyapunov((A0 / lam).T, np.eye(r))
    P1 = sla.solve_discrete_lyapunov((A1 / lam).T, np.eye(r))
    mu_lyap = math.sqrt(sla.eigh(P1, P0, eigvals_only=True)[-1] * sla.eigh(P0, P1, eigvals_only=True)[-1])
    assert res.mu <= mu_lyap * (1 + 1e-9)
    # today's numbers are those of the supervisor's Theorem-1 rule
    from aurora_flow.supervision.switching import switch_dwell

    d = switch_dwell(A0, A1)
    assert res.baseline_mu == pytest.approx(d.mu) and res.baseline_steps == d.steps
    assert res.baseline_lambda_bar == pytest.approx(d.lambda_bar)


@pytest.mark.parametrize("r0, r1", [(4, 6), (6, 4)])
def test_different_orders_use_the_embedding(r0, r1):
    rng = np.random.default_rng(10 * r0 + r1)
    small, big = min(r0, r1), max(r0, r1)
    A_big = _random_stable(rng, big, 0.96, 10.0)
    A_small = A_big[:small, :small] + 0.05 * rng.standard_normal((small, small))
    A_small *= min(1.0, 0.94 / _rho(A_small))
    A0, A1 = (A_small, A_big) if r0 < r1 else (A_big, A_small)
    res = tight_dwell(A0, A1, time_limit=GENEROUS)
    assert res.method in ("sdp", "common_lyapunov")
    assert res.P_prev.shape == (r0, r0) and res.P_new.shape == (r1, r1)
    _independent_check(A0, A1, res)
    assert res.tau_d <= res.baseline_tau_d
    rr, rm = verify_certificate(A0, A1, res.P_prev, res.P_new, res.lambda_bar, res.mu)
    assert rr == pytest.approx(res.residual_rate) and rm == pytest.approx(res.residual_mu)


def test_strongly_non_normal_lightly_damped_pair():
    # rotations of radius ≈ 0.999 under a similarity of condition number 10³ (a structural ROM loop)
    rng = np.random.default_rng(7)
    r = 6
    radii, angles = np.array([0.999, 0.9985, 0.998]), rng.uniform(0.05, 0.8, 3)
    U, _ = np.linalg.qr(rng.standard_normal((r, r)))
    V, _ = np.linalg.qr(rng.standard_normal((r, r)))
    T = U @ np.diag(np.logspace(0, 3, r)) @ V.T
    A0 = T @ _rotations(radii, angles) @ np.linalg.inv(T)
    T1 = T @ (np.eye(r) + 0.03 * rng.standard_normal((r, r)))
    A1 = T1 @ _rotations(1 - (1 - radii) * 1.3, angles * 1.02) @ np.linalg.inv(T1)
    res = tight_dwell(A0, A1, time_limit=GENEROUS)
    assert 0.998 < res.baseline_lambda_bar < 0.9995
    assert res.baseline_mu >= 1e4  # today's μ is dominated by the conditioning of P
    assert res.method == "sdp"
    _independent_check(A0, A1, res)
    assert res.mu <= 1e-3 * res.baseline_mu
    assert res.steps <= res.baseline_steps / 10


def test_tiny_time_limit_returns_todays_certificate():
    rng = np.random.default_rng(5)
    A0, A1 = _random_stable(rng, 5, 0.9, 10.0), _random_stable(rng, 5, 0.92, 10.0)
    res = tight_dwell(A0, A1, time_limit=1e-9)
    assert res.method == "lyapunov_fallback" and not res.common_lyapunov
    assert "time" in res.reason
    assert res.sdp_solves == 0
    assert np.allclose(res.P_prev, lyapunov_matrix(A0)) and np.allclose(res.P_new, lyapunov_matrix(A1))
    assert (res.mu, res.lambda_bar, res.tau_d, res.steps) == (
        res.baseline_mu, res.baseline_lambda_bar, res.baseline_tau_d, res.baseline_steps)
    assert res.lambda_bar == pytest.approx(max(_rho(A0), _rho(A1)))


def test_lambda_bar_below_spectral_radius_is_infeasible():
    rng = np.random.default_rng(6)
    A0, A1 = _random_stable(rng, 4, 0.9, 10.0), _random_stable(rng, 4, 0.95, 10.0)
    res = tight_dwell(A0, A1, lambda_bar=0.94)
    assert res.method == "lyapunov_fallback"
    assert "spectral radius" in res.reason
    assert res.steps == res.baseline_steps
    # no matrix can certify that rate: ‖A1‖_P ≥ ρ(A1) = 0.95 for every P ≻ 0
    assert res.residual_rate < 0  # today's P does not certify λ̄ = ρ for a non-normal loop either


def test_fixed_lambda_bar_is_respected():
    rng = np.random.default_rng(8)
    A0, A1 = _random_stable(rng, 6, 0.9, 20.0), _random_stable(rng, 6, 0.93, 20.0)
    lam = 0.95
    res = tight_dwell(A0, A1, lambda_bar=lam, time_limit=GENEROUS)
    assert res.method in ("sdp", "common_lyapunov")
    assert res.lambda_bar <= lam * (1 + 1e-9)
    _independent_check(A0, A1, res)


def test_input_validation():
    A = np.diag([0.5, 1.01])
    with pytest.raises(ValueError, match="Schur stable"):
        tight_dwell(A, np.eye(2) * 0.5)
    with pytest.raises(ValueError, match="lambda_bar"):
        tight_dwell(np.eye(2) * 0.5, np.eye(2) * 0.4, lambda_bar=1.0)


def test_to_dict_is_json_ready_without_matrices():
    rng = np.random.default_rng(9)
    A0, A1 = _random_stable(rng, 4, 0.9, 10.0), _random_stable(rng, 4, 0.9, 10.0)
    res = tight_dwell(A0, A1, time_limit=GENEROUS)
    d = res.to_dict()
    assert "P_prev" not in d and "P_new" not in d
    back = json.loads(json.dumps(d, allow_nan=False))
    assert back["method"] == res.method and back["steps"] == res.steps
    assert isinstance(back["common_lyapunov"], bool)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.mu = 2.0  # type: ignore[misc]
