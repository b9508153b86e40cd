"""Tight dwell certificates by SDP (:func:`aurora_flow.algorithms.dwell_sdp.tight_dwell`) vs today's.

Usage: ``python benchmarks/bench_dwell_sdp.py [--sizes 6 10 20 30] [--pairs 3] [--time-limit 1.0]
[--converged-limit 30]``. Prints one JSON object: per order r, seeded pairs that mimic discretized
lightly damped structural loops (2×2 rotation blocks of radius 0.99–0.9999 under a random similarity
of condition number 10³; the second loop perturbs radii, frequencies and eigenvectors by a few per
cent), and for each pair today's μ/λ̄/τ_d against the SDP certificate at the default time limit and
with a generous one ("converged"), the SDP seconds per switch (median, max), the number of SDP
solves and the load average (other jobs on the 2 cores inflate the seconds). For the orders in
``--profile-sizes``, τ_d(θ) of the first pair at fixed λ̄ = ρ + θ(1 − ρ) checks that the λ̄-search's
local moves find the minimum. BLAS runs single-threaded (set before numpy is imported, unless set).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np
import scipy.linalg as sla

from aurora_flow.algorithms.dwell_sdp import tight_dwell


def _rotations(radii: np.ndarray, angles: np.ndarray) -> np.ndarray:
    return sla.block_diag(*[a * np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
                            for a, t in zip(radii, angles, strict=True)])


def structural_pair(r: int, seed: int, *, cond: float = 1e3, perturbation: float = 0.03
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(A_prev, A_new), r even: rotations of radius U(0.99, 0.9999) in the basis T (κ(T) = cond);
    A_new moves each damping 1 − radius by a factor in [0.5, 2], each angle and the basis by
    ``perturbation`` (relative)."""
    rng = np.random.default_rng(seed)
    k = r // 2
    radii = rng.uniform(0.99, 0.9999, k)
    angles = rng.uniform(0.01, 1.0, k)
    U, _ = np.linalg.qr(rng.standard_normal((r, r)))
    V, _ = np.linalg.qr(rng.standard_normal((r, r)))
    T = U @ np.diag(np.logspace(0.0, np.log10(cond), r)) @ V.T
    A_prev = T @ _rotations(radii, angles) @ np.linalg.inv(T)
    radii1 = 1.0 - (1.0 - radii) * rng.uniform(0.5, 2.0, k)
    angles1 = angles * (1.0 + perturbation * rng.standard_normal(k))
    T1 = T @ (np.eye(r) + perturbation * rng.standard_normal((r, r)) / np.sqrt(r))
    A_new = T1 @ _rotations(radii1, angles1) @ np.linalg.inv(T1)
    return A_prev, A_new


def _row(res) -> dict:
    d = res.to_dict()
    keep = ("method", "mu", "lambda_bar", "tau_d", "steps", "solve_seconds", "sdp_solves",
            "residual_rate", "residual_mu", "reason")
    return {k: d[k] for k in keep}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[6, 10, 20, 30])
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--time-limit", type=float, default=1.0)
    ap.add_argument("--converged-limit", type=float, default=30.0,
                    help="time limit of the 'converged' run (0 to skip it)")
    ap.add_argument("--profile-sizes", type=int, nargs="*", default=[6, 10],
                    help="orders whose first pair also gets τ_d(θ) on a grid of fixed λ̄ = ρ + θ(1 − ρ)")
    args = ap.parse_args()

    import cvxpy  # noqa: F401  one-time import, not part of any switch's time

    out: dict = {"time_limit": args.time_limit, "converged_limit": args.converged_limit,
                 "cond_similarity": 1e3, "load_average_start": os.getloadavg(), "sizes": {}}
    for r in args.sizes:
        pairs, secs = [], []
        for seed in range(args.pairs):
            A_prev, A_new = structural_pair(r, seed)
            rho = max(float(np.max(np.abs(np.linalg.eigvals(A)))) for A in (A_prev, A_new))
            t = time.perf_counter()
            res = tight_dwell(A_prev, A_new, time_limit=args.time_limit)
            secs.append(time.perf_counter() - t)
            row = {"seed": seed, "rho": rho,
                   "today": {"mu": res.baseline_mu, "lambda_bar": res.baseline_lambda_bar,
                             "tau_d": res.baseline_tau_d, "steps": res.baseline_steps},
                   "sdp": _row(res)}
            if args.converged_limit > 0:
                row["sdp_converged"] = _row(tight_dwell(A_prev, A_new, time_limit=args.converged_limit))
            pairs.append(row)
        out["sizes"][str(r)] = {
            "seconds_per_switch": {"median": statistics.median(secs), "max": max(secs)},
            "pairs": pairs,
        }
        if r in args.profile_sizes:  # unimodality check of τ_d(θ) at converged μ*(λ̄)
            A_prev, A_new = structural_pair(r, 0)
            rho = pairs[0]["rho"]
            prof = []
            for th in (0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.4, 0.7):
                res = tight_dwell(A_prev, A_new, time_limit=args.converged_limit or 30.0,
                                  lambda_bar=rho + th * (1.0 - rho), rtol=1e-3)
                prof.append({"theta": th, "tau_d": res.tau_d, "method": res.method})
            out["sizes"][str(r)]["theta_profile_seed0"] = prof
    out["load_average_end"] = os.getloadavg()  # other jobs on the 2 cores inflate the seconds
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
