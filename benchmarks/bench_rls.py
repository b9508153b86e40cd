"""Cost per RLS step: shared-covariance form vs the paper's literal Kronecker form.

Usage: ``python benchmarks/bench_rls.py [--updates 2000] [--seed 0]``. Prints one JSON object:
median seconds per ``RLSOperatorEstimator.update`` for r = 10 … 640 (m = 3), the
fitted exponent p of ``time ∝ (r + m)^p`` (least squares in log-log, over all sizes and over
the largest three, where Python call overhead matters least), and the median time of one
literal Kronecker-form step (:func:`kronecker_rls_step`, covariance (r(r+m))²) for r = 10, 20.
BLAS runs single-threaded (set before numpy is imported, unless already set in the environment).
"""

from __future__ import annotations

import argparse
import json
import os
import time

# single-threaded BLAS before numpy loads: the per-step cost is then flops and memory traffic,
# not thread start-up or contention with other processes on a 2-core machine
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np

from aurora_flow.algorithms.rls import RLSOperatorEstimator, kronecker_rls_step

M = 3


def _samples(r: int, count: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return rng.standard_normal((count, r)), rng.standard_normal((count, M)), rng.standard_normal((count, r))


def time_shared(r: int, updates: int, rng: np.random.Generator) -> float:
    """Median wall time of one shared-covariance update (after a warm-up of 50 steps)."""
    R, U, Rn = _samples(r, updates + 50, rng)
    est = RLSOperatorEstimator(np.zeros((r, r)), np.zeros((r, M)))
    times = np.empty(updates)
    for k in range(updates + 50):
        t0 = time.perf_counter()
        est.update(R[k], U[k], Rn[k])
        if k >= 50:
            times[k - 50] = time.perf_counter() - t0
    return float(np.median(times))


def time_kronecker(r: int, updates: int, rng: np.random.Generator) -> float:
    """Median wall time of one literal Kronecker-form step (paper Eq. (RLS) on vec([Ad Bd]))."""
    R, U, Rn = _samples(r, updates + 3, rng)
    dim = r * (r + M)
    theta, P = np.zeros(dim), 1e2 * np.eye(dim)
    times = np.empty(updates)
    for k in range(updates + 3):
        t0 = time.perf_counter()
        theta, P = kronecker_rls_step(theta, P, R[k], U[k], Rn[k], 0.99)
        if k >= 3:
            times[k - 3] = time.perf_counter() - t0
    return float(np.median(times))


def _slope(n: list[int], t: list[float]) -> float:
    return float(np.polyfit(np.log(n), np.log(t), 1)[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=2000, help="timed updates per size (shared form)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)

    sizes = [10, 20, 40, 80, 160, 320, 640]
    shared = {r: time_shared(r, args.updates, rng) for r in sizes}
    kron = {10: time_kronecker(10, 200, rng), 20: time_kronecker(20, 50, rng)}
    n = [r + M for r in sizes]
    t = [shared[r] for r in sizes]
    result = {
        "m": M,
        "updates_per_size": args.updates,
        "shared_covariance_median_s": {str(r): shared[r] for r in sizes},
        "kronecker_literal_median_s": {str(r): kron[r] for r in kron},
        "speedup_kronecker_over_shared": {str(r): kron[r] / shared[r] for r in kron},
        "fitted_exponent_time_vs_r_plus_m": {
            "all_sizes": _slope(n, t),
            "r_160_320_640": _slope(n[-3:], t[-3:]),
            "kronecker_r_10_20": _slope([10 + M, 20 + M], [kron[10], kron[20]]),
        },
        "note": (
            "shared form is O((r+m)^2) flops per step, but up to r ~ 100 the ~15 numpy calls per step "
            "(a few microseconds each) dominate, so the small-size exponent understates 2; the "
            "literal form is O((r(r+m))^3) ~ (r+m)^6 asymptotically"
        ),
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
