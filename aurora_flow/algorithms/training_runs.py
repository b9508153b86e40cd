"""Extra training experiments for data-driven reduction: the training input, sign-flipped.

A POD basis or a regression identified from one experiment sees only the directions that
experiment excited; a validation experiment with another realization of the same excitation
excites other combinations, and a model fitted to one run extrapolates into them. Rule:
run the full-order model again, from the training run's initial state, under
Uⁱ = U · diag(sᵢ) P_i — every channel of the training input multiplied by a seeded random sign
sᵢⱼ ∈ {−1, +1} and, with ``permute``, the channels shuffled by a seeded permutation P_i
(only meaningful when the channels share one amplitude). The copies keep the training input's
spectrum, amplitude and fade-in; the draws exclude the identity, and they never use the
validation inputs. Cost: ``count`` full-order simulations.

A stabilized experiment (:class:`~aurora_flow.contracts.ExperimentFeedback`) is replayed as it
was run: its reference R is what gets flipped (each joint's reference mirrored), and every run
closes the same loop u_k = sat(w_k − K (x_k − x̄)), w the reference's feedforward
(:func:`closed_loop_run`), so the copies stay as bounded as the original; the applied inputs
are returned with the states.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from aurora_flow.contracts import ExperimentFeedback


def flipped_inputs(U: np.ndarray, count: int, seed: int = 0, permute: bool = False) -> list[np.ndarray]:
    """``count`` distinct copies of U (K × m) with random channel signs (and permutations), none
    equal to U itself while other draws remain. Cost O(count · K m)."""
    U = np.asarray(U, dtype=float)
    m = U.shape[1]
    rng = np.random.default_rng(seed)
    seen = {(tuple(np.ones(m)), tuple(range(m)))}
    variety = 2**m * (int(np.prod(np.arange(1, m + 1))) if permute else 1)
    out = []
    while len(out) < count:
        signs = rng.choice([-1.0, 1.0], size=m)
        perm = rng.permutation(m) if permute else np.arange(m)
        key = (tuple(signs), tuple(int(p) for p in perm))
        if key in seen and len(seen) < variety:
            continue
        seen.add(key)
        out.append(U[:, perm] * signs[None, :])
    return out


Step = Callable[[np.ndarray, np.ndarray], np.ndarray]


def simulate_runs(step: Step, x0: np.ndarray, inputs: list[np.ndarray],
                  feedback: ExperimentFeedback | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """(U, X) per sequence: X (N × (K+1)) of x_{k+1} = step(x_k, u_k) from x0, with U the
    sequence itself, or, under ``feedback``, the applied inputs of the loop tracking it as a reference."""
    runs = []
    for sequence in inputs:
        if feedback is not None:
            X, U = closed_loop_run(step, x0, sequence, feedback)
        else:
            U, X = sequence, np.empty((x0.size, sequence.shape[0] + 1))
            X[:, 0] = x0
            for k, u in enumerate(U):
                X[:, k + 1] = step(X[:, k], u)
        runs.append((U, X))
    return runs


def closed_loop_run(step: Step, x0: np.ndarray, R: np.ndarray,
                    feedback: ExperimentFeedback) -> tuple[np.ndarray, np.ndarray]:
    """X (N × (K+1)) and the applied U (K×m) of x_{k+1} = step(x_k, sat(w_k − K (x_k − x̄))),
    W the feedforward of the reference R."""
    W = feedback.feedforward(R)
    X = np.empty((x0.size, W.shape[0] + 1))
    U = np.empty_like(W, dtype=float)
    X[:, 0] = x0
    for k, w in enumerate(W):
        U[k] = feedback.input(w, X[:, k])
        X[:, k + 1] = step(X[:, k], U[k])
    return X, U
