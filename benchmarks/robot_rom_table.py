"""Nonlinear ROMs on the robots: one JSON row per (robot, ROM variant).

For each robot the system and the Data-stage settings come from ``pipelines/<robot>.yaml``;
the Data stage (:func:`aurora_flow.stages.data.run`, the pipeline's own code) runs the training
experiment and the 15 validation experiments once, and every ROM variant of that robot is
reduced from the same training data and validated by the ROM stage's nonlinear checks
(:func:`aurora_flow.stages.rom.validate`) on the same 15 unseen runs. Columns:

- ``r``; ``nrmse_worst`` / ``nrmse_mean`` over the 15 validation runs (the stage's ``nrmse``);
- ``rom_step_us`` / ``fom_step_us`` / ``step_cost_ratio``: wall time of one ROM step and of one
  full-order stepper step at the same Ts, on the first 200 states of a validation run, timed
  in 7 alternating rounds in the same process, the fastest round of each kept (a 2-core machine
  shared with other jobs: compare ratios, not absolute values);
- ``linearization_consistency_trim``: ‖A_r − Ψᵀ(∂f/∂x)Φ‖_F / ‖Ψᵀ(∂f/∂x)Φ‖_F at the trim (r = Ψᵀx̄,
  u = 0), the stage's formula at the equilibrium; ``linearization_error_last`` is the stage's
  check at the last training state (``null`` where the ROM has no continuous Jacobian or no
  linear lifting basis);
- ``spectral_radius`` of the ROM linearized at the last training state (the stage's check)
  beside ``fom_spectral_radius``, max |exp(λ Ts)| over the full Jacobian's eigenvalues at the
  trim: the plants are not asymptotically stable, so neither is any faithful ROM;
- ``energy`` where a POD basis is used; ``reduce_s`` the reduction time.

Two further rows answer the hyperreduction questions: ``tiago`` ``nonlinear_pod + deim`` (DEIM
on the rhs: accuracy and cost when the sampled rows cost a full articulated-body pass), and
``quadrotor`` ``cable_force_deim``: the DEIM interpolation error of the cord's segment forces
F_j = T_j e_j (3·46 entries) on the validation runs against the number of points, each point
needing the states of the two nodes of its segment only.

Usage: python benchmarks/robot_rom_table.py [--robots panda,tiago,quadrotor]
"""

from __future__ import annotations

import argparse
import json
import math
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from aurora_flow.pipeline import load_pipeline
from aurora_flow.registry import default_registry
from aurora_flow.stages import data as data_stage
from aurora_flow.stages import rom as rom_stage

ROOT = Path(__file__).resolve().parents[1]

#: robot -> [(label, plugin, params)]; the first is the pipeline's ROM
VARIANTS: dict[str, list[tuple[str, str, dict[str, Any]]]] = {
    "panda": [
        ("second_order_galerkin k_e=4 heun", "second_order_galerkin", {"elastic_modes": 4, "integrator": "heun"}),
        ("second_order_galerkin k_e=4 rk4", "second_order_galerkin", {"elastic_modes": 4, "integrator": "rk4"}),
        ("second_order_galerkin k_e=2 heun", "second_order_galerkin", {"elastic_modes": 2, "integrator": "heun"}),
        ("second_order_galerkin k_e=0 (locked) heun", "second_order_galerkin",
         {"elastic_modes": 0, "integrator": "heun"}),
        ("nonlinear_pod kinetic k=16, 8 runs", "nonlinear_pod",
         {"structure": "second_order", "test_basis": "kinetic", "order": 16, "training_runs": 8}),
    ],
    "tiago": [
        ("nonlinear_pod kinetic k=20, 8 runs", "nonlinear_pod",
         {"structure": "second_order", "test_basis": "kinetic", "order": 20, "training_runs": 8}),
        ("nonlinear_pod kinetic k=20, 1 run", "nonlinear_pod",
         {"structure": "second_order", "test_basis": "kinetic", "order": 20}),
        ("nonlinear_pod galerkin k=20, 8 runs", "nonlinear_pod",
         {"structure": "second_order", "test_basis": "galerkin", "order": 20, "training_runs": 8}),
        ("nonlinear_pod first_order r=40, 8 runs", "nonlinear_pod",
         {"structure": "first_order", "order": 40, "training_runs": 8}),
        ("nonlinear_pod kinetic k=20 + deim m=20, 8 runs", "nonlinear_pod",
         {"structure": "second_order", "test_basis": "kinetic", "order": 20, "training_runs": 8,
          "hyperreduction": "deim", "deim_order": 20}),
        ("nonlinear_pod kinetic k=20 + deim m=23, 8 runs", "nonlinear_pod",
         {"structure": "second_order", "test_basis": "kinetic", "order": 20, "training_runs": 8,
          "hyperreduction": "deim", "deim_order": 23}),
        ("second_order_galerkin k_e=4 heun", "second_order_galerkin", {"elastic_modes": 4, "integrator": "heun"}),
    ],
    "quadrotor": [
        ("edmdc relift r_c=4, 8 runs", "edmdc", {"order": 4, "training_runs": 7, "permute_inputs": True}),
        ("edmdc koopman r_c=4, 8 runs", "edmdc",
         {"order": 4, "training_runs": 7, "permute_inputs": True, "propagation": "koopman"}),
        ("dmdc (no observables) r_c=4, 8 runs", "edmdc",
         {"order": 4, "training_runs": 7, "permute_inputs": True, "observables": []}),
        ("edmdc relift r_c=8, 8 runs", "edmdc", {"order": 8, "training_runs": 7, "permute_inputs": True}),
        ("edmdc relift r_c=4, 1 run", "edmdc", {"order": 4}),
        ("sindy degree 2 discrete, POD r=12", "sindy",
         {"model": "nonlinear", "degree": 2, "derivative": "discrete", "order": 12}),
    ],
}


def _num(x: float | None) -> float | str | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else ("nan" if math.isnan(x) else "inf")


def make_dataset(robot: str) -> tuple[Any, Any, float, Any]:
    """(system, dataset, data seconds, pipeline) from pipelines/<robot>.yaml."""
    pipeline = load_pipeline(ROOT / "pipelines" / f"{robot}.yaml")
    spec = pipeline.spec
    registry = default_registry()
    system_plugin = registry.get("system", spec.system.plugin)
    system = system_plugin.build(system_plugin.Params.model_validate(spec.system.params))
    config = spec.data.model_dump()
    config.update(sample_time=spec.sample_time, simulation_method=spec.simulation)
    start = time.perf_counter()
    data = data_stage.run(config, {"system": system}).artifact
    return system, data, time.perf_counter() - start, pipeline


def step_cost(step: Any, states: np.ndarray, inputs: np.ndarray, repeats: int = 200) -> float:
    """Mean seconds of ``step(state, input)`` over the first ``repeats`` samples of a run."""
    count = min(repeats, inputs.shape[0])
    step(states[:, 0], inputs[0])
    start = time.perf_counter()
    for k in range(count):
        step(states[:, k], inputs[k])
    return (time.perf_counter() - start) / count


def paired_step_costs(rom_step: Any, rom_states: np.ndarray, fom_step: Any, fom_states: np.ndarray,
                      inputs: np.ndarray, rounds: int = 7) -> tuple[float, float]:
    """(ROM, FOM) seconds per step: the two timed in alternating rounds, the fastest round of
    each kept (a shared machine only ever adds time)."""
    rom, fom = [], []
    for _ in range(rounds):
        rom.append(step_cost(rom_step, rom_states, inputs))
        fom.append(step_cost(fom_step, fom_states, inputs))
    return min(rom), min(fom)


def trim_consistency(rom: Any, system: Any) -> float | None:
    """The stage's linearization_error formula at the trim (module docstring)."""
    if rom.basis is None or rom.left_basis is None:
        return None
    x_bar = np.asarray(system.equilibrium(np.zeros(system.m)), dtype=float)
    r0 = rom.project(x_bar)
    lin = rom.linearize(r0, np.zeros(system.m))
    if not lin.Ar.size:
        return None
    J = system.jacobian(rom.lift(r0), np.zeros(system.m))
    J = J.toarray() if hasattr(J, "toarray") else np.asarray(J)
    projected = rom.left_basis.T @ J @ rom.basis
    return float(np.linalg.norm(lin.Ar - projected) / np.linalg.norm(projected))


def fom_radius(system: Any, Ts: float) -> float:
    x_bar = np.asarray(system.equilibrium(np.zeros(system.m)), dtype=float)
    J = system.jacobian(x_bar, np.zeros(system.m))
    J = J.toarray() if hasattr(J, "toarray") else np.asarray(J)
    return float(np.max(np.abs(np.exp(np.linalg.eigvals(J) * Ts))))


def rom_row(robot: str, label: str, plugin_name: str, params: dict[str, Any], system: Any, data: Any,
            limits: dict[str, Any], fom_step: Any, rho_fom: float) -> dict[str, Any]:
    plugin = default_registry().get("rom_method", plugin_name)
    start = time.perf_counter()
    rom = plugin.reduce(system, data, plugin.Params.model_validate(params), data.sample_time)
    reduce_s = time.perf_counter() - start
    checks = {c.name: c for c in rom_stage.validate(rom, system, data, limits)}
    errors = [rom_stage.prediction_nrmse(rom, trajectory, data.feedback) for trajectory in data.validations]
    val = data.validation
    r = rom.project(val.X[:, 0])
    states = [r]
    for u in val.U[:200]:
        r = rom.step(r, u)
        states.append(r)
    rom_s, fom_s = paired_step_costs(rom.step, np.column_stack(states), fom_step, val.X, val.U)
    lin_last = checks.get("linearization_error")
    return {
        "robot": robot, "method": label, "plugin": plugin_name, "params": params, "r": int(rom.order),
        "N": int(system.n), "nrmse_worst": _num(max(errors)), "nrmse_mean": _num(float(np.mean(errors))),
        "nrmse_passed": bool(checks["nrmse"].passed),
        "rom_step_us": _num(1e6 * rom_s), "fom_step_us": _num(1e6 * fom_s), "step_cost_ratio": _num(rom_s / fom_s),
        "linearization_consistency_trim": _num(trim_consistency(rom, system)),
        "linearization_error_last": _num(lin_last.value) if lin_last is not None else None,
        "spectral_radius": _num(checks["spectral_radius"].value), "fom_spectral_radius": _num(rho_fom),
        "energy": _num(checks["energy"].value) if "energy" in checks else None,
        "reduce_s": round(reduce_s, 2), "info": {k: v for k, v in rom.info.items() if k in (
            "deim_points", "elastic_modes_hz", "integrator", "substeps", "rk4_substeps", "training_runs",
            "dictionary_size", "koopman_spectral_radius", "evaluation")},
    }


def cable_force_deim(system: Any, data: Any, points: tuple[int, ...] = (3, 6, 12, 24, 48)) -> dict[str, Any]:
    """DEIM of the cord's segment forces F_j = T_j e_j (module docstring)."""
    from aurora_flow.algorithms.deim import deim
    from aurora_flow.algorithms.robots.rotations import exp_so3

    model = system.model

    def forces(X: np.ndarray) -> np.ndarray:
        out = []
        for x in X.T:
            p, phi, v, w, c, cw = model._unpack(x)
            e, _, _, T, _ = model._segments(p, exp_so3(phi), v, w, c, cw)
            out.append((T[:, None] * e).ravel())
        return np.array(out).T

    x_bar = system.equilibrium(np.zeros(4))
    F_bar = forces(x_bar[:, None])
    F_train = forces(data.train.X) - F_bar
    F_val = [forces(t.X) - F_bar for t in data.validations]
    sv = np.linalg.svd(F_train, compute_uv=False)
    energy = np.cumsum(sv**2) / np.sum(sv**2)
    rows = []
    for m in points:
        interp = deim(F_train, order=m)
        errors = [float(np.linalg.norm(F - interp.interpolate(F[interp.indices])) / np.linalg.norm(F)) for F in F_val]
        best = [float(np.linalg.norm(F - interp.basis @ (interp.basis.T @ F)) / np.linalg.norm(F)) for F in F_val]
        rows.append({"points": m, "energy": _num(energy[m - 1]), "error_worst": _num(max(errors)),
                     "error_mean": _num(float(np.mean(errors))), "projection_error_worst": _num(max(best)),
                     "segments_sampled": int(np.unique(interp.indices // 3).size)})
    return {"robot": "quadrotor", "method": "cable_force_deim", "entries": int(F_train.shape[0]),
            "deviation_from_hover": "forces minus their hover values", "rows": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default="panda,tiago,quadrotor")
    args = parser.parse_args()
    warnings.filterwarnings("ignore", category=RuntimeWarning)
    for robot in args.robots.split(","):
        system, data, data_s, pipeline = make_dataset(robot)
        limits = pipeline.spec.rom.validation.model_dump()
        stepper = system.stepper(data.sample_time)
        val = data.validation
        rho_fom = fom_radius(system, data.sample_time)
        print(json.dumps({"robot": robot, "data_s": round(data_s, 1), "sample_time": data.sample_time,
                          "steps": int(val.U.shape[0]), "validation_runs": len(data.validations),
                          "data_checks": {c.name: {"value": _num(c.value), "passed": c.passed} for c in data.checks}}))
        for label, plugin_name, params in VARIANTS[robot]:
            print(json.dumps(rom_row(robot, label, plugin_name, params, system, data, limits, stepper.step, rho_fom)),
                  flush=True)
        if robot == "quadrotor":
            print(json.dumps(cable_force_deim(system, data)), flush=True)


if __name__ == "__main__":
    main()
