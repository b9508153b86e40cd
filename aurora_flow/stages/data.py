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
  relevant time constant;
- ``stabilizer_radius`` (stabilized experiments only): ρ(A_d − B_d K) of the sampled loop
  linearized at the trim ≤ 1 + 1e-9 (marginal modes such as a free base allowed): a gain that
  is stable in continuous time can still destabilize the loop sampled at Ts.

With ``stabilizer`` the experiments run in closed loop under the system's own stabilizer
(:class:`~aurora_flow.contracts.ExperimentFeedback`, for models unstable about their trim): the
excitation is a reference R of peak ``reference_amplitude``, recorded with the trajectory, and
U is the input the plant received. The ROM stage replays the same loop.

A failed check (with ``quality.enforce``) is a :class:`~aurora_flow.contracts.StageFailure`
naming the check and its value — the Code stage feeds it back as judge feedback.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.sparse as sp

from aurora_flow.algorithms.discretization import zoh
from aurora_flow.algorithms.metrics import spectral_radius
from aurora_flow.algorithms.simulation import simulate
from aurora_flow.algorithms.training_runs import closed_loop_run
from aurora_flow.contracts import (
    Check,
    Dataset,
    ExperimentFeedback,
    LinearSystem,
    NonlinearSystem,
    StageFailure,
    System,
    Trajectory,
)
from aurora_flow.graph import StageOutput
from aurora_flow.stages import plant
from aurora_flow.stages._common import plugin_and_params

#: ρ tolerance of ``stabilizer_radius``: integrators the stabilizer does not act on (a free base) sit at 1
STABILIZER_MARGIN = 1e-9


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
    stepper = plant.stepper(system, Ts, config.get("simulation_method", "auto"))
    x0 = plant.initial_state(system)
    feedback = experiment_feedback(system, config.get("stabilizer"), Ts)
    amplitude = (input_amplitude(system, config["amplitude"]) if feedback is None
                 else np.full(system.m, float(config["stabilizer"]["reference_amplitude"])))
    max_snapshots = None if config["max_snapshots"] == "all" else int(config["max_snapshots"])

    experiments = []
    n_validation = int(config.get("validation_experiments", 1))
    seeds = [config["seed"], *(config["validation_seed"] + i for i in range(n_validation))]
    for seed in seeds:
        signal = plugin.generate(params, system.m, n_steps, Ts, seed, amplitude)
        stepper.reset()
        if feedback is None:
            R, U = None, signal.U
            X = simulate(stepper, x0, U).T  # N × (K+1)
        else:
            R = signal.U
            X, U = closed_loop_run(stepper.step, x0, R, feedback)
        U_ext = np.vstack([U, U[-1:]])
        Y_clean = system.output(X)
        if isinstance(system, LinearSystem):
            Y_clean = Y_clean + U_ext @ system.dense_D().T
        rng = np.random.default_rng(seed + 7919)
        rms = np.sqrt(np.mean(Y_clean**2, axis=0))
        noise = rng.standard_normal(Y_clean.shape) * (config["noise_std"] * rms)
        t = np.arange(n_steps + 1) * Ts
        experiments.append((Trajectory(t, U, _subsample(X, max_snapshots), Y_clean + noise, R), noise, Y_clean))

    (train, noise, y_clean), (validation, _, _), *more = experiments
    checks = quality_checks(train, noise, y_clean, Ts, system, config["quality"])
    if feedback is not None:
        checks.append(stabilizer_check(system, feedback, x0, Ts))
    dataset = Dataset(train, validation, Ts, config["excitation"]["plugin"], tuple(checks), config["noise_std"],
                      tuple(trajectory for trajectory, _, _ in more), feedback)
    quality = config["quality"]
    if quality.get("enforce", True) and not all(c.passed for c in checks):
        raise StageFailure("data", "data-quality check failed", checks)
    report = {
        "excitation": config["excitation"]["plugin"],
        "sample_time": Ts,
        "n_steps": n_steps,
        "n_snapshots": int(train.X.shape[1]),
        "validation_experiments": len(dataset.validations),
        "stabilizer": None if feedback is None else feedback.description,
        "checks": [c.to_dict() for c in checks],
    }
    return StageOutput(dataset, report)


def experiment_feedback(system: System, stabilizer: Mapping[str, Any] | None, Ts: float) -> ExperimentFeedback | None:
    """The system's stabilizer for ``data.stabilizer`` (None: open-loop experiments)."""
    if stabilizer is None:
        return None
    if not isinstance(system, NonlinearSystem):
        raise ValueError(f"data.stabilizer: system {system.metadata.name!r} is linear; its experiments run open loop")
    try:
        return system.experiment_feedback(float(stabilizer["bandwidth_hz"]), float(stabilizer["damping_ratio"]), Ts)
    except NotImplementedError as exc:
        raise ValueError(f"data.stabilizer: {exc}") from None


def stabilizer_check(system: NonlinearSystem, feedback: ExperimentFeedback, x0: np.ndarray, Ts: float) -> Check:
    """ρ of the ZOH-sampled loop x_{k+1} = (A_d − B_d K) x_k linearized at the trim (module docstring)."""
    A = system.jacobian(x0, np.zeros(system.m))
    B = system.input_jacobian(x0, np.zeros(system.m))
    Ad, Bd = zoh(A.toarray() if sp.issparse(A) else np.asarray(A),
                 B.toarray() if sp.issparse(B) else np.asarray(B), Ts)
    rho = spectral_radius(Ad - Bd @ feedback.K)
    return Check.compare("stabilizer_radius", rho, 1.0 + STABILIZER_MARGIN, "<=",
                         f"sampled loop at the trim under {feedback.description}; above 1: lower "
                         "data.stabilizer.bandwidth_hz or the sample time")


def _subsample(X: np.ndarray, max_columns: int | None) -> np.ndarray:
    if max_columns is None or X.shape[1] <= max_columns:
        return X
    idx = np.unique(np.linspace(0, X.shape[1] - 1, max_columns).round().astype(int))
    return X[:, idx]


def snapshot_singular_values(X: np.ndarray) -> np.ndarray:
    """σ(X), descending, as √λ of the smaller Gram matrix (XXᵀ or XᵀX): one GEMM and a symmetric
    eigensolve, about 3× faster than the SVD at N ≈ 1400, T ≈ 3000. Accurate to round-off for
    σ_i/σ₁ ≫ √ε ≈ 1e-8; the condition check reads σ_r/σ₁ ≥ 1/√condition_max, far above it."""
    G = X @ X.T if X.shape[0] <= X.shape[1] else X.T @ X
    return np.sqrt(np.clip(np.linalg.eigvalsh(G)[::-1], 0.0, None))


def quality_checks(
    train: Trajectory, noise: np.ndarray, y_clean: np.ndarray, Ts: float, system: System, quality: Mapping[str, Any]
) -> list[Check]:
    """The Data Agent's three named checks (see module docstring)."""
    noise_power = float(np.sum(noise**2))
    snr = math.inf if noise_power == 0.0 else 10.0 * math.log10(float(np.sum(y_clean**2)) / noise_power)
    checks = [Check.compare("snr_db", snr, quality["snr_db_min"], ">", "output signal-to-noise ratio")]

    s = snapshot_singular_values(train.X)
    energy = np.cumsum(s**2) / max(float(np.sum(s**2)), np.finfo(float).tiny)
    r = int(np.searchsorted(energy, 0.995) + 1) if s[0] > 0 else 0
    kappa = math.inf if r == 0 or s[r - 1] == 0 else float((s[0] / s[r - 1]) ** 2)
    checks.append(Check.compare("snapshot_condition", kappa, quality["condition_max"], "<",
                                f"κ(X_rᵀX_r) = (σ₁/σ_r)² of the snapshots in the r = {r} modes holding 99.5 % energy"))

    f_max = 1.0 / (2.0 * math.pi * system.metadata.fastest_time_constant)
    checks.append(Check.compare("sampling_factor", (1.0 / Ts) / f_max, quality["sampling_factor_min"], ">=",
                                f"f_s / f_max with f_max = {f_max:.4g} Hz"))
    return checks
