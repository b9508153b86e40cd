"""Discrete closed-loop simulation of a controller on a full-order model.

At step k: y_k = C x_k + v_k (seeded measurement noise v), u_k = π(y_k, y_ref,k[, x_k]),
u_k clipped to the actuator limits (a policy with an optional ``applied(u)`` hears of a clip it did
not make itself, so its estimator predicts with the input the plant got), x_{k+1} = Φ(x_k, [u_k; w_k]) by the stepper (exact ZOH
or an implicit scheme, :mod:`aurora_flow.algorithms.simulation`). The additive disturbance
channel E ẋ = A x + B u + G w is the stepper's trailing q input columns: build it on
[B, G] and pass w (K×q) as ``disturbance``; without one the stepper's inputs are u alone. D = 0 is
assumed for the measured output (no algebraic loop). A state whose norm exceeds
``divergence_limit`` (or is not finite) stops the run and marks it unstable, and so does a
policy that raises :class:`~aurora_flow.contracts.Diverged` (its internal model or estimate
blew up: the loop it closes is unstable, whether or not the plant has left the limit yet).
Cost: one stepper step plus the policy per sample.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from aurora_flow.algorithms.simulation import LinearStepper
from aurora_flow.contracts import DIVERGENCE_LIMIT, Diverged

Observer = Callable[[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]


@dataclass(frozen=True)
class ClosedLoopResult:
    """t (K,), Y true outputs (K, p), Y_ref (K, p), U applied inputs (K, m); ``stable`` False if diverged."""

    t: np.ndarray
    Y: np.ndarray
    Y_ref: np.ndarray
    U: np.ndarray
    stable: bool
    steps: int


def run_closed_loop(
    stepper: LinearStepper,
    C,
    policy,
    Y_ref: np.ndarray,
    *,
    x0: np.ndarray | None = None,
    u_min: np.ndarray | None = None,
    u_max: np.ndarray | None = None,
    noise: np.ndarray | None = None,
    disturbance: np.ndarray | None = None,
    oracle_state: bool = False,
    divergence_limit: float = DIVERGENCE_LIMIT,
    on_step: Observer | None = None,
) -> ClosedLoopResult:
    """Simulate K = len(Y_ref) steps; see the module docstring for the loop."""
    K, p = Y_ref.shape
    q = 0 if disturbance is None else disturbance.shape[1]
    if disturbance is not None and disturbance.shape[0] < K:
        raise ValueError(f"disturbance has {disturbance.shape[0]} samples, need {K}")
    x = np.zeros(stepper.n) if x0 is None else np.asarray(x0, dtype=float).copy()
    Y = np.full((K, p), np.nan)
    U = np.full((K, stepper.m - q), np.nan)
    stepper.reset()
    y0 = np.asarray(C @ x).ravel()
    policy.reset(y0, x if oracle_state else None)
    clipped = u_min is not None or u_max is not None
    if clipped:  # ufuncs on preset bounds: np.clip's dispatch costs more than the 2-vector it clips
        m = stepper.m - q
        lo = np.full(m, -np.inf) if u_min is None else np.asarray(u_min, dtype=float)
        hi = np.full(m, np.inf) if u_max is None else np.asarray(u_max, dtype=float)
    applied = getattr(policy, "applied", None)
    limit_sq = float(divergence_limit) ** 2
    stable = True
    k = 0
    for k in range(K):
        y_true = np.asarray(C @ x).ravel()
        y_meas = y_true if noise is None else y_true + noise[k]
        try:
            u = np.asarray(policy.step(y_meas, Y_ref[k], x if oracle_state else None, t=k * stepper.Ts), dtype=float)
        except Diverged:
            stable = False
            break
        if clipped:
            u_policy, u = u, np.minimum(np.maximum(u, lo), hi)
            if applied is not None and (u != u_policy).any():
                applied(u)
        Y[k], U[k] = y_true, u
        if on_step is not None:
            on_step(k, x, y_meas, u, Y_ref[k])
        x = stepper.step(x, u if disturbance is None else np.concatenate([u, disturbance[k]]))
        if not float(x @ x) <= limit_sq:  # also a NaN or infinite state
            stable = False
            break
    return ClosedLoopResult(np.arange(K) * stepper.Ts, Y, Y_ref, U, stable, k + 1)
