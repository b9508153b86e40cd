"""Closed-loop speedup of each robot's ROM: the designed loop stepped on the full model against
the same loop stepped on the ROM (issue 19, "the robot's ROM speedup in closed loop").

For each robot pipeline (designed through the cache) and its first scenario, the same policy
tracks the same reference over ``--steps`` samples twice, alternately ``--repeat`` times:

* ``full_us``: the evaluation's closed loop on the full model (``runner.run``: the plant's own
  integrator, as the evaluation stage runs it);
* ``rom_us``: the loop on the ROM as its own plant, r⁺ = rom.step(r, u), y = rom.output(r),
  from the projection of the same initial state, inputs clipped to the same limits.

* ``controller_us``: a fresh policy alone, fed the measurements the full loop saw.

Each figure is the minimum over the repeats of wall time / steps; ``speedup`` = full / ROM,
both including the controller's step (what a simulation of the loop costs), and
``plant_speedup`` = (full − controller) / (ROM − controller), the plant steps alone. ``output_gap`` is
max |y_full − y_rom| / max |y_full − ȳ| over the run: the ROM loop tracks the same way. BLAS
runs single-threaded, as in the evaluation's worker processes.

Usage: python benchmarks/bench_robot_rom_speedup.py [--robots panda,tiago,quadrotor]
       [--steps 4000] [--repeat 3] [--cache-dir DIR]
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
from aurora_flow.stages import runner

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ("panda", "tiago", "quadrotor")


def _designed(name: str, cache_dir: str | None) -> tuple[Any, Any, Any, dict[str, Any]]:
    """(system, rom, controller, first evaluation node's config) of a shipped pipeline."""
    outcome = api.run(str(ROOT / "pipelines" / f"{name}.yaml"), cache_dir=cache_dir)
    first = next(n for n in outcome.assembly.graph.nodes if n.startswith("evaluation["))
    config = outcome.assembly.graph.nodes[first]["node"].config
    artifact = {key: outcome.nodes[key].output.artifact for key in ("system", "rom", "control")}
    return artifact["system"], artifact["rom"], artifact["control"], config


def rom_loop(rom: Any, controller: Any, signals: runner.ScenarioSignals, steps: int) -> np.ndarray:
    """Outputs (steps, p) of the policy closed around the ROM as its own plant."""
    policy = controller.policy()
    x0 = runner.initial_state(signals.plant)
    r = np.asarray(rom.project(x0), dtype=float)
    y = np.asarray(rom.output(r), dtype=float)
    policy.reset(y, x0)
    Y = np.empty((steps, y.size))
    for k in range(steps):
        y = np.asarray(rom.output(r), dtype=float)
        Y[k] = y
        u = np.asarray(policy.step(y, signals.Y_ref[k], t=float(signals.t[k])), dtype=float)
        if signals.u_min is not None:
            u = np.minimum(np.maximum(u, signals.u_min), signals.u_max)
        r = np.asarray(rom.step(r, u), dtype=float)
    return Y


def robot_row(name: str, steps: int, repeat: int, cache_dir: str | None) -> dict[str, Any]:
    """One robot's figures (module docstring)."""
    system, rom, controller, config = _designed(name, cache_dir)
    signals = runner.scenario_signals(config, system, controller.sample_time, n_steps=steps)
    full_s, rom_s, ctrl_s = [], [], []
    for _ in range(repeat):
        start = time.perf_counter()
        result = runner.run(signals, controller.policy())
        full_s.append(time.perf_counter() - start)
        start = time.perf_counter()
        Y_rom = rom_loop(rom, controller, signals, result.steps)
        rom_s.append(time.perf_counter() - start)
        policy = controller.policy()
        policy.reset(result.Y[0], runner.initial_state(signals.plant))
        start = time.perf_counter()
        for k in range(result.steps):
            policy.step(result.Y[k], signals.Y_ref[k], t=float(signals.t[k]))
        ctrl_s.append(time.perf_counter() - start)
    Y_full = result.Y[: result.steps]
    excursion = max(float(np.abs(Y_full - signals.offset).max()), 1e-300)
    full_us, rom_us, ctrl_us = (1e6 * min(s) / result.steps for s in (full_s, rom_s, ctrl_s))
    return {"robot": name, "scenario": signals.name, "steps": result.steps, "n_states": system.n,
            "rom_order": rom.order, "rom": getattr(rom, "method", type(rom).__name__),
            "controller": controller.name, "full_us": full_us, "rom_us": rom_us, "controller_us": ctrl_us,
            "speedup": full_us / rom_us, "plant_speedup": (full_us - ctrl_us) / max(rom_us - ctrl_us, 1e-9),
            "output_gap": float(np.abs(Y_full - Y_rom).max()) / excursion}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default=",".join(ROBOTS))
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--cache-dir")
    args = parser.parse_args()
    rows = [robot_row(name, args.steps, args.repeat, args.cache_dir) for name in args.robots.split(",")]
    print(json.dumps({"benchmark": "robot_rom_speedup", "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
