"""A supervised evaluation scenario: what the evaluation stage runs when ``supervision.mode`` is
not ``none`` (and every fault-injection trial of ``aurora faults``).

Same plant, reference, noise, actuator limits and J_track window as the static evaluation
(:mod:`aurora_flow.stages.evaluation`), but the loop is :class:`~aurora_flow.supervision.runtime.SupervisedLoop`
with the pipeline's artifacts and node definitions (config ``supervision.upstream``), so
responses re-run subgraphs through the engine with the pipeline cache (runtime config
``supervision_cache_dir``, not fingerprinted).

Monitoring starts once the loop has settled: ``supervision.settle_time_constants`` (default 6)
closed-loop time constants τ_cl of the ROM loop after the reference starts (at most a quarter of
a scenario's run), so the classifier calibrates τ on settled windows. At 2 τ_cl (the first
default) the CD player expert's calibration windows still held its step transient (ē_w 0.31 →
0.04 over the first 12 windows, τ = 0.41 against a settled ē_w of 0.035).
A fault trial (config ``fault``: category, seed, magnitude, …) fixes its own horizon: monitoring
starts after ``settle_time_constants`` (the fault option, else the supervision setting); the
classifier calibrates τ on ``calibration_windows`` healthy windows (a regulation loop, y_ref ≡ 0,
first spends as many on the output scale of ē_w, its healthy RMS output, :func:`_healthy_levels`
sizes the injections on it); the fault starts two hops later and the run continues ``post_windows`` hops (default 150). Windows are W
monitoring samples of ``stride`` control steps (:func:`~aurora_flow.supervision.runtime.monitor_stride`).
``reference_period_windows`` replaces the reference by a square wave of that period (in windows).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from aurora_flow.algorithms.closed_loop import ClosedLoopResult
from aurora_flow.algorithms.metrics import closed_loop_time_constant
from aurora_flow.contracts import (
    Controller,
    ReducedModel,
    StageFailure,
    System,
    has_linear_loop,
    loop_sample_time,
)
from aurora_flow.graph import StageOutput
from aurora_flow.spec import SupervisionSpec
from aurora_flow.stages import runner
from aurora_flow.stages.changes import parameter_scales
from aurora_flow.stages.control import verify  # the Control Agent's margin checks of the deployed design
from aurora_flow.stages.evaluation import MAX_PLOT_SAMPLES, ScenarioResult, change_record, change_times, scenario_score
from aurora_flow.supervision import categories
from aurora_flow.supervision import faults as fault_mod
from aurora_flow.supervision.classifier import SupervisorThresholds
from aurora_flow.supervision.estimation import adaptable
from aurora_flow.supervision.plan import FaultPlan
from aurora_flow.supervision.responses import Redesigner, margins_ok
from aurora_flow.supervision.runtime import (
    LoopSettings,
    SupervisedLoop,
    first_decisive,
    monitor_start_step,
    monitor_stride,
    recovery,
    window_series,
)


@dataclass(frozen=True)
class SupervisedScenarioResult(ScenarioResult):
    """ScenarioResult plus the per-window monitored metrics and the event steps (for plots)."""

    series: Mapping[str, Any] = field(default_factory=dict)
    triggers: tuple[float, ...] = ()
    deployments: tuple[float, ...] = ()
    #: what each trigger diagnosed (C1, C2, C3, instability) and which design each deployment brought
    trigger_labels: tuple[str, ...] = ()
    deployment_labels: tuple[str, ...] = ()


def _schedule_parameter(settings: LoopSettings, scenario: Mapping[str, Any], fault: Mapping[str, Any] | None,
                        system: System) -> str | None:
    if settings.gs_parameter:
        return settings.gs_parameter
    if fault and fault.get("parameter"):
        return fault["parameter"]
    changed = parameter_scales(scenario.get("perturbation"))
    if changed:
        return next(iter(changed))
    return system.parameters[0].name if system.parameters else None


def run(config: Mapping[str, Any], inputs: Mapping[str, Any]) -> StageOutput:
    system: System = inputs["system"]
    controller: Controller = inputs["control"]
    rom: ReducedModel = inputs["rom"]
    mode = config["supervision"]["mode"]
    if mode == "rls" and not adaptable(rom):
        raise StageFailure("evaluation", f"supervision.mode: rls needs a ROM with a projection basis that is linear in "
                                         f"its operators (a linear ROM, EDMDc with propagation relift) or in its "
                                         f"physical parameters (second_order_galerkin); ROM {rom.method!r} of system "
                                         f"{system.metadata.name!r} is not (use mode aurora, gain_scheduled or none)")
    if not has_linear_loop(controller):
        raise StageFailure("evaluation", f"online supervision needs the deployed design's closed loop on the ROM "
                                         f"(its time constants size the windows; Theorem 1's dwell compares loops): "
                                         f"controller {controller.name!r} has none")
    if getattr(controller, "loop_period", 1) != 1:
        raise StageFailure("evaluation", f"online supervision compares loops sample by sample (Theorem 1's dwell, "
                                         f"the window residuals); controller {controller.name!r} is a multi-rate "
                                         f"cascade whose loop is over {controller.loop_period} samples: not supported")
    upstream = config["supervision"]["upstream"]
    spec = SupervisionSpec.model_validate({k: v for k, v in config["supervision"].items()
                                           if k not in ("upstream", "pipeline")})
    scenario = config["scenario"]
    fault = config.get("fault")
    Ts = controller.sample_time
    stride = monitor_stride(controller, Ts, spec.window, spec.stride, spec.window_time_constants)
    # ``respond: false`` (a fault trial's option): diagnose only (the threshold sweep replays the windows)
    sup = LoopSettings.model_validate(spec.model_dump(exclude={"stride", "thresholds", "tau"}) | {
        "thresholds": spec.threshold_overrides(), "stride": stride, "respond": bool((fault or {}).get("respond", True))})
    W = sup.window * stride  # control steps per window
    hop = max(1, int(round(sup.window * (1.0 - sup.overlap)))) * stride
    ref_spec = scenario.get("reference") or config["reference"]

    regulation = not np.any(np.asarray(ref_spec["amplitude"], dtype=float))
    if fault and fault.get("reference_period_windows"):  # a persistently exciting reference for the trial
        ref_spec = {**ref_spec, "kind": "square", "period": float(fault["reference_period_windows"]) * W * Ts}
    # windows before τ exists: a regulation loop spends its first calibration windows on the output scale of ē_w
    calib = (2 if regulation else 1) * sup.thresholds.calibration_windows
    settle = sup.settle_time_constants
    if fault:
        start = monitor_start_step(controller, ref_spec["start"], Ts, 2**62, sup.monitor_start,
                                   time_constants=float(fault.get("settle_time_constants", settle)))
        onset = start + W + (calib + 2) * hop
        horizon: int | None = onset + int(fault.get("post_windows", 150)) * hop
    else:
        onset = horizon = None
    signals = runner.scenario_signals(config, system, Ts, n_steps=horizon, reference=ref_spec,
                                      noise_seed=[scenario["seed"], int(fault.get("seed", 0)) if fault else 0])
    n_steps, duration, plant, Y_ref = signals.n_steps, signals.duration, signals.plant, signals.Y_ref
    u_max = signals.u_max
    if not fault:
        start = monitor_start_step(controller, ref_spec["start"], Ts, n_steps, sup.monitor_start,
                                   time_constants=settle)
    plan = None
    ramp: dict[str, Any] | None = None
    shift: dict[str, Any] | None = None
    if fault:
        trials = categories.FAULT_TRIALS.get(fault["category"], ())
        shifted = "C3" in trials and fault_mod.c3_injection(fault, u_max) == "reference_shift"
        # C1's forcing and C3's reference shift are sized on the healthy loop over the whole
        # trial: one simulation, whose first `onset` steps are the healthy loop read here
        needs_whole = "C1" in trials or shifted
        healthy_X: list[np.ndarray] = []
        run_h, x_rms = _simulate(signals, controller, start, n_steps if needs_whole else onset,
                                 snapshots=(stride, healthy_X), until=onset)
        healthy = (_prefix(run_h, onset), x_rms)
        level, peak, gain = _healthy_levels(healthy, start)
        tau_hat, e_healthy, e_scale = _healthy_errors(sup.thresholds, healthy, Y_ref, signals.noise, start, W, hop,
                                                         regulation)
        tolerances = {"noise_level": sup.snapshot_noise, "rtol": sup.rank_rtol}
        H = fault_mod.healthy_directions(rom, np.array(healthy_X).T if healthy_X else None, **tolerances)
        sized = shift = None
        if "C2" in categories.FAULT_TRIALS.get(fault["category"], ()) and fault.get("ramp_per_window") is None:
            theta_thr = math.radians(sup.thresholds.theta_thr_deg)
            in_span = (fault_mod.angle_reference(rom, H), stride, theta_thr, tolerances)
            ramp = _size_ramp(fault, signals, controller, start, onset, W, hop, tau_hat, e_scale, in_span)
            sized = (ramp["parameter"], ramp["rate"], ramp["end_scale"] if ramp["degrades"] else None)
        full_run = run_h if needs_whole else None
        if shifted:
            shift = _size_reference_shift(fault, signals, controller, start, onset, W, hop,
                                          (tau_hat, sup.thresholds.e_hi), e_scale, healthy=full_run)
        plan = categories.build_plan(fault, system=plant, rom=rom, controller=controller, Ts=Ts, n_steps=n_steps,
                                    onset=onset, window=W, Y_ref=Y_ref, u_max=u_max,
                                    output_scale=level if regulation else None, simulation=signals.simulation,
                                    healthy_input_peak=peak, healthy_gain=gain, ramp=sized,
                                    tau_estimate=tau_hat, healthy_e_bar=e_healthy, healthy_outside=H,
                                    reference_shift=None if shift is None else (shift["omega"], shift["relative"]))
        if plan.W is not None:
            plan = _size_forcing(fault, plan, signals, controller, start, W, hop, tau_hat, e_scale, healthy=full_run)

    redesigner = Redesigner(upstream, inputs, cache_dir=config.get("supervision_cache_dir"),
                            pipeline_name=config["supervision"].get("pipeline", "pipeline"))
    checks = redesigner.deployed_checks()
    if checks is None:
        ctrl_cfg = upstream["control"]["config"]
        limits_cfg = dict(ctrl_cfg.get("verification", {})) | {"full_order": False}
        checks = [c.to_dict() for c in verify(controller, rom, system, limits_cfg)]
    initial_margins = margins_ok(checks)
    try:
        loop = SupervisedLoop(plant, redesigner, redesigner.initial(initial_margins), sup, Ts=Ts, u_min=signals.u_min,
                              u_max=signals.u_max, monitor_start=start, fault=plan,
                              schedule_parameter=_schedule_parameter(sup, scenario, fault, system))
        outcome = loop.run(signals)
    finally:
        redesigner.close()
    res = outcome.loop
    if fault:
        t_trans = onset * Ts
    else:  # as the static evaluation: 2 τ_dom of the initial ROM closed loop after the reference starts
        t_trans = min(ref_spec["start"] + 2.0 * closed_loop_time_constant(controller.closed_loop_matrix(),
                                                                           loop_sample_time(controller)),
                      0.5 * duration)
    if regulation and signals.disturbance is not None and res.stable and not fault:
        j = runner.regulation_score(signals, res, t_trans)
    else:
        try:  # the static evaluation's score: excursions from the trim output (a robot's pose)
            j = scenario_score(signals, res, t_trans, regulation=False)
        except ValueError:  # zero reference and no disturbance: J_track is undefined
            j = math.nan

    series = window_series(outcome.metrics, outcome.diagnoses)
    decisive = [e for e in outcome.events if e.diagnosis in (*categories.CATEGORIES, "instability", "degradation")]
    triggers = tuple(e.step * Ts for e in decisive)
    step = max(1, n_steps // MAX_PLOT_SAMPLES)
    artifact = SupervisedScenarioResult(scenario["name"], res.t[::step], res.Y[::step], res.Y_ref[::step],
                                        res.U[::step], j, res.stable, change_times(signals),
                                        series=series | {"Ts": Ts, "tau": outcome.tau},
                                        triggers=triggers, deployments=tuple(k * Ts for k in outcome.deployments),
                                        trigger_labels=tuple(e.diagnosis for e in decisive),
                                        deployment_labels=tuple(outcome.designs_deployed))
    report: dict[str, Any] = {
        "name": scenario["name"],
        "perturbation": dict(scenario["perturbation"]),
        "j_track": j if math.isfinite(j) else ("nan" if math.isnan(j) else "inf"),
        "stable": res.stable,
        "t_trans": t_trans,
        "duration": duration,
        "supervision": {
            "mode": sup.mode,
            "tau": outcome.tau,
            "tau_source": "calibrated" if sup.thresholds.tau is None else "specified",
            "monitor_start": start * Ts,
            "stride": stride,
            "window_seconds": W * Ts,
            "window_steps": W,
            "windows": len(outcome.metrics),
            "events": [e.to_dict() for e in outcome.events],
            "switches": outcome.switches,
            "responses": outcome.responses,
            "deployed": outcome.designs_deployed,
            "metrics": _summary(series),
        },
    }
    set_at = next((d.step * Ts for d in outcome.diagnoses if d.evidence.get("tau") is not None), None)
    report["supervision"]["tau_set_at"] = set_at
    if signals.change is not None:
        report["change"] = change_record(signals, res, t_trans, regulation=regulation and signals.disturbance is not None)
        onset_step = signals.change.onset
        after = [m.e_bar for m in outcome.metrics if m.step >= onset_step and math.isfinite(m.e_bar)]
        # did the change cross τ (Definition 1's trigger)? Known only once τ exists before it arrives
        report["change"]["peak_e_bar_over_tau"] = max(after) / outcome.tau if after and outcome.tau else None
        report["change"]["monitored_before"] = set_at is not None and set_at < onset_step * Ts
    if sup.mode == "aurora" and outcome.tau is None:  # Definition 1 never had a threshold to act on
        uncapped = monitor_start_step(controller, ref_spec["start"], Ts, 2**62, sup.monitor_start,
                                      time_constants=settle)
        needed = _calibration_horizon(uncapped, W + (calib - 1) * hop, capped=sup.monitor_start is None)
        report["supervision"]["warning"] = _uncalibrated(len(outcome.metrics), calib, needed * Ts)
        report["supervision"]["calibration_duration"] = needed * Ts  # the shortest run that sets τ
    if fault:
        first = first_decisive(outcome, onset)
        rec, n_rec = recovery(outcome, onset)
        later = [d.category for d in outcome.diagnoses if d.step >= onset and d.decisive]
        after = [m.e_bar for m in outcome.metrics if m.step >= onset and math.isfinite(m.e_bar)]
        e_peak = max(after) / outcome.tau if after and outcome.tau else None
        truth = categories.truth(fault["category"])
        # the injected loop: from the onset to the first decisive diagnosis (a response changes it)
        injected = [m for m in outcome.metrics if m.step >= onset and (first is None or m.step <= first.step)]
        unmet = ("τ was never calibrated" if outcome.tau is None
                 else categories.CATEGORIES[truth].premise_unmet(injected, sup.thresholds, outcome.tau))
        report["fault"] = {
            **{k: v for k, v in fault.items()},
            "onset": onset * Ts,
            "truth": truth,
            "predicted": first.category if first else "none",
            # did the injection meet its category's protocol premise (aurora_flow.supervision.protocol)?
            "valid": unmet is None,
            "invalid_reason": unmet,
            # did the injection degrade the loop at all (Definition 1's trigger ē_w > τ, any window)?
            "degraded": e_peak is not None and e_peak > 1.0,
            "peak_e_bar_over_tau": e_peak,
            "detected_after_windows": None if first is None else (first.step - onset) // hop,
            "decisive_sequence": later[:6],
            "recovered": rec,
            "recovery_windows": n_rec,
            "onset_step": onset,
            "margins_ok": initial_margins,
            "limit_factor": plan.limit_factor,
            "reference_factor": plan.reference_factor,
            "disturbance_factor": plan.disturbance_factor,
            "ramp": ramp,
            # C3: which injection, and the sized reference shift (None: the limit cut)
            "c3_injection": fault_mod.c3_injection(fault, u_max) if truth == "C3" else None,
            "reference_shift": shift,
            "ramp_steps": plan.ramp_steps,  # C2: the ramp holds after this many steps (None: to the end)
            # how many directions the healthy loop occupies outside span Φ (H; C1's forcing avoids them)
            "healthy_outside": None if H is None else int(H.shape[1]),
        }
    return StageOutput(artifact, report)


def _calibration_horizon(start: int, span: int, *, capped: bool) -> int:
    """The fewest steps n of a run whose calibration windows all close: n − start(n) ≥ span, with
    start(n) = min(start, n // 4) when the monitor start is derived (``capped``,
    :func:`~aurora_flow.supervision.runtime.monitor_start_step`) and ``start`` otherwise. The
    left side grows with n, so the answer is the smaller of start + span and the least n with
    n − n // 4 ≥ span."""
    if not capped:
        return start + span
    n = max(span, (4 * span) // 3 - 1)
    while n - n // 4 < span:
        n += 1
    return min(start + span, n)


def _uncalibrated(windows: int, needed: int, seconds: float) -> str:
    """The run result's note when the horizon ended before τ was calibrated: the supervisor
    watched but could never diagnose, so its J_track is the static design's by construction.
    ``seconds`` is rounded up (4 significant digits), so the duration it names suffices."""
    digits = 3 - math.floor(math.log10(seconds)) if seconds > 0 else 0
    up = math.ceil(seconds * 10.0**digits - 1e-9) / 10.0**digits  # not up by float noise alone
    return (f"supervision could not act: the run closed {windows} monitoring window(s) and calibrating τ takes "
            f"{needed}; an evaluation duration of at least {up:g} s calibrates τ (longer leaves windows to "
            "monitor), or set supervision.thresholds.tau")


def _summary(series: Mapping[str, list[Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key in ("e_bar", "rho_bar", "s_bar", "rho_hat", "theta_deg"):
        vals = [v for v in series[key] if v is not None]
        out[key] = {"min": min(vals), "max": max(vals), "mean": float(np.mean(vals)), "last": vals[-1]} if vals else None
    return out


def _simulate(signals: runner.ScenarioSignals, controller: Controller, start: int, steps: int,
              modifier: FaultPlan | None = None, snapshots: tuple[int, list[np.ndarray]] | None = None,
              until: int | None = None) -> tuple[ClosedLoopResult, float]:
    """The deployed controller on the scenario over [0, steps), without supervision (the
    runner, limits clipped); also RMS ‖x‖ over [start, until) (``until`` defaults to ``steps``).
    ``modifier``: a fault plan the runner applies as in the supervised run (a C2 probe's ramp).
    ``snapshots`` = (stride, list): the states x_k at start ≤ k < until, k ≡ 0 mod stride (the
    monitor's samples) are appended to the list. One closed-loop simulation of ``steps`` steps
    (plus one operator update per ramp step)."""
    x_sq = [0.0, 0]
    end = steps if until is None else until

    def watch(k: int, x: np.ndarray, *_: Any) -> None:
        if start <= k < end:
            x_sq[0] += float(x @ x)
            x_sq[1] += 1
            if snapshots is not None and k % snapshots[0] == 0:
                snapshots[1].append(np.array(x, dtype=float))

    res = runner.run(signals, controller.policy(), steps=steps, observers=(watch,), modifier=modifier,
                     oracle_state=controller.needs_full_state)
    return res, (math.sqrt(x_sq[0] / x_sq[1]) if x_sq[1] else 0.0)


def _prefix(res: ClosedLoopResult, steps: int) -> ClosedLoopResult:
    """The first ``steps`` steps of a run: the run that would have stopped there (the loop is
    causal), stable unless it diverged before."""
    return ClosedLoopResult(res.t[:steps], res.Y[:steps], res.Y_ref[:steps], res.U[:steps],
                            res.stable or res.steps > steps, min(res.steps, steps))


def _healthy_levels(healthy: tuple[ClosedLoopResult, float], start: int) -> tuple[float, np.ndarray, float]:
    """(RMS ‖y‖, max_k |u_k| per input, RMS ‖y‖ / RMS ‖x‖) of the healthy loop (:func:`_simulate`)
    over [start, onset): the output scale a regulation trial sizes its injections on (y_ref ≡ 0
    gives none), the input demand C3 sizes its shift on, and the output-to-state gain C1 matches
    its direction to."""
    res, x_rms = healthy
    Y, U = res.Y[start:res.steps], res.U[start:res.steps]
    level = float(np.sqrt(np.mean(np.sum(Y * Y, axis=1)))) if Y.size else 0.0
    if not (res.stable and level > 0 and x_rms > 0):
        raise ValueError("fault trial: the healthy loop has no output to size the injection on")
    return level, np.max(np.abs(U), axis=0), level / x_rms


def _window_errors(Y: np.ndarray, Y_ref: np.ndarray, start: int, window: int, hop: int, error_scale: float = 0.0,
                  rel_floor: float = 0.1) -> np.ndarray:
    """ē_w of the monitor's windows (window and hop in control steps) over the rows [start, len(Y)):
    per step ‖y_k − y_ref,k‖ / max(‖y_ref,k‖, rel_floor·max_{j≤k} ‖y_ref,j‖, error_scale), as
    :class:`~aurora_flow.supervision.monitor.WindowMonitor` takes it, averaged over the windows
    [end − window, end) that close every ``hop`` steps after the first. With window = W·M and
    hop = hop·M these are the monitor's strided windows; the two agree window by window
    (``tests/supervision/test_faults.py::test_offline_window_errors_equal_the_monitors_e_bar``)."""
    ref = np.linalg.norm(Y_ref[start : len(Y)], axis=1)
    if ref.size < window:
        return np.empty(0)
    den = np.maximum(np.maximum(ref, rel_floor * np.maximum.accumulate(ref)), error_scale)
    err = np.linalg.norm(Y[start:] - Y_ref[start : len(Y)], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        e = np.where(den > 0, err / den, np.nan)
    c = np.concatenate([[0.0], np.cumsum(np.nan_to_num(e, nan=0.0))])
    n = np.concatenate([[0], np.cumsum(np.isfinite(e))])
    ends = np.arange(window, e.size + 1, hop)
    cnt = n[ends] - n[ends - window]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(cnt > 0, (c[ends] - c[ends - window]) / np.maximum(cnt, 1), np.nan)


def _measured(res: ClosedLoopResult, noise: np.ndarray | None) -> np.ndarray:
    """The outputs the monitor sees: y + v over the simulated steps."""
    Y = res.Y[: res.steps]
    return Y if noise is None else Y + noise[: res.steps]


def _healthy_errors(thr: SupervisorThresholds, healthy: tuple[ClosedLoopResult, float], Y_ref: np.ndarray,
                    noise: np.ndarray | None, start: int, window: int, hop: int,
                    regulation: bool) -> tuple[float, float, float]:
    """(τ̂, median ē_w, ē_w's normalizer floor) of the healthy loop's windows: τ̂ is the
    classifier's calibration rule (tau_factor·q(ē_w), floored; or the configured τ) applied
    offline, ē_w as the monitor takes it — on the measured outputs (noise included) and, in a
    regulation loop, against their RMS (the floor; 0 otherwise)."""
    Y_h = _measured(healthy[0], noise)
    scale = float(np.sqrt(np.mean(np.sum(Y_h[start:] ** 2, axis=1)))) if regulation else 0.0
    e = _window_errors(Y_h, Y_ref, start, window, hop, scale)
    e = e[np.isfinite(e)]
    tau_hat = thr.tau or max(thr.tau_factor * float(np.quantile(e, thr.tau_quantile)), thr.tau_floor)
    return tau_hat, float(np.median(e)), scale


def _size_forcing(fault: Mapping[str, Any], plan: FaultPlan, signals: runner.ScenarioSignals, controller: Controller,
                  start: int, window: int, hop: int, tau_hat: float, scale: float, *,
                  healthy: ClosedLoopResult | None = None) -> FaultPlan:
    """The C1 forcing scaled by the least c ≥ 1 at which it degrades the loop as a C2 ramp does:
    ē_w (median of three windows, :func:`~aurora_flow.supervision.faults.first_degraded`)
    reaches (1 + 0.5·magnitude)·τ̂ after the onset. The peak-sized forcing of
    :func:`~aurora_flow.supervision.categories.build_plan` can leave a window mean below τ̂
    (Building, a regulation loop: peak ē_w 0.82–0.96·τ in half the C1 trials). The loop is linear,
    so the outputs are y_healthy + c·y_forced: one healthy simulation over the whole trial and one
    of the forcing alone, then a bisection on c (ē_w is evaluated from the two, no simulation).
    Input clipping breaks the superposition; the trial reports what it did. ``healthy``: that
    healthy simulation when the caller has it."""
    target = (1.0 + 0.5 * float(fault.get("magnitude", 1))) * tau_hat
    Y_ref, noise, onset = signals.Y_ref, signals.noise, plan.onset
    if healthy is None:
        healthy, _ = _simulate(signals, controller, start, signals.n_steps)
    forced = fault_mod.closed_loop_response(signals.plant, controller, plan.G, plan.W[onset:], controller.sample_time,
                                            signals.simulation)
    if not healthy.stable or forced is None:
        return plan
    Y_h = _measured(healthy, noise)
    Y_f = np.zeros_like(Y_h)
    Y_f[onset:] = forced
    windows = _window_errors(Y_h, Y_ref, start, window, hop, scale).size
    after = start + window + hop * np.arange(windows) > onset  # windows closing after the onset

    def degrades(c: float) -> bool:
        e = _window_errors(Y_h + c * Y_f, Y_ref, start, window, hop, scale)
        return fault_mod.first_degraded(e[after], target) is not None

    if degrades(1.0):
        return plan
    hi = 2.0
    while not degrades(hi):
        hi *= 2.0
        if hi > 1e15:  # the forcing does not reach the outputs
            return plan
    lo = 1.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if degrades(mid) else (mid, hi)
    return replace(plan, W=hi * plan.W)


def _size_reference_shift(fault: Mapping[str, Any], signals: runner.ScenarioSignals, controller: Controller,
                          start: int, onset: int, window: int, hop: int, levels: tuple[float, float],
                          scale: float, *, healthy: ClosedLoopResult | None = None) -> dict[str, Any]:
    """C3's reference shift (:func:`~aurora_flow.supervision.faults.inject_reference_shift`):
    the lowest frequency of :func:`~aurora_flow.supervision.faults.shift_frequencies` (from
    max(1/τ_cl, 2π/T_w)) at which ē_w (median of three windows) reaches
    (1 + 0.5·magnitude)·max(τ̂, e_hi) (``levels`` = (τ̂, e_hi)) at the full amplitude, then the
    least amplitude c·REFERENCE_SHIFT, c ≤ 1, that still reaches it (a bisection), so the
    magnitudes differ. The loop is linear, so its outputs are y_healthy + c·y_shift: one healthy
    simulation over the whole trial and, per frequency, one of the loop following the shift
    alone from rest. Where no frequency reaches the target, the one of the largest peak ē_w is
    taken at full amplitude and the trial reports that it did not degrade. Returns the sizing
    record for the report. ``healthy``: the healthy simulation when the caller has it."""
    target = (1.0 + 0.5 * float(fault.get("magnitude", 1))) * max(levels)
    Ts, n_steps, Y_ref = controller.sample_time, signals.n_steps, signals.Y_ref
    amplitude = fault_mod.shift_amplitudes(Y_ref, onset, int(fault.get("seed", 0)))
    if not np.any(amplitude):
        raise ValueError("C3 reference shift: the reference is zero before the onset (a regulation loop has no "
                         "reference to shift); declare actuator limits for the limit cut")
    if healthy is None:
        healthy, _ = _simulate(signals, controller, start, n_steps)
    if not healthy.stable:
        raise ValueError("C3 reference shift: the healthy loop diverges over the trial")
    Y_h = _measured(healthy, signals.noise)
    ends = start + window + hop * np.arange(_window_errors(Y_h, Y_ref, start, window, hop, scale).size)
    after = ends > onset
    omega0 = max(1.0 / closed_loop_time_constant(controller.closed_loop_matrix(), loop_sample_time(controller)),
                 2.0 * math.pi / (window * Ts))
    tried: list[dict[str, float]] = []

    def errors(c: float, offset: np.ndarray, Y_s: np.ndarray) -> np.ndarray:
        Y = Y_h.copy()
        Y[onset:] += c * Y_s
        return _window_errors(Y, Y_ref + c * offset, start, window, hop, scale)[after]

    for omega in fault_mod.shift_frequencies(omega0, Ts):
        offset = fault_mod.shift_profile(n_steps, onset, window, float(omega), Ts, amplitude, fault_mod.REFERENCE_SHIFT)
        Y_s = fault_mod.reference_response(signals.plant, controller, offset[onset:], Ts, signals.simulation)
        if Y_s is None:
            tried.append({"omega": float(omega), "peak_e_bar": math.inf})
            continue
        e = errors(1.0, offset, Y_s)
        tried.append({"omega": float(omega), "peak_e_bar": float(np.nanmax(e)) if e.size else math.nan})
        if fault_mod.first_degraded(e, target) is not None:
            break
    else:
        finite = [t for t in tried if math.isfinite(t["peak_e_bar"])]
        best = max(finite, key=lambda t: t["peak_e_bar"]) if finite else tried[0]
        return {"omega": best["omega"], "relative": fault_mod.REFERENCE_SHIFT, "target": target, "degrades": False,
                "omega0": omega0, "tried": tried}
    lo, hi = 0.0, 1.0  # the least amplitude (a fraction of REFERENCE_SHIFT) that still reaches the target
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if fault_mod.first_degraded(errors(mid, offset, Y_s), target) is not None else (mid, hi)
    return {"omega": float(omega), "relative": hi * fault_mod.REFERENCE_SHIFT, "target": target, "degrades": True,
            "omega0": omega0, "tried": tried}


def _size_ramp(fault: Mapping[str, Any], signals: runner.ScenarioSignals, controller: Controller, start: int,
               onset: int, window: int, hop: int, tau_hat: float, scale: float,
               in_span: tuple[np.ndarray | None, int, float, Mapping[str, float]]) -> dict[str, Any]:
    """The C2 ramp's parameter, rate and end scale s*
    (:func:`~aurora_flow.supervision.faults.inject_ramp`): per candidate parameter a probe ramp to
    ``RAMP_PROBE_END`` over the post-onset horizon, unsupervised, and the scale at which its ē_w
    (:func:`_healthy_errors`' reading, normalizer floor ``scale``) reaches (1 + 0.5·magnitude)·τ̂;
    the candidates are the parameters in the seed's direction, then in the opposite one. The
    protocol's condition — the trajectory stays in span Φ — is read on each probe as the
    monitor would read it: ``in_span`` = (reference basis of θ_prin, monitor stride, θ_thr,
    rank tolerances), θ_prin per window (:func:`~aurora_flow.supervision.faults.window_angles`)
    up to the window where the probe degrades. The first candidate that degrades with θ_prin ≤
    θ_thr is taken, else the first that degrades (``in_span`` False: no drift of a declared
    parameter both degrades the loop and keeps it in span Φ), else the first probe. Returns
    the sizing record for the report. Cost: one simulation of the trial's length per probe
    plus an SVD per window."""
    target = (1.0 + 0.5 * float(fault.get("magnitude", 1))) * tau_hat
    Ts, n_steps, Y_ref, noise = controller.sample_time, signals.n_steps, signals.Y_ref, signals.noise
    every = int(fault.get("ramp_every", window))
    reference, stride, theta_thr, tolerances = in_span
    first = fault_mod.ramp_sign(int(fault.get("seed", 0)))
    candidates = [(param, sign) for sign in (first, -first) for param in fault_mod.ramp_candidates(fault, signals.plant)]
    probes: list[dict[str, Any]] = []
    for param, sign in candidates:
        rate = (fault_mod.RAMP_PROBE_END[sign] - 1.0) / ((n_steps - onset) * Ts)
        plan = FaultPlan("C2", onset, ramp_parameter=param, ramp_rate=rate, ramp_every=every)
        samples: list[np.ndarray] = []
        probe, _ = _simulate(signals, controller, start, n_steps, modifier=plan,
                             snapshots=(stride, samples) if reference is not None else None)
        e = _window_errors(_measured(probe, noise), Y_ref, start, window, hop, scale)
        ends = start + window + hop * np.arange(e.size)  # the step after each window's last
        after = ends > onset
        scales = np.array([plan.ramp_scale(int(k) - 1, Ts) for k in ends[after]])  # in force at each window's end
        j = fault_mod.first_degraded(e[after], target)
        record: dict[str, Any] = {
            "parameter": param, "rate": rate, "degrades": j is not None,
            "end_scale": float(scales[-1] if j is None else scales[j]), "probe_stable": bool(probe.stable),
            "probe_peak_e_bar": float(np.nanmax(e[after])) if np.any(after) else None, "theta_deg": None,
            "in_span": None}
        if reference is not None and samples and np.any(after):
            first_sample = -(-start // stride) * stride
            steps = first_sample + stride * np.arange(len(samples))
            upto = ends[after][: (len(scales) if j is None else j + 1)]
            theta = fault_mod.window_angles(reference, np.array(samples).T, steps, upto, window, **tolerances)
            record["theta_deg"] = float(np.degrees(np.nanmax(theta))) if np.any(np.isfinite(theta)) else None
            record["in_span"] = record["theta_deg"] is not None and record["theta_deg"] <= math.degrees(theta_thr)
        probes.append(record)
        if record["degrades"] and record["in_span"] is not False:
            break
    chosen = next((p for p in probes if p["degrades"] and p["in_span"] is not False),
                  next((p for p in probes if p["degrades"]), probes[0]))
    return {**chosen, "tau_estimate": tau_hat, "target_e_bar": target, "probes": probes}
