"""NMPC solve time per control step on the quadrotor, in the shipped pipeline's closed loops.

Usage: ``python benchmarks/bench_nmpc_quadrotor.py [--pipeline pipelines/quadrotor.yaml]
[--horizons 20]``. Each horizon runs the pipeline's 8 scenarios on the full model (N = 288,
SDIRK2) with its ``nonlinear_mpc`` — RTI on the EDMDc predictor, one solve per 5 ms sample —
serially and with single-threaded BLAS, so that the times are those of one core. A fresh
cache is shared by the horizons (data and ROM once); evaluations are never read back from an
earlier run, whose times were measured under whatever else ran then.

Prints one JSON document: per horizon and scenario the solve-time median / p95 (ms), solves,
fallbacks, J_track, whether any input left its bounds; per horizon the worst median and p95 over
the scenarios against the targets (median ≤ 10 ms, p95 ≤ 25 ms).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from aurora_flow import api  # noqa: E402

TARGET_MEDIAN_MS, TARGET_P95_MS = 10.0, 25.0
ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pipeline", default=str(ROOT / "pipelines" / "quadrotor.yaml"))
    ap.add_argument("--horizons", default="20")
    args = ap.parse_args()

    spec = api.validate(args.pipeline).spec
    if spec.control.plugin != "nonlinear_mpc":
        raise SystemExit(f"{args.pipeline}: control.plugin is {spec.control.plugin!r}, not nonlinear_mpc")
    records = []
    cache = tempfile.TemporaryDirectory(prefix="bench-nmpc-quadrotor-")
    for horizon in (int(h) for h in args.horizons.split(",")):
        control = spec.control.model_copy(update={"params": {**spec.control.params, "horizon": horizon}})
        evaluation = spec.evaluation.model_copy(update={"plot": False})
        outcome = api.run(spec.model_copy(update={"control": control, "evaluation": evaluation}),
                          cache_dir=cache.name, executor="serial")
        failed = [n.error.splitlines()[0] for n in outcome.nodes.values() if n.error]
        scenarios = []
        for sc in outcome.result["evaluation"]["scenarios"]:
            stats = sc.get("controller_stats") or {}
            scenarios.append({"name": sc["name"], "j_track": sc["j_track"], "stable": sc["stable"],
                              "input_constraint_violation": sc["input_constraint_violation"],
                              **{k: stats.get(k) for k in ("solves", "solve_ms_median", "solve_ms_p95",
                                                           "iterations_mean", "fallbacks")}})
        medians = [s["solve_ms_median"] for s in scenarios if s["solve_ms_median"] is not None]
        p95s = [s["solve_ms_p95"] for s in scenarios if s["solve_ms_p95"] is not None]
        worst_median, worst_p95 = (max(medians), max(p95s)) if medians else (None, None)
        records.append({"horizon": horizon, "failed": failed, "scenarios": scenarios,
                        "worst_median_ms": worst_median, "worst_p95_ms": worst_p95,
                        "meets_target": bool(medians) and not failed and worst_median <= TARGET_MEDIAN_MS
                        and worst_p95 <= TARGET_P95_MS,
                        "constraints_respected": not any(s["input_constraint_violation"] for s in scenarios)})
    print(json.dumps({"benchmark": "nmpc_quadrotor", "pipeline": spec.name, "machine": platform.machine(),
                      "cpus": os.cpu_count(), "target_median_ms": TARGET_MEDIAN_MS, "target_p95_ms": TARGET_P95_MS,
                      "records": records}, indent=2))
    cache.cleanup()


if __name__ == "__main__":
    main()
