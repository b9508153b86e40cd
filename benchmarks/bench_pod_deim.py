"""POD-DEIM on the Burgers benchmark: prediction accuracy, step cost against the full model, NMPC time.

One run, one machine state, one JSON document:

- ``nrmse``: worst and mean open-loop output NRMSE over the 15 validation experiments of the
  pipeline's Data stage (multisine, seeds not used for training), for POD-DEIM at r = m_DEIM ∈
  ``--orders`` (RK4 and exponential Euler steps) and for plain POD-Galerkin of the same order, which evaluates the full nonlinear
  term (``hyperreduction: false``), and SINDy (``model: nonlinear``,
  degree 2) where the installed ``sindy`` plugin offers it;
- ``step_cost``: median seconds per step of the full model (BDF2 + Newton, N = ``--n-cost``)
  and of the POD-DEIM (RK4, exponential Euler) and POD-Galerkin ROMs at r = 20, and the speedups;
- ``nmpc``: closed-loop RTI NMPC on the r = 20 POD-DEIM ROM, horizon 20: solve ms per step
  (median, p95) over ``--steps`` steps, and fallbacks.

Usage: python benchmarks/bench_pod_deim.py [--n 1000] [--n-cost 4000] [--orders 10 20 30] [--steps 200]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _data(system, experiments: int):
    from aurora_flow.spec import DataSpec
    from aurora_flow.stages import data as data_stage

    cfg = DataSpec().model_dump(mode="json", exclude={"excitation"})
    cfg.update(excitation={"plugin": "multisine", "params": {}}, sample_time=None, amplitude=0.5,
               validation_experiments=experiments)
    return data_stage.run(cfg, {"system": system}).artifact


def _per_step(step, x, u, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        x = step(x, u)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1000)
    parser.add_argument("--n-cost", type=int, default=4000)
    parser.add_argument("--orders", type=int, nargs="+", default=[10, 20, 30])
    parser.add_argument("--steps", type=int, default=200)
    args = parser.parse_args()

    from aurora_flow.registry import default_registry
    from aurora_flow.stages.rom import prediction_nrmse

    reg = default_registry()
    burgers = reg.get("system", "burgers")
    pod_deim = reg.get("rom_method", "pod_deim")
    sindy = reg.get("rom_method", "sindy")
    system = burgers.build(burgers.Params(n=args.n))
    data = _data(system, 15)

    def scores(rom) -> dict[str, float]:
        errors = [prediction_nrmse(rom, t) for t in data.validations]
        return {"worst": round(max(errors), 5), "mean": round(float(np.mean(errors)), 5)}

    nrmse = {}
    for r in args.orders:
        row = {"pod_deim": scores(pod_deim.reduce(system, data, pod_deim.Params(order=r, deim_order=r), data.sample_time)),
               "pod_deim_exponential": scores(pod_deim.reduce(
                   system, data, pod_deim.Params(order=r, deim_order=r, integrator="exponential"), data.sample_time)),
               "pod_galerkin_full_nonlinear_term": scores(pod_deim.reduce(
                   system, data, pod_deim.Params(order=r, hyperreduction=False), data.sample_time))}
        if "model" in sindy.Params.model_fields:
            rom = sindy.reduce(system, data, sindy.Params(order=r, degree=2, model="nonlinear"), data.sample_time)
            row["sindy_nonlinear"] = scores(rom)
        nrmse[f"r={r}"] = row

    big = burgers.build(burgers.Params(n=args.n_cost))
    big_data = _data(big, 1)
    rom = pod_deim.reduce(big, big_data, pod_deim.Params(order=20, deim_order=20), big_data.sample_time)
    galerkin = pod_deim.reduce(big, big_data, pod_deim.Params(order=20, hyperreduction=False),
                               big_data.sample_time)
    expo = pod_deim.reduce(big, big_data, pod_deim.Params(order=20, deim_order=20, integrator="exponential"),
                           big_data.sample_time)
    u = np.full(big.m, 0.3)
    fom = _per_step(big.stepper(big.metadata.sample_time).step, big_data.train.X[:, -1], u, args.steps)
    reduced = _per_step(rom.step, rom.project(big_data.train.X[:, -1]), u, args.steps)
    full_term = _per_step(galerkin.step, galerkin.project(big_data.train.X[:, -1]), u, args.steps)
    exponential = _per_step(expo.step, expo.project(big_data.train.X[:, -1]), u, args.steps)

    out = {"benchmark": "POD-DEIM on burgers", "n": args.n, "validation_experiments": len(data.validations),
           "nrmse": nrmse,
           "step_cost": {"n": big.n, "full_model_s": fom, "pod_deim_r20_s": reduced, "pod_galerkin_r20_s": full_term,
                         "pod_deim_exponential_r20_s": exponential,
                         "rk4_substeps": rom.info["rk4_substeps"], "speedup_pod_deim": round(fom / reduced, 1),
                         "speedup_pod_deim_exponential": round(fom / exponential, 1),
                         "speedup_pod_galerkin": round(fom / full_term, 1)}}
    try:
        import casadi  # noqa: F401
    except ImportError:
        out["nmpc"] = "casadi not installed"
    else:
        ctrl_plugin = reg.get("controller", "nonlinear_mpc")
        rom20 = pod_deim.reduce(system, data, pod_deim.Params(order=20, deim_order=20), data.sample_time)
        from aurora_flow.stages import runner

        ctrl = ctrl_plugin.design(rom20, data, system.metadata, ctrl_plugin.Params(horizon=20, rho=0.1))
        policy = ctrl.policy()
        Ts = system.metadata.sample_time
        t = np.arange(args.steps) * Ts
        Y_ref = np.where(t[:, None] >= 10 * Ts, 0.5, 0.0) * np.ones((1, system.p))
        limits = np.array(system.metadata.input_limits)
        signals = runner.ScenarioSignals("nmpc step", system, Ts, t, Y_ref, None, limits[:, 0], limits[:, 1], None,
                                         {"kind": "step", "start": 10 * Ts}, args.steps * Ts)
        loop = runner.run(signals, policy)
        out["nmpc"] = {"order": 20, "horizon": 20, "steps": args.steps, **policy.stats(),
                       "final_output_error": float(np.max(np.abs(loop.Y[loop.steps - 1] - 0.5)))}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
