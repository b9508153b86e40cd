"""Cost of running generated plugins in a sandboxed worker instead of in this process.

One run, side by side on the same machine state:

- ``worker_start_s``: starting a bubblewrap worker and loading a module (interpreter, numpy,
  scipy, aurora_flow imports included), median over repeats;
- ``policy_step``: one ``step`` of the same LQR controller (heat2d N = 64, ROM r = 6) through
  the worker (a generated copy of the built-in ``lqr``) and in this process (the built-in):
  median and p95 microseconds per call, and their ratio;
- ``reduce``: one ``reduce`` of the same POD-Galerkin method through the worker and in process
  (the dataset crosses the boundary as arrays), and the ratio;
- ``judge_s``: a whole judge run of that ROM module.

Prints one JSON document. Usage: python benchmarks/bench_sandbox.py [--steps 2000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

_REPO = Path(__file__).resolve().parents[1]
LQR_MODULE = '''from typing import ClassVar
from aurora_flow.contracts import PluginParams
from aurora_flow.hookspecs import hookimpl
from aurora_flow_plugins.controllers.lqr import LQR, LQRParams


class GeneratedLQR(LQR):
    name: ClassVar[str] = "bench_lqr"
    Params: ClassVar[type[PluginParams]] = LQRParams


@hookimpl
def aurora_controllers():
    return [GeneratedLQR()]
'''
POD_MODULE = '''from typing import ClassVar
from aurora_flow.contracts import PluginParams
from aurora_flow.hookspecs import hookimpl
from aurora_flow_plugins.rom_methods.pod_galerkin import PODGalerkin


class GeneratedPOD(PODGalerkin):
    name: ClassVar[str] = "bench_pod"


@hookimpl
def aurora_rom_methods():
    return [GeneratedPOD()]
'''


def _times(fn, n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def _stats_us(samples: list[float]) -> dict[str, float]:
    s = sorted(samples)
    return {"median_us": round(1e6 * statistics.median(s), 2), "p95_us": round(1e6 * s[int(0.95 * (len(s) - 1))], 2)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    sys.path.insert(0, str(_REPO))

    from aurora_flow.generated import GeneratedModule, PluginWorker, sha256_of, stand_in
    from aurora_flow.judge import judge_module
    from aurora_flow.registry import default_registry
    from aurora_flow.sandbox import Limits
    from aurora_flow.testing import tiny_dataset, tiny_system

    limits = Limits(cpu_seconds=600, wall_seconds=120)
    registry = default_registry()
    system = tiny_system(n=64, m=2)
    data = tiny_dataset(system, n_steps=400)

    starts = []
    for _ in range(args.repeats):
        worker = PluginWorker(GeneratedModule("rom_method", "bench_pod", POD_MODULE, sha256_of(POD_MODULE), limits), limits)
        t0 = time.perf_counter()
        worker.start()
        starts.append(time.perf_counter() - t0)
        worker.close()

    pod_worker = PluginWorker(GeneratedModule("rom_method", "bench_pod", POD_MODULE, sha256_of(POD_MODULE), limits), limits)
    pod_sandboxed = stand_in(pod_worker)
    pod_builtin = registry.get("rom_method", "pod_galerkin")
    params = {"order": 6}
    rom = pod_builtin.reduce(system, data, pod_builtin.Params(**params), data.sample_time)
    reduce_worker = _times(lambda: pod_sandboxed.reduce(system, data, pod_sandboxed.Params(**params), data.sample_time),
                           args.repeats)
    reduce_local = _times(lambda: pod_builtin.reduce(system, data, pod_builtin.Params(**params), data.sample_time),
                          args.repeats)
    pod_worker.close()

    lqr_worker = PluginWorker(GeneratedModule("controller", "bench_lqr", LQR_MODULE, sha256_of(LQR_MODULE), limits),
                              limits)
    lqr_sandboxed = stand_in(lqr_worker)
    lqr_builtin = registry.get("controller", "lqr")
    ctrl_worker = lqr_sandboxed.design(rom, data, system.metadata, lqr_sandboxed.Params())
    ctrl_local = lqr_builtin.design(rom, data, system.metadata, lqr_builtin.Params())
    rng = np.random.default_rng(0)
    ys = rng.standard_normal((args.steps, system.p))
    ref = np.ones(system.p)
    step_samples = {}
    max_diff = 0.0
    for label, ctrl in (("worker", ctrl_worker), ("in_process", ctrl_local)):
        policy = ctrl.policy()
        policy.reset(np.zeros(system.p), None)
        samples, us = [], []
        for y in ys:
            t0 = time.perf_counter()
            us.append(policy.step(y, ref, None))
            samples.append(time.perf_counter() - t0)
        step_samples[label] = (samples, np.array(us))
    max_diff = float(np.max(np.abs(step_samples["worker"][1] - step_samples["in_process"][1])))
    lqr_worker.close()

    t0 = time.perf_counter()
    verdict = judge_module(POD_MODULE, "rom_method", "bench_pod")
    judge_s = time.perf_counter() - t0

    w, local = _stats_us(step_samples["worker"][0]), _stats_us(step_samples["in_process"][0])
    print(json.dumps({
        "benchmark": "sandboxed generated plugins vs in-process",
        "isolation": verdict.sandbox.isolation["mode"] if verdict.sandbox else None,
        "worker_start_s": {"median": round(statistics.median(starts), 4), "samples": [round(s, 4) for s in starts]},
        "policy_step": {"steps": args.steps, "worker": w, "in_process": local,
                        "ratio_median": round(w["median_us"] / local["median_us"], 2),
                        "overhead_median_us": round(w["median_us"] - local["median_us"], 2),
                        "max_abs_input_difference": max_diff},
        "reduce": {"n": system.n, "snapshots": int(data.train.X.shape[1]),
                   "worker_median_ms": round(1e3 * statistics.median(reduce_worker), 3),
                   "in_process_median_ms": round(1e3 * statistics.median(reduce_local), 3),
                   "ratio_median": round(statistics.median(reduce_worker) / statistics.median(reduce_local), 2)},
        "judge_s": round(judge_s, 3), "judge_passed": verdict.passed,
    }, indent=2))


if __name__ == "__main__":
    main()
