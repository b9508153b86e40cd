"""Cost of one closed-loop step of the evaluation stage against its two parts, per linear system.

Target (issue 16): the evaluation runner's cost per step ≤ 2 × (the bare full-order step + the
controller's step). For each shipped linear pipeline (designed through the cache) and its first
scenario, three loops over the same ``--steps`` samples, run alternately ``--repeat`` times:

* ``loop_us``: the evaluation stage's closed loop (``runner.run`` with the stage's input
  recorder around the policy: noise, clipping, divergence test, recording);
* ``plant_us``: the scenario's stepper alone, fed the inputs that loop applied;
* ``controller_us``: a fresh policy alone, fed the measurements that loop saw.

Each figure is the minimum over the repeats of wall time / steps (the repeats alternate, so a
busy machine slows all three alike); ``ratio`` = loop / (plant + controller). BLAS runs
single-threaded, as it does in the evaluation's worker processes.

Usage: AURORA_DATA_DIR=../shared/benchmarks python benchmarks/bench_evaluation_step.py
       [--systems cdplayer,building,iss1r,iss12a] [--steps 20000] [--repeat 3] [--cache-dir DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np

from aurora_flow import api
from aurora_flow.stages import evaluation, runner

ROOT = Path(__file__).resolve().parents[1]
SYSTEMS = ("cdplayer", "building", "iss1r", "iss12a")
TARGET_RATIO = 2.0


def _designed(system_name: str, cache_dir: str | None) -> tuple[Any, Any, dict[str, Any]]:
    """(system, controller, first evaluation node's config) of a shipped pipeline."""
    outcome = api.run(str(ROOT / "pipelines" / f"{system_name}.yaml"), cache_dir=cache_dir)
    first = next(n for n in outcome.assembly.graph.nodes if n.startswith("evaluation["))
    config = outcome.assembly.graph.nodes[first]["node"].config
    return outcome.nodes["system"].output.artifact, outcome.nodes["control"].output.artifact, config


def _timed(fn) -> tuple[float, Any]:
    start = time.perf_counter()
    value = fn()
    return time.perf_counter() - start, value


def system_row(system_name: str, steps: int, repeat: int, cache_dir: str | None) -> dict[str, Any]:
    """One system's figures (module docstring)."""
    system, controller, config = _designed(system_name, cache_dir)
    Ts = controller.sample_time
    signals = runner.scenario_signals(config, system, Ts, n_steps=steps)
    oracle = controller.needs_full_state
    G, W = runner.channels(signals)

    def loop():
        recorder = evaluation._Recording(controller.policy(), signals.u_min, signals.u_max)
        return runner.run(signals, recorder, oracle_state=oracle)

    _, result = _timed(loop)  # warm-up, and the inputs and measurements the parts replay
    k = result.steps
    U = result.U[:k] if W is None else np.hstack([result.U[:k], W[:k]])
    Y_meas = result.Y[:k] if signals.noise is None else result.Y[:k] + signals.noise[:k]
    if oracle:
        states = []
        runner.run(signals, evaluation._Recording(controller.policy(), signals.u_min, signals.u_max),
                   oracle_state=True, observers=[lambda _k, x, *_: states.append(x.copy())])

    def plant():
        stepper = runner.scenario_stepper(signals.plant, Ts, signals.simulation, G)
        stepper.reset()
        x = runner.initial_state(signals.plant)
        for u in U:
            x = stepper.step(x, u)
        return x

    def policy_alone():
        policy = controller.policy()
        policy.reset(Y_meas[0], states[0] if oracle else None)
        for i in range(k):
            policy.step(Y_meas[i], signals.Y_ref[i], states[i] if oracle else None, t=i * Ts)

    best = {"loop": np.inf, "plant": np.inf, "controller": np.inf}
    for _ in range(repeat):
        for name, fn in (("loop", loop), ("plant", plant), ("controller", policy_alone)):
            best[name] = min(best[name], _timed(fn)[0] / k)
    loop_us, plant_us, ctrl_us = (1e6 * best[n] for n in ("loop", "plant", "controller"))
    ratio = loop_us / (plant_us + ctrl_us)
    return {"system": system_name, "N": system.n, "m": system.m, "p": system.p, "controller": type(controller).__name__,
            "steps": k, "stable": result.stable, "loop_us": round(loop_us, 2), "plant_us": round(plant_us, 2),
            "controller_us": round(ctrl_us, 2), "ratio": round(ratio, 3), "target_ratio": TARGET_RATIO,
            "meets_target": bool(ratio <= TARGET_RATIO)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--systems", default=",".join(SYSTEMS), help="comma-separated shipped linear pipelines")
    parser.add_argument("--steps", type=int, default=20000, help="closed-loop steps per timed loop")
    parser.add_argument("--repeat", type=int, default=3, help="alternating repeats; the minimum is reported")
    parser.add_argument("--cache-dir", default=None, help="result cache of the designs (default: the user cache)")
    args = parser.parse_args()
    rows = [system_row(s, args.steps, args.repeat, args.cache_dir) for s in args.systems.split(",") if s]
    print(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
