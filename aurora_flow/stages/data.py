"""Data stage (the paper's Data Agent): excite the full-order model and check data quality.

Experiments are run from x₀ (0 for a linear model, the trim at u = 0 for a nonlinear one,
:mod:`aurora_flow.stages.plant`) with the same excitation plugin: training (``seed``) and
``validation_experiments`` validation runs (seeds ``validation_seed``, ``validation_seed + 1``, …). Measurement noise of standard deviation
``noise_std · RMS(y)`` is added to the outputs (seeded). Quality checks, thresholds from the
pipeline (paper defaults, Sec. 3.1):

- ``snr_db``: 10·log₁₀(‖y‖² / ‖n‖²) of the training outputs > 40 dB (∞ when noise-free);
- ``snapshot_condition``: κ(X̃ᵀX̃) < 10³, where X̃ holds the snapshot coordinates in the
  leading POD modes that carry 99.5 % of the energy, each column normalized — the raw
  κ(XᵀX) of K ≫ r snapshots is infinite for any low-rank trajectory, so the check asks that
  the retained directions be excited evenly enough to identify (our reading, documented);
- ``sampling_factor``: f_s / f_max ≥ 20, f_max = 1/(2π τ_fast) from the system's fastest
  relevant time constant.

A failed check (with ``quality.enforce``) is a :class:`~aurora_flow.contracts.StageFailure`
naming the check and its value — the Code stage feeds it back as judge feedback.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from aurora_flow.algorithms.simulation import simulate
from aurora_flow.contracts import Check, Dataset, LinearSystem, StageFailure, System, Trajectory
from aurora_flow.graph import StageOutput
from aurora_flow.stages import plant
from aurora_flow.stages._common import plugin_and_params


def sample_time(config: Mapping[str, Any], system: System) -> float:
    return float(config.get("sample_time") or system.metadata.sample_time)


def input_amplitude(system: System, fraction: float) -> np.ndarray:
    """Per-channel amplitude: ``fraction`` of the input limit, or ``fraction`` itself if unlimited."""
    limits = system.metadata.input_limits
    if not limits:
        return np.full(system.m, fraction)
    return np.array([fraction * max(abs(lo), abs(hi)) for lo, hi in limits])


def run(config: Mapping[str, Any], inputs: Mapping[str, Any]) -> StageOutput:
    system: System = inputs["system"]
    plugin, params = plugin_and_params("excitation", config["excitation"], inputs)
    Ts = sample_time(config, system)
    duration = config.get("duration") or 10.0 * system.metadata.dominant_time_constant
    n_steps = max(int(math.ceil(duration / Ts)), 10)
    amplitude = input_amplitude(system, config["amplitude"])
    stepper = plant.stepper(system, Ts, config.get("simulation_method", "auto"))
    x0 = plant.initial_state(system)
    max_snapshots = int(config["max_snapshots"])

    experiments = []
    n_validation = int(config.get("validation_experiments", 1))
    seeds = [config["seed"], *(config["validation_seed"] + i for i in range(n_validation))]
    for seed in seeds:
        signal = plugin.generate(params, system.m, n_steps, Ts, seed, amplitude)
        stepper.reset()
        X = simulate(stepper, x0, signal.U).T  # N × (K+1)
        U_ext = np.vstack([signal.U, signal.U[-1:]])
        Y_clean = system.output(X)
        if isinstance(system, LinearSystem):
            Y_clean = Y_clean + U_ext @ system.dense_D().T
        rng = np.random.default_rng(seed + 7919)
        rms = np.sqrt(np.mean(Y_clean**2, axis=0))
        noise = rng.standard_normal(Y_clean.shape) * (config["noise_std"] * rms)
        t = np.arange(n_steps + 1) * Ts
        experiments.append((Trajectory(t, signal.U, _subsample(X, max_snapshots), Y_clean + noise), noise, Y_clean))

    (train, noise, y_clean), (validation, _, _), *more = experiments
    checks = quality_checks(train, noise, y_clean, Ts, system, config["quality"])
    dataset = Dataset(train, validation, Ts, config["excitation"]["plugin"], tuple(checks), config["noise_std"],
                      tuple(trajectory for trajectory, _, _ in more))
    quality = config["quality"]
    if quality.get("enforce", True) and not all(c.passed for c in checks):
        raise StageFailure("data", "data-quality check failed", checks)
    report = {
        "excitation": config["excitation"]["plugin"],
        "sample_time": Ts,
        "n_steps": n_steps,
        "n_snapshots": int(train.X.shape[1]),
        "validation_experiments": len(dataset.validations),
        "checks": [c.to_dict() for c in checks],
    }
    return StageOutput(dataset, report)


def _subsample(X: np.ndarray, max_columns: int) -> np.ndarray:
    if X.shape[1] <= max_columns:
        return X
    idx = np.unique(np.linspace(0, X.shape[1] - 1, max_columns).round().astype(int))
    return X[:, idx]


def quality_checks(
    train: Trajectory, noise: np.ndarray, y_clean: np.ndarray, Ts: float, system: System, quality: Mapping[str, Any]
) -> list[Check]:
    """The Data Agent's three named checks (see module docstring)."""
    noise_power = float(np.sum(noise**2))
    snr = math.inf if noise_power == 0.0 else 10.0 * math.log10(float(np.sum(y_clean**2)) / noise_power)
    checks = [Check.compare("snr_db", snr, quality["snr_db_min"], ">", "output signal-to-noise ratio")]

    s = np.linalg.svd(train.X, compute_uv=False)
    energy = np.cumsum(s**2) / max(float(np.sum(s**2)), np.finfo(float).tiny)
    r = int(np.searchsorted(energy, 0.995) + 1) if s[0] > 0 else 0
    kappa = math.inf if r == 0 or s[r - 1] == 0 else float((s[0] / s[r - 1]) ** 2)
    checks.append(Check.compare("snapshot_condition", kappa, quality["condition_max"], "<",
                                f"κ(X_rᵀX_r) = (σ₁/σ_r)² of the snapshots in the r = {r} modes holding 99.5 % energy"))

    f_max = 1.0 / (2.0 * math.pi * system.metadata.fastest_time_constant)
    checks.append(Check.compare("sampling_factor", (1.0 / Ts) / f_max, quality["sampling_factor_min"], ">=",
                                f"f_s / f_max with f_max = {f_max:.4g} Hz"))
    return checks
