"""Control stage (the paper's Control Agent): synthesize a controller on the ROM and verify it.

Named checks, thresholds from ``control.verification`` (paper Sec. 3.1; docs/readings.md §1):

- ``closed_loop_spectral_radius``: ρ(A_d − B_d K) below 0.98 or the sample-time-consistent
  equivalent (decay-rate margin relative to the full model's slowest rate 1/τ_dom);
- SISO (m = p = 1): ``gain_margin_db`` > 6 dB and ``phase_margin_deg`` > 30°;
- MIMO: ``sigma_min_return_difference`` = min_ω σ_min(I + L(e^{jωTs})) > 0.5, the loop L
  broken at the plant input on a log grid refined at the loop's resonances
  (both off with ``verification.robustness: false``).

- ``full_order_spectral_radius``: the observer-based controller closed around the *full-order*
  plant (E, A, B, C) sampled at Ts — states [x; ξ], x_{k+1} = Φ x_k + Γ u_k,
  ξ_{k+1} = A_K ξ_k + B_K y_k, u_k = C_K ξ_k + D_K y_k (``compensator_state_space`` of the
  controller, y_ref = 0, no saturation) — with the same sample-time-consistent bound. Φ, Γ are
  the exact ZOH for N ≤ 1500 (dense eigenvalues), else the Crank–Nicolson step (A-stable, so
  an O(Ts²) approximation of the ZOH loop) and ARPACK's largest-magnitude
  eigenvalues of the closed-loop operator (matrix-free). Threshold ρ < 1 (the true loop is
  asymptotically stable); the detail says whether it also meets the ROM-loop bound, which an
  open-loop mode slower than τ_dom that the controller cannot reach (CD player: Re λ = −0.024,
  modal weight 1e-7) legitimately misses. Skipped (reported, passed) for a
  controller without an output-feedback compensator (e.g. the oracle projection estimator).
- ``rom_closed_loop_excursion`` (a nonlinear ROM): the design run on its own ROM, tracking the
  training run's outputs, stays bounded (:func:`rom_loop_check`).

The expensive checks (margins / σ_min sweep, full-order loop) run side by side, each in a child
process under ``verification.time_limit`` seconds (:func:`~aurora_flow.algorithms.timelimit.start_with_time_limit`,
killed at the deadline); a run-away call is a failed check named after it with the detail
"time limit exceeded", never a hang.

A multi-rate cascade (``loop_period`` D > 1) offers its loop over D samples: the radius bound
is the one consistent with D·Ts, its margins are at its inner loop's command, and the full-order
check closes its inner law around the plant and holds the command over D samples.

Checks are picked by capability: the loop checks need a controller with a linear loop on its
ROM (:func:`~aurora_flow.contracts.has_linear_loop`; a nonlinear design offers its loop
linearized at the operating point, the paper's proxy for nonlinear ROMs); for a nonlinear
full-order model the full-order check runs on its linearization at the trim for u = 0.

With ``verification.enforce`` a failed check is a :class:`StageFailure`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from aurora_flow.algorithms.discretization import held_over
from aurora_flow.algorithms.frequency import discrete_frequency_response
from aurora_flow.algorithms.margins import frequency_grid, mimo_min_singular_value, siso_margins
from aurora_flow.algorithms.metrics import continuous_eigenvalues, j_track, spectral_radius
from aurora_flow.algorithms.simulation import DenseZOHStepper, make_stepper
from aurora_flow.algorithms.stability import consistent_radius_bound
from aurora_flow.algorithms.timelimit import PendingCall, TimeLimitExceeded, start_with_time_limit
from aurora_flow.contracts import (
    Check,
    Controller,
    Dataset,
    Diverged,
    LinearROM,
    LinearSystem,
    NonlinearSystem,
    ReducedModel,
    StageFailure,
    System,
    has_linear_loop,
    loop_sample_time,
)
from aurora_flow.graph import StageOutput
from aurora_flow.stages._common import plugin_and_params
from aurora_flow.stages.plant import initial_state

DENSE_LIMIT = 1500


def run(config: Mapping[str, Any], inputs: Mapping[str, Any]) -> StageOutput:
    rom: ReducedModel = inputs["rom"]
    data: Dataset = inputs["data"]
    system: System = inputs["system"]
    plugin, params = plugin_and_params("controller", config, inputs)
    controller = plugin.design(rom, data, system.metadata, params)
    checks = verify(controller, rom, system, config["verification"])
    if not isinstance(rom, LinearROM) and config["verification"].get("rom_loop", True):
        checks.append(rom_loop_check(controller, rom, data, system.metadata,
                                     float(config["verification"].get("rom_loop_excursion_max", 10.0))))
    if config["verification"].get("enforce") and not all(c.passed for c in checks):
        raise StageFailure("control", f"{controller.name} failed verification", checks)
    report = {"controller": controller.name, **controller.summary(), "verification": [c.to_dict() for c in checks]}
    return StageOutput(controller, report)


def verify(controller: Controller, rom: ReducedModel, system: System, limits: Mapping[str, Any]) -> list[Check]:
    """The Control Agent's checks (see module docstring), by the controller's capabilities."""
    Ts = loop_sample_time(controller)  # the step of the loop matrices (a cascade's: its outer period)
    bound, reason = consistent_radius_bound(limits["spectral_radius_max"], Ts, 1.0 / system.metadata.dominant_time_constant)
    if not has_linear_loop(controller):
        return [Check("closed_loop_spectral_radius", math.nan, bound, False, "<",
                      f"controller {controller.name!r} offers no linear loop (closed_loop_matrix, loop_state_space): "
                      "nothing to verify it with")]
    if isinstance(system, NonlinearSystem):  # the paper's proxy: the loop linearized at the operating point
        x_bar = initial_state(system)
        system = system.linearize(x_bar, np.zeros(system.m))
        reason += "; full-order model linearized at its trim for u = 0"
    seconds = float(limits.get("time_limit", 120.0))
    calls = []  # the expensive checks: prepared here (plugin code), then run side by side
    if limits.get("robustness", True):
        calls.append(robustness_call(controller, system, limits))
    if limits.get("full_order", True):
        calls.append(full_order_call(controller, rom, system, bound))
    started: list[PendingCall | None] = []
    collected = 0
    try:
        for call in calls:
            started.append(None if call.fn is None
                           else start_with_time_limit(call.fn, *call.args, seconds=seconds, **call.kwargs))
        Acl = controller.closed_loop_matrix()  # computed here while the children run
        checks = [Check.compare("closed_loop_spectral_radius", spectral_radius(Acl), bound, "<", reason)]
        for call, pending in zip(calls, started):
            collected += 1
            if pending is None:
                checks.extend(call.checks(None))
                continue
            try:
                checks.extend(call.checks(pending.result()))
            except TimeLimitExceeded:
                checks.extend(call.timed_out(seconds))
    except BaseException:  # no child outlives a failed verification
        for pending in started[collected:]:
            if pending is not None:
                pending.cancel()
        raise
    return checks


@dataclass(frozen=True)
class VerificationCall:
    """An expensive check run in a child process: ``fn(*args, **kwargs)``, its result turned into
    checks by ``checks`` (``fn`` None: nothing to run, ``checks(None)`` says why), and the checks
    of a call stopped at its time limit by ``timed_out``."""

    fn: Callable[..., Any] | None
    args: tuple
    kwargs: dict
    checks: Callable[[Any], list[Check]]
    timed_out: Callable[[float], list[Check]]


def full_order_call(controller: Controller, rom: ReducedModel, system: LinearSystem, bound: float) -> VerificationCall:
    """``full_order_spectral_radius`` of the controller's compensator around the full-order plant."""
    name = "full_order_spectral_radius"

    def timed_out(seconds: float) -> list[Check]:
        return [Check(name, math.nan, 1.0, False, "<", f"time limit exceeded ({seconds:g} s)")]

    compensator = getattr(controller, "compensator_state_space", None)
    if compensator is None or controller.needs_full_state:
        skipped = Check(name, math.nan, bound, True, "<",
                        "skipped: the controller has no output-feedback compensator (oracle state)")
        return VerificationCall(None, (), {}, lambda _: [skipped], timed_out)
    inner = controller.inner_loop() if controller.loop_period != 1 else None

    def checks(result: tuple[float, str]) -> list[Check]:
        rho, how = result
        meets = "meets" if rho < bound else "does not meet"
        return [Check.compare(name, rho, 1.0, "<",
                              f"{how}; {meets} the ROM-loop bound {bound:.8g} (modes the "
                              "controller cannot reach keep their open-loop rate)")]

    return VerificationCall(full_order_spectral_radius, (system, compensator(), rom.sample_time),
                            {"inner": inner, "period": controller.loop_period}, checks, timed_out)


def rom_loop_check(controller: Controller, rom: ReducedModel, data: Dataset, metadata: Any,
                   bound: float) -> Check:
    """``rom_closed_loop_excursion`` (a nonlinear ROM): the design closed around its own ROM,
    r⁺ = rom.step(r, u), y = rom.output(r), from the training run's initial state, tracks that
    run's outputs (a trajectory the plant was seen to follow), inputs clipped to the limits. Value:
    max_k ‖y_k − y_0‖∞ / max_k ‖y_ref,k − y_0‖∞ (∞ when the loop leaves the finite numbers), below
    ``bound``; the detail gives its J_track. Why: the loop checks linearize at one operating point,
    and a nonlinear ROM's loop can diverge away from it; this one runs the law itself."""
    name = "rom_closed_loop_excursion"
    if controller.needs_full_state:
        return Check(name, math.nan, bound, True, "<", "skipped: the controller reads the full state (oracle)")
    run = data.train
    K, Ts = run.U.shape[0], rom.sample_time
    Y_ref = np.asarray(run.Y[:K], dtype=float)
    x0 = np.asarray(run.X[:, 0], dtype=float)
    r = np.asarray(rom.project(x0), dtype=float)
    policy = controller.policy()
    policy.reset(np.asarray(rom.output(r), dtype=float), x0)
    bounds = metadata.input_bounds()
    Y = np.full_like(Y_ref, np.inf)
    with np.errstate(all="ignore"):
        for k in range(K):
            y = np.asarray(rom.output(r), dtype=float)
            if not np.all(np.isfinite(y)):
                break
            Y[k] = y
            try:
                u = np.asarray(policy.step(y, Y_ref[k], t=k * Ts), dtype=float)
            except Diverged:
                break
            if bounds is not None:
                u = np.minimum(np.maximum(u, bounds[0]), bounds[1])
            r = np.asarray(rom.step(r, u), dtype=float)
    excursion = float(np.abs(Y_ref - Y_ref[0]).max())
    value = float(np.abs(Y - Y_ref[0]).max()) / max(excursion, 1e-300)
    finite = bool(np.isfinite(Y).all())
    j = j_track(Ts * np.arange(K), Y - Y_ref[0], Y_ref - Y_ref[0], t_trans=0.0) if finite else math.inf
    return Check.compare(name, value if finite else math.inf, bound, "<",
                         f"{K} samples of the training run's outputs tracked on the ROM; J_track {j:.3g} %")


def robustness_call(controller: Controller, system: System, limits: Mapping[str, Any]) -> VerificationCall:
    """SISO: ``gain_margin_db``, ``phase_margin_deg``; MIMO: ``sigma_min_return_difference``."""
    AL, BL, CL, DL = controller.loop_state_space()
    siso = BL.shape[1] == 1 and CL.shape[0] == 1 and system.p == 1
    names = ["gain_margin_db", "phase_margin_deg"] if siso else ["sigma_min_return_difference"]

    def checks(result: tuple[list[float], str]) -> list[Check]:
        values, detail = result
        if siso:
            return [Check.compare("gain_margin_db", values[0], limits["gain_margin_db_min"], ">", detail),
                    Check.compare("phase_margin_deg", values[1], limits["phase_margin_deg_min"], ">", detail)]
        return [Check.compare("sigma_min_return_difference", values[0], limits["sigma_min_min"], ">", detail)]

    def timed_out(seconds: float) -> list[Check]:
        return checks(([math.nan] * len(names), f"time limit exceeded ({seconds:g} s)"))

    return VerificationCall(robustness_measures, (AL, BL, CL, DL, loop_sample_time(controller), siso), {},
                            checks, timed_out)


def robustness_measures(AL: np.ndarray, BL: np.ndarray, CL: np.ndarray, DL: np.ndarray, Ts: float,
                        siso: bool) -> tuple[list[float], str]:
    """SISO: [gain margin dB, phase margin °]; MIMO: [min_ω σ_min(I + L)] on the loop's grid."""
    if siso:
        margins = siso_margins(AL, BL, CL, DL, Ts)
        return [margins.gain_margin_db, margins.phase_margin_deg], ""
    poles = continuous_eigenvalues(np.linalg.eigvals(AL), Ts)
    poles = poles[np.isfinite(poles) & (np.abs(poles) > 0)]
    omegas = frequency_grid(poles=poles if poles.size else None, Ts=Ts, w_min=None if poles.size else 1e-3 / Ts)
    L = discrete_frequency_response(AL, BL, CL, DL, Ts, omegas)
    return [mimo_min_singular_value(L)], f"min over {omegas.size} frequencies of σ_min(I + L)"


def full_order_spectral_radius(system: LinearSystem, compensator: tuple[np.ndarray, ...], Ts: float,
                               dense_limit: int = DENSE_LIMIT, *, inner: tuple[np.ndarray, np.ndarray] | None = None,
                               period: int = 1) -> tuple[float, str]:
    """Spectral radius of the full-order sampled closed loop (module docstring) and how it was computed.

    A cascade (``inner`` = (F_ref, F_y), ``period`` D): its inner law u = F_ref v − F_y y runs
    every sample Ts and the compensator, from y to the held command v, every D samples; the loop
    is then the plant closed by the inner law and held over D samples (its radius per D·Ts).
    Cost: dense O((N + n_ξ)³ + D N³) for N ≤ ``dense_limit``; else one sparse LU plus ARPACK
    iterations of D Crank–Nicolson steps and the compensator each."""
    AK, BK, CK, DK = (np.atleast_2d(np.asarray(M, dtype=float)) for M in compensator)
    stepper = make_stepper(system.A, system.B, Ts, E=system.E, method="zoh" if system.n <= dense_limit else "crank_nicolson")
    C = system.C
    n, nk = system.n, AK.shape[0]
    if isinstance(stepper, DenseZOHStepper):
        Cd = C.toarray() if sp.issparse(C) else np.asarray(C, dtype=float)
        Phi, Gam = stepper.Ad, stepper.Bd
        if inner is not None:
            F_ref, F_y = inner
            Phi, Gam = held_over(Phi - Gam @ F_y @ Cd, Gam @ F_ref, period)
        Acl = np.block([[Phi + Gam @ DK @ Cd, Gam @ CK], [BK @ Cd, AK]])
        held = f", inner law closed and held over {period} samples" if inner is not None else ""
        return float(np.max(np.abs(np.linalg.eigvals(Acl)))), f"dense eigenvalues of the N+{nk} ZOH closed loop{held}"

    def matvec(v: np.ndarray) -> np.ndarray:
        v = np.asarray(v).ravel()
        x, xi = v[:n], v[n:]
        y = np.asarray(C @ x).ravel()
        u = CK @ xi + DK @ y
        if inner is None:
            return np.concatenate([stepper.step(x, u), AK @ xi + BK @ y])
        F_ref, F_y = inner
        for _ in range(period):
            x = stepper.step(x, F_ref @ u - F_y @ np.asarray(C @ x).ravel())
        return np.concatenate([x, AK @ xi + BK @ y])

    op = spla.LinearOperator((n + nk, n + nk), matvec=matvec, dtype=float)
    vals = spla.eigs(op, k=6, which="LM", ncv=40, tol=1e-10, maxiter=5000, return_eigenvectors=False)
    return float(np.max(np.abs(vals))), f"ARPACK largest-magnitude eigenvalues of the N+{nk} Crank–Nicolson closed loop"
