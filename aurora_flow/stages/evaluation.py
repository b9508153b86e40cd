"""Evaluation stage (the paper's Evaluation Agent, offline part): one closed-loop scenario.

The designed controller runs on the *full-order* model, perturbed as the scenario says
(θ = s·θ₀ per parameter), from x₀ = 0, tracking the scenario's reference, with seeded
measurement noise of standard deviation ``noise_std · max|y_ref|``. Inputs are clipped to
the system's actuator limits. The score is J_track (paper Eq. (jtrack)) with
T_trans = 2 τ_dom after the reference starts, τ_dom the slowest time constant of the ROM
closed loop A_d − B_d K (docs/readings.md §11), capped at half the horizon so a run always
keeps a scoring window.

Disturbance scenarios (``disturbance``, per scenario or the evaluation default): w(t) enters
E ẋ = A x + B u + G w through B (``channel: input``, amplitude × input limit) or the system's
G (``channel: system``); see :func:`disturbance_signal`. *Regulation* (the reference is zero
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

from aurora_flow.algorithms.closed_loop import run_closed_loop
from aurora_flow.algorithms.metrics import closed_loop_time_constant, j_track
from aurora_flow.contracts import Controller, LinearSystem, System, has_linear_loop
from aurora_flow.graph import StageOutput
from aurora_flow.stages.plant import initial_state, stepper as plant_stepper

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
    """y_ref(t) for every output: step, square wave or sine of the given amplitude(s), from ``start``.

    With ``ramp`` = T_r > 0 the signal is faded in by the raised-cosine envelope
    ½(1 − cos(π (t − start)/T_r)) for start ≤ t < start + T_r (1 afterwards): a reference
    switched on at full amplitude (a sine's slope, a step's jump) excites the lightly damped
    modes the controller cannot reach (truncated or weakly controllable), and their decay — not
    the tracking — then dominates the score. ``ramp`` absent, None or 0: switched on at once.
    """
    amp = np.broadcast_to(np.asarray(spec["amplitude"], dtype=float), (p,))
    active = (t >= spec["start"]).astype(float)
    ramp = spec.get("ramp") or 0.0
    if ramp > 0.0:
        rising = (t >= spec["start"]) & (t < spec["start"] + ramp)
        active[rising] = 0.5 * (1.0 - np.cos(math.pi * (t[rising] - spec["start"]) / ramp))
    active = active[:, None]
    kind = spec["kind"]
    if kind == "step":
        shape = np.ones_like(t)
    else:
        period = spec.get("period") or (t[-1] - spec["start"]) / 2.0
        phase = 2.0 * math.pi * (t - spec["start"]) / period
        shape = np.sign(np.sin(phase) + 1e-12) if kind == "square" else np.sin(phase)
    return active * shape[:, None] * amp[None, :]


def disturbance_signal(spec: Mapping[str, Any], t: np.ndarray, scale: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """w(t) (K×q), zero before ``start``: step / square / sine of period ``period`` or seeded
    Gaussian ``noise`` held for ``period`` s (default one sample), times ``amplitude``·scale."""
    q = scale.size
    amp = np.broadcast_to(np.asarray(spec["amplitude"], dtype=float), (q,)) * scale
    active = (t >= spec["start"]).astype(float)[:, None]
    kind = spec["kind"]
    if kind == "noise":
        Ts = t[1] - t[0] if t.size > 1 else 1.0
        hold = max(1, int(round((spec.get("period") or Ts) / Ts)))
        blocks = rng.standard_normal((t.size // hold + 1, q))
        shape = np.repeat(blocks, hold, axis=0)[: t.size]
    else:
        shape = reference_signal({**spec, "amplitude": 1.0}, t, 1)
        shape = np.broadcast_to(shape, (t.size, q))
    return active * shape * amp[None, :]


class ZeroPolicy:
    """u = 0: the open loop, for the regulation score."""

    def __init__(self, m: int) -> None:
        self.u = np.zeros(m)
        self.state_estimate = np.zeros(0)

    def reset(self, y0: np.ndarray, x0: np.ndarray | None = None) -> None:
        pass

    def step(self, y: np.ndarray, y_ref: np.ndarray, x: np.ndarray | None = None, *, t: float = 0.0) -> np.ndarray:
        return self.u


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


def scenario_disturbance(config: Mapping[str, Any], scenario: Mapping[str, Any], plant: System,
                         t: np.ndarray, u_max: np.ndarray | None) -> tuple[Any, np.ndarray] | None:
    """(G, W) of the scenario's ``disturbance`` (else the evaluation's), or None: channel ``system``
    is the plant's G, channel ``input`` enters through B scaled by the input limits (``"input"``:
    added to the held input of a nonlinear plant)."""
    spec = scenario.get("disturbance") or config.get("disturbance")
    if not spec:
        return None
    if spec["channel"] == "system":
        if getattr(plant, "G", None) is None:
            raise ValueError(f"scenario {scenario['name']!r}: channel 'system' but the system has no G")
        G, scale = plant.G, np.ones(plant.G.shape[1])
    else:
        G = plant.B if isinstance(plant, LinearSystem) else "input"
        scale = u_max if u_max is not None else np.ones(plant.m)
    W = disturbance_signal(spec, t, np.asarray(scale, dtype=float), np.random.default_rng([scenario["seed"], 1]))
    return G, W


def regulation_score(stepper: Any, plant: System, result: Any, W: np.ndarray, t_trans: float) -> float:
    """∫‖y − y_ref‖² relative to the open loop's ∫‖y_ol‖² under the same disturbance W (stepper on
    [B G]), through j_track's windowing (module docstring). One open-loop simulation."""
    open_loop = run_closed_loop(stepper, plant.C, ZeroPolicy(plant.m), result.Y_ref, x0=initial_state(plant),
                                disturbance=W)
    return j_track(result.t, open_loop.Y + (result.Y - result.Y_ref), open_loop.Y, t_trans=t_trans)


def run(config: Mapping[str, Any], inputs: Mapping[str, Any]) -> StageOutput:
    system: System = inputs["system"]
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

    dist_spec = scenario.get("disturbance") or config.get("disturbance")
    disturbance = scenario_disturbance(config, scenario, plant, t, u_max)
    G, W = disturbance if disturbance is not None else (None, None)
    stepper = plant_stepper(plant, Ts, config.get("simulation_method", "auto"), G)
    policy = _Recording(controller.policy(), u_min, u_max)
    result = run_closed_loop(stepper, plant.C, policy, Y_ref, x0=initial_state(plant), u_min=u_min, u_max=u_max,
                             noise=noise, disturbance=W, oracle_state=controller.needs_full_state)

    tau = (closed_loop_time_constant(controller.closed_loop_matrix(), Ts) if has_linear_loop(controller)
           else system.metadata.dominant_time_constant)
    t_trans = min(ref_spec["start"] + 2.0 * tau, 0.5 * duration)
    window = result.t >= t_trans
    regulation = W is not None and not np.any(result.Y_ref[window])
    kind = "paper"
    if not result.stable:
        score = math.inf
    elif regulation:
        score = regulation_score(stepper, plant, result, W, t_trans)
        kind = "relative_to_open_loop"
    else:
        score = j_track(result.t, result.Y, result.Y_ref, t_trans=t_trans)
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
        "j_track_kind": kind,
        "stable": result.stable,
        "input_constraint_violation": policy.excess > 1e-9,
        "disturbance": dict(dist_spec) if dist_spec else None,
        "t_trans": t_trans,
        "duration": duration,
        "saturation_fraction": saturated,
        "max_abs_input": float(np.nanmax(np.abs(result.U))),
    }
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
