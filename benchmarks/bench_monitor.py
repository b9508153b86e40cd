"""Amortized cost per step of ``WindowMonitor.update`` (W = 50, 80 % overlap, N = 2000).

Usage: ``python benchmarks/bench_monitor.py [--steps 2000] [--N 2000] [--seed 0]``. Prints one
JSON object: for r = 10, 20, 40 (m = p = 3) the mean wall time per step over ``steps`` steps
(window boundaries included, so the every-10-steps work is amortized), the median per-step
time of non-boundary steps and the mean time of a boundary step, each without snapshots
(O(r²) part: ē, ρ̄ open-loop predictions, s̄, ρ̂ fit) and with full-state snapshots
(adds the ring buffer, Gram row O(N W), projection O(N r), and at boundaries rank/angle
O(W³ + W r²)). The fitted exponent p of the amortized time ∝ r^p is given for both.
BLAS runs single-threaded (set before numpy is imported, unless already set).
"""

from __future__ import annotations

import argparse
import json
import os
import time

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np

from aurora_flow.supervision import WindowMonitor

M = P = 3


def run(r: int, N: int, steps: int, snapshots: bool, rng: np.random.Generator) -> dict[str, float]:
    A = 0.95 * np.linalg.qr(rng.standard_normal((r, r)))[0]
    B, C = rng.standard_normal((r, M)), rng.standard_normal((P, r))
    Phi = np.linalg.qr(rng.standard_normal((N, r)))[0]
    mon = WindowMonitor(A, B, C, Phi if snapshots else None, u_max=np.ones(M))
    X = rng.standard_normal((steps, N)) if snapshots else None
    Y, U, R = rng.standard_normal((steps, P)), rng.uniform(-1, 1, (steps, M)), rng.standard_normal((steps, r))
    yref = np.ones(P)
    t = np.empty(steps)
    boundary = np.zeros(steps, dtype=bool)
    for k in range(steps):
        x = X[k] if snapshots else None
        t0 = time.perf_counter()
        out = mon.update(k, x, Y[k], U[k], yref, R[k])
        t[k] = time.perf_counter() - t0
        boundary[k] = out is not None
    t, boundary = t[100:], boundary[100:]  # warm-up
    return {
        "amortized_us": float(t.mean() * 1e6),
        "median_plain_step_us": float(np.median(t[~boundary]) * 1e6),
        "mean_boundary_step_us": float(t[boundary].mean() * 1e6),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--N", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    orders = [10, 20, 40]
    res: dict[str, object] = {"N": args.N, "window": 50, "overlap": 0.8, "steps": args.steps,
                              "target_us_r20": 50.0}
    for label, snap in (("without_snapshots", False), ("with_snapshots", True)):
        rows = {str(r): run(r, args.N, args.steps, snap, rng) for r in orders}
        amort = [rows[str(r)]["amortized_us"] for r in orders]
        p = float(np.polyfit(np.log(orders), np.log(amort), 1)[0])
        res[label] = {"per_order": rows, "exponent_amortized_vs_r": p}
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
