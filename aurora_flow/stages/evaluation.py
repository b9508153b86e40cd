"""Evaluation stage (the paper's Evaluation Agent, offline part): one closed-loop scenario.

The designed controller runs on the *full-order* model through the scenario runner
(:mod:`aurora_flow.stages.runner`): perturbed as the scenario says (θ = s·θ₀ per parameter,
from t = 0 or arriving mid-run, :mod:`aurora_flow.stages.changes`; a mid-run change also gets
J_track from its arrival on, ``change.j_track_after``), from the plant's initial state, tracking the scenario's reference, with seeded measurement
noise of standard deviation ``noise_std · max|y_ref|``, inputs clipped to the system's
actuator limits. The score is J_track (paper Eq. (jtrack)) of the excursions y − ȳ from the
trim output ȳ (0 for a linear model; :func:`~aurora_flow.stages.runner.trim_output`), with
T_trans = 2 τ_dom after the reference starts, τ_dom the slowest time constant of the ROM
closed loop A_d − B_d K (docs/readings.md §11), capped at half the horizon so a run always
keeps a scoring window.

Disturbance scenarios (``disturbance``, per scenario or the evaluation default): w(t) enters
E ẋ = A x + B u + G w through B (``channel: input``, amplitude × input limit) or the system's
G (``channel: system``); see :func:`~aurora_flow.stages.runner.disturbance_signal`. *Regulation* (the reference is zero
over the window, e.g. vibration suppression): the paper's J_track divides by ‖y_ref‖ = 0, so
the score is reported relative to the open loop under the same disturbance,
J = 100·sqrt(∫‖y − y_ref‖² / ∫‖y_ol‖²) over the same window (``j_track_kind:
relative_to_open_loop``; 100 % = no better than no control). Otherwise the paper's J_track.

Flags: ``stable``; ``input_constraint_violation`` — the policy commanded an input outside the
actuator limits (the loop clips it; MPC should never do this); ``controller_events`` —
counts by kind of the policy's ``events`` (MPC solver fallbacks), when it has them;
``controller_stats`` — the policy's ``stats()`` (e.g. NMPC solve times), when it has one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from aurora_flow.algorithms.metrics import closed_loop_time_constant, j_track
from aurora_flow.contracts import Controller, System, has_linear_loop, loop_sample_time
from aurora_flow.graph import StageOutput
from aurora_flow.stages import runner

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
    #: a mid-run change's (arrival, completion) times in seconds; None for a change from t = 0
    change: tuple[float, float] | None = None


class _Recording:
    """Wraps a policy; records how far its commanded inputs left the box [u_min, u_max]."""

    def __init__(self, policy: Any, u_min: np.ndarray | None, u_max: np.ndarray | None) -> None:
        self.policy, self.u_min, self.u_max = policy, u_min, u_max
        self.excess = 0.0

    def reset(self, y0: np.ndarray, x0: np.ndarray | None = None) -> None:
        self.policy.reset(y0, x0)

    @property
    def state_estimate(self) -> np.ndarray:
        return self.policy.state_estimate

    def step(self, y: np.ndarray, y_ref: np.ndarray, x: np.ndarray | None = None, *, t: float = 0.0) -> np.ndarray:
        u = np.asarray(self.policy.step(y, y_ref, x, t=t), dtype=float)
        if self.u_max is not None:
            width = np.maximum(self.u_max - self.u_min, 1e-300)
            self.excess = max(self.excess, float(np.max(np.maximum(u - self.u_max, self.u_min - u) / width)))
        return u


def scenario_score(signals: runner.ScenarioSignals, result: Any, t_from: float, *, regulation: bool) -> float:
    """J_track over t ≥ ``t_from`` (relative to the open loop for a regulation scenario); ∞
    for an unstable run."""
    if not result.stable:
        return math.inf
    if regulation:
        return runner.regulation_score(signals, result, t_from)
    offset = signals.offset
    return j_track(result.t, result.Y - offset, result.Y_ref - offset, t_trans=t_from)


def change_record(signals: runner.ScenarioSignals, result: Any, t_trans: float, *, regulation: bool) -> dict[str, Any]:
    """A mid-run change's times and J_track after it arrived (t ≥ max(at, T_trans)): the score
    the robustness curve compares, the transient of the change included."""
    change, Ts = signals.change, signals.Ts
    t_from = max(change.onset * Ts, t_trans)
    after = scenario_score(signals, result, t_from, regulation=regulation)
    return {"at": change.onset * Ts, "complete_at": change.end * Ts,
            "j_track_after": after if math.isfinite(after) else "inf", "scored_from": t_from}


def change_times(signals: runner.ScenarioSignals) -> tuple[float, float] | None:
    """(arrival, completion) of the scenario's mid-run change in seconds, or None."""
    c = signals.change
    return None if c is None else (c.onset * signals.Ts, c.end * signals.Ts)


def run(config: Mapping[str, Any], inputs: Mapping[str, Any]) -> StageOutput:
    system: System = inputs["system"]
    controller: Controller = inputs["control"]
    Ts = controller.sample_time
    signals = runner.scenario_signals(config, system, Ts)
    scenario, limits = config["scenario"], system.metadata.input_limits
    u_min, u_max = signals.u_min, signals.u_max
    dist_spec = scenario.get("disturbance") or config.get("disturbance")
    policy = _Recording(controller.policy(), u_min, u_max)
    result = runner.run(signals, policy, oracle_state=controller.needs_full_state)

    tau = (closed_loop_time_constant(controller.closed_loop_matrix(), loop_sample_time(controller))
           if has_linear_loop(controller)
           else system.metadata.dominant_time_constant)
    duration = signals.duration
    t_trans = min(signals.reference["start"] + 2.0 * tau, 0.5 * duration)
    window = result.t >= t_trans
    offset = signals.offset
    regulation = signals.disturbance is not None and not np.any(result.Y_ref[window] - offset)
    kind = "relative_to_open_loop" if regulation else "paper"
    score = scenario_score(signals, result, t_trans, regulation=regulation)
    saturated = 0.0
    if limits:
        sat = (np.abs(result.U - u_max) < 1e-12) | (np.abs(result.U - u_min) < 1e-12)
        saturated = float(np.mean(np.any(sat, axis=1)))

    step = max(1, signals.n_steps // MAX_PLOT_SAMPLES)
    artifact = ScenarioResult(scenario["name"], result.t[::step], result.Y[::step], result.Y_ref[::step],
                              result.U[::step], score, result.stable, change_times(signals))
    report = {
        "name": scenario["name"],
        "perturbation": dict(scenario["perturbation"]),
        "j_track": score if math.isfinite(score) else "inf",
        "j_track_kind": kind,
        "stable": result.stable,
        "input_constraint_violation": policy.excess > 1e-9,
        "disturbance": dict(dist_spec) if dist_spec else None,
        "t_trans": t_trans,
        "duration": duration,
        "saturation_fraction": saturated,
        "max_abs_input": float(np.nanmax(np.abs(result.U))),
    }
    if signals.change is not None:
        report["change"] = change_record(signals, result, t_trans, regulation=regulation)
    events = getattr(policy.policy, "events", None)
    if events is not None:
        counts: dict[str, int] = {}
        for event in events:
            counts[event.get("kind", "event")] = counts.get(event.get("kind", "event"), 0) + 1
        report["controller_events"] = counts
    stats = getattr(policy.policy, "stats", None)
    if callable(stats):
        report["controller_stats"] = stats()
    return StageOutput(artifact, report)
