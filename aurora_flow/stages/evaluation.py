"""Evaluation stage (the paper's Evaluation Agent, offline part): one closed-loop scenario.

The designed controller runs on the *full-order* model, perturbed as the scenario says
(θ = s·θ₀ per parameter), from x₀ = 0, tracking the scenario's reference, with seeded
measurement noise of standard deviation ``noise_std · max|y_ref|``. Inputs are clipped to
the system's actuator limits. The score is J_track (paper Eq. (jtrack)) with
T_trans = 2 τ_dom after the reference starts, τ_dom the slowest time constant of the ROM
closed loop A_d − B_d K (READING-NOTES 11), capped at half the horizon so a run always
keeps a scoring window.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from aurora_flow.algorithms.closed_loop import run_closed_loop
from aurora_flow.algorithms.metrics import continuous_eigenvalues, dominant_time_constant, j_track
from aurora_flow.algorithms.simulation import make_stepper
from aurora_flow.contracts import Controller, LinearSystem
from aurora_flow.graph import StageOutput

MAX_PLOT_SAMPLES = 2000


@dataclass(frozen=True)
class ScenarioResult:
    """Artifact of one scenario: (subsampled) trajectories for plots, and the score."""

    name: str
    t: np.ndarray
    Y: np.ndarray
    Y_ref: np.ndarray
    U: np.ndarray
    j_track: float
    stable: bool


def reference_signal(spec: Mapping[str, Any], t: np.ndarray, p: int) -> np.ndarray:
    """y_ref(t) for every output: step, square wave or sine of the given amplitude(s), from ``start``."""
    amp = np.broadcast_to(np.asarray(spec["amplitude"], dtype=float), (p,))
    active = (t >= spec["start"]).astype(float)[:, None]
    kind = spec["kind"]
    if kind == "step":
        shape = np.ones_like(t)
    else:
        period = spec.get("period") or (t[-1] - spec["start"]) / 2.0
        phase = 2.0 * math.pi * (t - spec["start"]) / period
        shape = np.sign(np.sin(phase) + 1e-12) if kind == "square" else np.sin(phase)
    return active * shape[:, None] * amp[None, :]


def run(config: Mapping[str, Any], inputs: Mapping[str, Any]) -> StageOutput:
    system: LinearSystem = inputs["system"]
    controller: Controller = inputs["control"]
    scenario = config["scenario"]
    plant = system.at(scenario["perturbation"]) if scenario["perturbation"] else system
    Ts = controller.sample_time
    duration = config.get("duration") or 12.0 * system.metadata.dominant_time_constant
    n_steps = max(int(math.ceil(duration / Ts)), 20)
    t = np.arange(n_steps) * Ts
    ref_spec = scenario.get("reference") or config["reference"]
    Y_ref = reference_signal(ref_spec, t, system.p)

    rng = np.random.default_rng(scenario["seed"])
    scale = config["noise_std"] * float(np.max(np.abs(Y_ref))) if Y_ref.size else 0.0
    noise = rng.standard_normal(Y_ref.shape) * scale if scale > 0 else None
    limits = system.metadata.input_limits
    u_min = np.array([lo for lo, _ in limits]) if limits else None
    u_max = np.array([hi for _, hi in limits]) if limits else None

    stepper = make_stepper(plant.A, plant.B, Ts, E=plant.E)
    result = run_closed_loop(stepper, plant.C, controller.policy(), Y_ref, u_min=u_min, u_max=u_max,
                             noise=noise, oracle_state=controller.needs_full_state)

    eig = continuous_eigenvalues(np.linalg.eigvals(controller.closed_loop_matrix()), Ts)
    tau = dominant_time_constant(eig[np.isfinite(eig)])
    t_trans = min(ref_spec["start"] + 2.0 * tau, 0.5 * duration)
    score = j_track(result.t, result.Y, result.Y_ref, t_trans=t_trans) if result.stable else math.inf
    saturated = 0.0
    if limits:
        sat = (np.abs(result.U - u_max) < 1e-12) | (np.abs(result.U - u_min) < 1e-12)
        saturated = float(np.mean(np.any(sat, axis=1)))

    step = max(1, n_steps // MAX_PLOT_SAMPLES)
    artifact = ScenarioResult(scenario["name"], result.t[::step], result.Y[::step], result.Y_ref[::step],
                              result.U[::step], score, result.stable)
    report = {
        "name": scenario["name"],
        "perturbation": dict(scenario["perturbation"]),
        "j_track": score if math.isfinite(score) else "inf",
        "stable": result.stable,
        "t_trans": t_trans,
        "duration": duration,
        "saturation_fraction": saturated,
        "max_abs_input": float(np.nanmax(np.abs(result.U))),
    }
    return StageOutput(artifact, report)
