"""ROM stage (the paper's ROM Agent): build the reduced model and validate it.

Named checks, thresholds from ``rom.validation`` (paper defaults, Sec. 3.1; docs/readings.md §1-2):

- ``spectral_radius``: ρ(A_d) below 0.98, or the sample-time-consistent equivalent
  (:func:`~aurora_flow.algorithms.stability.consistent_radius_bound` with the full model's
  slowest rate 1/τ_dom); the detail says which bound was used and why;
- ``l2_error``: ε_L2 = ‖Y_val − Ŷ_r‖_F / ‖Y_val‖_F on the validation experiment (another
  excitation seed), ROM simulated from r₀ = 0 with the same inputs; < 0.05;
- ``hinf_relative`` (and ``hinf_absolute``, reported): sup_ω σ̄(G − G_r) on a log grid from
  0.01/τ_dom to the Nyquist frequency, relative to sup_ω σ̄(G); < 0.1;
- ``pole_error``: ε_λ = max over the min(r, 5) slowest full-model poles of the relative
  distance to the nearest ROM pole (reported; threshold ``pole_error_max``);
- ``energy``: captured snapshot energy when the method reports one; > 0.99.

A nonlinear ROM (or any ROM of a nonlinear model) gets the checks the paper states for
nonlinear ROMs instead:

- ``nrmse``: the worst output prediction NRMSE ‖Y − Ŷ‖_F / ‖Y − Ȳ‖_F over the validation
  experiments (``data.validation_experiments``, not used for training), ROM from r₀ = Ψᵀx₀
  with the recorded inputs; < ``nrmse_max`` (0.05). A stabilized experiment is predicted in
  its own loop, u_k = sat(w_k − K (x̂_k − x̄)) with x̂ the ROM's lifted state: on a plant
  unstable about its trim an open-loop replay measures the instability's growth e^{λt}, not
  the model's error;
- ``spectral_radius``: of the ROM linearized at the last training state (the paper's proxy);
- ``linearization_error``: the ROM's Jacobian against the projected full-order Jacobian
  Ψᵀ(∂f/∂x)Φ at the lifted state, relative Frobenius error < ``linearization_error_max``;
- ``energy`` as above.

With ``validation.enforce`` a failed check is a :class:`StageFailure`; otherwise the checks
are reported and the ROM is passed on.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from aurora_flow.algorithms.frequency import discrete_frequency_response, frequency_response, grid_hinf_error, log_grid
from aurora_flow.algorithms.metrics import continuous_eigenvalues, spectral_radius
from aurora_flow.algorithms.stability import consistent_radius_bound
from aurora_flow.contracts import (
    Check,
    Dataset,
    ExperimentFeedback,
    LinearROM,
    LinearSystem,
    NonlinearSystem,
    ReducedModel,
    StageFailure,
    System,
    Trajectory,
)
from aurora_flow.graph import StageOutput
from aurora_flow.stages._common import plugin_and_params

N_FREQUENCIES = 120
N_POLES = 5


def run(config: Mapping[str, Any], inputs: Mapping[str, Any]) -> StageOutput:
    system: System = inputs["system"]
    data: Dataset = inputs["data"]
    plugin, params = plugin_and_params("rom_method", config, inputs)
    rom = plugin.reduce(system, data, params, data.sample_time)
    checks = validate(rom, system, data, config["validation"])
    if config["validation"].get("enforce") and not all(c.passed for c in checks):
        raise StageFailure("rom", f"{rom.method} ROM of order {rom.order} failed validation", checks)
    report: dict[str, Any] = {
        "method": rom.method,
        "order": rom.order,
        "sample_time": rom.sample_time,
        "validation": [c.to_dict() for c in checks],
    }
    for key, value in rom.info.items():
        report[key] = value.tolist() if isinstance(value, np.ndarray) else value
    return StageOutput(rom, report)


def validate(rom: ReducedModel, system: System, data: Dataset, limits: Mapping[str, Any]) -> list[Check]:
    """All ROM Agent checks (see module docstring): the linear set for a linear ROM of a linear
    model, the nonlinear set otherwise."""
    if not (isinstance(rom, LinearROM) and isinstance(system, LinearSystem)):
        return validate_nonlinear(rom, system, data, limits)
    meta = system.metadata
    Ts = rom.sample_time
    checks = []

    bound, reason = consistent_radius_bound(limits["spectral_radius_max"], Ts, 1.0 / meta.dominant_time_constant)
    checks.append(Check.compare("spectral_radius", spectral_radius(rom.Ad), bound, "<", reason))

    val = data.validation
    y_hat = simulate_rom(rom, val.U)
    y_meas = val.Y[: y_hat.shape[0]]
    denom = float(np.linalg.norm(y_meas))
    l2 = float(np.linalg.norm(y_meas - y_hat)) / denom if denom > 0 else math.inf
    checks.append(Check.compare("l2_error", l2, limits["l2_error_max"], "<", "relative output error on validation data"))

    w_max = math.pi / Ts
    w_min = min(0.01 / meta.dominant_time_constant, w_max / 1e4)
    omegas = log_grid(w_min, w_max * 0.999, N_FREQUENCIES)
    G = frequency_response(system.A, system.B, system.C, system.D, system.E, omegas)
    Gr = rom_frequency_response(rom, omegas)
    absolute, relative = grid_hinf_error(G, Gr)
    checks.append(Check.compare("hinf_relative", relative, limits["hinf_relative_max"], "<",
                                f"sup σ̄(G−G_r)/sup σ̄(G) on {N_FREQUENCIES} frequencies in [{w_min:.3g}, {w_max:.3g}] rad/s"))
    checks.append(Check("hinf_absolute", absolute, math.inf, True, "<", "sup σ̄(G−G_r), reported (absolute scale)"))

    checks.append(Check("pole_error", pole_matching_error(rom, system), limits.get("pole_error_max", math.inf),
                        True, "<", f"relative distance of the {N_POLES} slowest full-model poles to ROM poles (reported)"))
    if "energy" in rom.info:
        checks.append(Check.compare("energy", float(rom.info["energy"]), limits["energy_min"], ">", "captured snapshot energy"))
    return checks


def validate_nonlinear(rom: ReducedModel, system: System, data: Dataset, limits: Mapping[str, Any]) -> list[Check]:
    """The checks the paper states for nonlinear ROMs (see module docstring)."""
    Ts, meta = rom.sample_time, system.metadata
    checks = []
    errors = [prediction_nrmse(rom, trajectory, data.feedback) for trajectory in data.validations]
    worst = max(errors)
    loop = "open loop" if data.feedback is None else "in the experiments' stabilizing loop"
    checks.append(Check.compare("nrmse", worst, limits["nrmse_max"], "<",
                                f"worst of {len(errors)} validation experiments (mean {np.mean(errors):.3g}); "
                                f"NRMSE = ‖Y − Ŷ‖_F / ‖Y − mean Y‖_F, ROM from r₀ = Ψᵀx₀, {loop}"))
    r0 = rom.project(data.train.X[:, -1])
    u0 = np.zeros(system.m)
    lin = rom.linearize(r0, u0)
    bound, reason = consistent_radius_bound(limits["spectral_radius_max"], Ts, 1.0 / meta.dominant_time_constant)
    checks.append(Check.compare("spectral_radius", spectral_radius(lin.Ad), bound, "<",
                                f"of the ROM linearized at the last training state; {reason}"))
    if isinstance(system, NonlinearSystem) and rom.basis is not None and rom.left_basis is not None and lin.Ar.size:
        x0 = rom.lift(r0)
        J = system.jacobian(x0, u0)
        projected = rom.left_basis.T @ np.asarray(J @ rom.basis)
        rel = float(np.linalg.norm(lin.Ar - projected) / max(np.linalg.norm(projected), np.finfo(float).tiny))
        checks.append(Check.compare("linearization_error", rel, limits["linearization_error_max"], "<",
                                    "‖∂F_r/∂r − Ψᵀ (∂f/∂x) Φ‖_F / ‖Ψᵀ (∂f/∂x) Φ‖_F at the lifted last training state"))
    if "energy" in rom.info:
        checks.append(Check.compare("energy", float(rom.info["energy"]), limits["energy_min"], ">", "captured snapshot energy"))
    return checks


def prediction_nrmse(rom: ReducedModel, trajectory: Trajectory, feedback: ExperimentFeedback | None = None) -> float:
    """NRMSE of the ROM's output prediction over one experiment (inputs held, r₀ = Ψᵀx₀), in the
    experiment's stabilizing loop when it ran in one."""
    r = rom.project(trajectory.X[:, 0])
    Y_hat = np.empty_like(trajectory.Y)
    closed = feedback is not None and trajectory.R is not None
    for k, u in enumerate(feedback.feedforward(trajectory.R) if closed else trajectory.U):
        Y_hat[k] = rom.output(r)
        r = rom.step(r, feedback.input(u, rom.lift(r)) if closed else u)
    Y_hat[-1] = rom.output(r)
    Y = trajectory.Y
    spread = float(np.linalg.norm(Y - Y.mean(axis=0)))
    return float(np.linalg.norm(Y - Y_hat)) / spread if spread > 0 else math.inf


def simulate_rom(rom: LinearROM, U: np.ndarray) -> np.ndarray:
    """Outputs ŷ_k = C_r r_k + D_r u_k of the discrete ROM from r₀ = 0 (K+1 samples; u held last)."""
    r = np.zeros(rom.order)
    Y = np.empty((U.shape[0] + 1, rom.Cr.shape[0]))
    for k in range(U.shape[0]):
        Y[k] = rom.Cr @ r + rom.Dr @ U[k]
        r = rom.Ad @ r + rom.Bd @ U[k]
    Y[-1] = rom.Cr @ r + rom.Dr @ U[-1]
    return Y


def rom_frequency_response(rom: LinearROM, omegas: np.ndarray) -> np.ndarray:
    """Continuous G_r(jω) when the ROM has continuous operators, else the discrete response."""
    if rom.Ar is not None and rom.Ar.size:
        return frequency_response(rom.Ar, rom.Br, rom.Cr, rom.Dr, rom.Er, omegas)
    return discrete_frequency_response(rom.Ad, rom.Bd, rom.Cr, rom.Dr, rom.sample_time, omegas)


def slowest_poles(system: LinearSystem, k: int) -> np.ndarray:
    """The k eigenvalues of (A, E) closest to the origin (shift-invert Arnoldi for large sparse)."""
    n = system.n
    if n <= 600 or not sp.issparse(system.A):
        A = system.A.toarray() if sp.issparse(system.A) else np.asarray(system.A)
        E = None if system.E is None else (system.E.toarray() if sp.issparse(system.E) else np.asarray(system.E))
        lam = sla.eigvals(A, E) if E is not None else np.linalg.eigvals(A)
    else:
        M = None if system.E is None else sp.csc_matrix(system.E)
        lam = spla.eigs(sp.csc_matrix(system.A), k=min(k + 2, n - 2), M=M, sigma=0.0, which="LM",
                        return_eigenvectors=False)
    lam = lam[np.isfinite(lam)]
    return lam[np.argsort(np.abs(lam))][:k]


def pole_matching_error(rom: LinearROM, system: LinearSystem) -> float:
    """ε_λ: max relative distance from the slowest full poles to their nearest ROM poles."""
    if rom.Ar is not None and rom.Ar.size:
        rom_poles = sla.eigvals(rom.Ar, rom.Er) if rom.Er is not None else np.linalg.eigvals(rom.Ar)
    else:
        rom_poles = continuous_eigenvalues(np.linalg.eigvals(rom.Ad), rom.sample_time)
    full = slowest_poles(system, min(rom.order, N_POLES))
    return float(max(np.min(np.abs(rom_poles - lam)) / abs(lam) for lam in full))
