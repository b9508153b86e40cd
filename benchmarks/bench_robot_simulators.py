"""Per-step cost of the two full-order simulators of the flexible arms: Pinocchio + RK4, MuJoCo.

Usage: ``python benchmarks/bench_robot_simulators.py [--robots panda,tiago] [--steps 200]
[--repeats 15] [--sample-time 1e-3] [--loop-steps 2000]``. For each arm (default parameters):
the stepper ``auto`` picks (RK4 on ``ArmDynamics.rhs`` at these Ts) and the MuJoCo plant of the same flexible model
(``stepper(Ts, "mujoco")``: MuJoCo's RK4 with the same substeps), both stepped ``--steps``
samples from the trim under the same smooth input (sines of 0.5 N·m, 1–3 Hz); the bare
Pinocchio rhs (one ABA plus the joint forces) and the bare ``mj_step`` on the same states.
The four are timed in ``--repeats`` interleaved rounds in one process and the median round of
each is kept (a 2-core machine shared with other jobs: compare the ratio, not absolute values).

The loop overhead is timed the same way: the evaluation stage's scenario runner
(:func:`aurora_flow.stages.runner.run`) closing the arm's experiment PD
(``experiment_feedback``, 1.5 Hz) around each simulator for ``--loop-steps`` samples (the
plant is built once per run: the MuJoCo model is compiled then, so short runs pay for it);
``*_loop_us`` is its cost per sample and ``*_overhead_us`` that minus the bare step.

Prints one JSON document: a list of records ``{robot, n, sample_time, substeps,
pinocchio_method, pinocchio_step_us, mujoco_step_us, mujoco_mj_step_us, rhs_us,
pinocchio_loop_us, mujoco_loop_us, pinocchio_overhead_us, mujoco_overhead_us,
pinocchio_over_mujoco, state_gap}``; ``state_gap`` is max |x_MuJoCo − x_Pinocchio| over the run.
BLAS runs single-threaded.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable
from typing import Any

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np

from aurora_flow.registry import default_registry
from aurora_flow.spec import EvaluationSpec, ScenarioSpec
from aurora_flow.stages.runner import run, scenario_signals


def _per_call_us(call: Callable[[int], object], count: int) -> float:
    """Wall time of ``call(k)`` for k = 0 … count−1, per call [µs]."""
    start = time.perf_counter()
    for k in range(count):
        call(k)
    return 1e6 * (time.perf_counter() - start) / count


class TrackingPD:
    """The arm's experiment PD as a runner policy, tracking r(t) = 0.05 sin(2π t) on every joint."""

    def __init__(self, feedback: Any) -> None:
        self.feedback = feedback
        self.state_estimate = np.zeros(0)

    def reset(self, y0: np.ndarray, x0: np.ndarray | None = None) -> None:
        """Stateless."""

    def step(self, y: np.ndarray, y_ref: np.ndarray, x: np.ndarray | None = None, *, t: float = 0.0) -> np.ndarray:
        r = np.full(self.feedback.K.shape[0], 0.05 * np.sin(2.0 * np.pi * t))
        return self.feedback.input(self.feedback.K @ (self.feedback.P @ r), x)


def closed_loop(system: Any, simulator: str, steps: int, sample_time: float) -> Callable[[int], object]:
    """One call runs the scenario runner for ``steps`` samples on ``simulator``."""
    config = EvaluationSpec().model_dump(mode="json", exclude={"scenarios", "plot", "simulator"}) | {
        "scenario": ScenarioSpec(name="nominal").model_dump(mode="json"), "simulation_method": simulator,
        "duration": steps * sample_time}
    signals = scenario_signals(config, system, sample_time)
    policy = TrackingPD(system.experiment_feedback(1.5, 1.0, sample_time))
    return lambda _: run(signals, policy, oracle_state=True)


def bench_robot(name: str, steps: int, repeats: int, sample_time: float, loop_steps: int) -> dict:
    """The record of one arm (module docstring)."""
    import mujoco

    plugin = default_registry().get("system", name)
    system = plugin.build(plugin.Params())
    pinocchio, plant = system.stepper(sample_time), system.stepper(sample_time, "mujoco")
    t = sample_time * np.arange(steps)
    U = 0.5 * np.sin(2.0 * np.pi * np.outer(t, np.linspace(1.0, 3.0, system.m)))
    X = np.empty((steps + 1, system.n))
    X[0] = system.equilibrium(np.zeros(system.m))
    Xm = X.copy()
    for k, u in enumerate(U):
        X[k + 1], Xm[k + 1] = pinocchio.step(X[k], u), plant.step(Xm[k], u)

    def raw_mj_step(k: int) -> None:  # the engine alone, on the states the stepper met
        d = plant.data
        d.qpos[plant.perm], d.qvel[plant.perm] = X[k, :plant.nv], X[k, plant.nv:]
        for _ in range(plant.substeps):
            mujoco.mj_step(plant.model, d)

    timed: dict[str, Callable[[int], object]] = {
        "pinocchio_step_us": lambda k: pinocchio.step(X[k], U[k]),
        "mujoco_step_us": lambda k: plant.step(X[k], U[k]),
        "mujoco_mj_step_us": raw_mj_step,
        "rhs_us": lambda k: system.rhs(X[k], U[k]),
    }
    loops = {f"{label}_loop_us": closed_loop(system, simulator, loop_steps, sample_time)
             for label, simulator in (("pinocchio", "auto"), ("mujoco", "mujoco"))}
    rounds: dict[str, list[float]] = {key: [] for key in (*timed, *loops)}
    for _ in range(repeats):
        for key, call in timed.items():
            rounds[key].append(_per_call_us(call, steps))
        for key, loop in loops.items():
            rounds[key].append(_per_call_us(loop, 1) / loop_steps)
    cost = {key: float(np.median(values)) for key, values in rounds.items()}
    for label in ("pinocchio", "mujoco"):
        cost[f"{label}_overhead_us"] = cost[f"{label}_loop_us"] - cost[f"{label}_step_us"]
    return {"robot": name, "n": system.n, "sample_time": sample_time, "substeps": plant.substeps,
            "pinocchio_method": pinocchio.method, **{key: round(value, 2) for key, value in cost.items()},
            "pinocchio_over_mujoco": round(cost["pinocchio_step_us"] / cost["mujoco_step_us"], 3),
            "state_gap": float(np.abs(Xm - X).max())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default="panda,tiago", help="comma-separated arm systems")
    parser.add_argument("--steps", type=int, default=200, help="samples per timed round")
    parser.add_argument("--repeats", type=int, default=15, help="interleaved rounds (median kept)")
    parser.add_argument("--sample-time", type=float, default=1e-3, help="Ts [s]")
    parser.add_argument("--loop-steps", type=int, default=2000, help="samples per closed-loop run")
    args = parser.parse_args()
    records = [bench_robot(name, args.steps, args.repeats, args.sample_time, args.loop_steps)
               for name in args.robots.split(",")]
    print(json.dumps(records, indent=2))


if __name__ == "__main__":
    main()
