"""The closed-loop scenario runner. The Evaluation stage, the supervised modes, the fault trials
and ``aurora compare`` (through those nodes) all run a scenario here.

A scenario (the evaluation config's ``scenario``) fixes:

- the plant, θ = s·θ₀ per parameter, from t = 0 or from a time ``at`` on, stepped or ramped
  (:mod:`aurora_flow.stages.changes`);
- the horizon, and the reference y_ref(t) = ȳ + r(t) (:func:`reference_signal`; ȳ the trim's
  output, :func:`trim_output`);
- seeded measurement noise v of standard deviation ``noise_std·max|y_ref|``;
- the actuator limits, and a disturbance w(t) through G or the input channel
  (:func:`disturbance_signal`).

:func:`scenario_signals` builds these. :func:`run` closes the loop of a policy on the plant's
own stepper, from the plant's initial state. It clips the inputs to the limits, or leaves that to
a supervising policy. Each step it calls the *observers* (the supervised loop watches through
one). A *plant modifier* (a fault, :class:`~aurora_flow.supervision.plan.FaultPlan`) may add
input channels, scale the reference and the disturbance, and move the plant's parameters as the
run goes. :func:`regulation_score` is the score of a loop whose reference is zero.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from aurora_flow.algorithms.closed_loop import ClosedLoopResult, run_closed_loop
from aurora_flow.algorithms.metrics import j_track
from aurora_flow.algorithms.simulation import stack_inputs
from aurora_flow.contracts import LinearSystem, System
from aurora_flow.stages.changes import ScheduledChange, combine, is_mid_run, parameter_scales
from aurora_flow.stages.plant import initial_state, scenario_stepper

Observer = Callable[[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]


def reference_signal(spec: Mapping[str, Any], t: np.ndarray, p: int,
                     rates: Sequence[tuple[int, int]] = ()) -> np.ndarray:
    """y_ref(t) for every output: step, square wave or sine of the given amplitude(s), from ``start``.

    With ``ramp`` = T_r > 0 the signal is faded in by the raised-cosine envelope
    ½(1 − cos(π (t − start)/T_r)) for start ≤ t < start + T_r (1 afterwards): a reference
    switched on at full amplitude (a sine's slope, a step's jump) excites the lightly damped
    modes the controller cannot reach (truncated or weakly controllable), and their decay — not
    the tracking — then dominates the score. ``ramp`` absent, None or 0: switched on at once.

    ``rates``: pairs (i, j) of outputs where output i is the time derivative of output j (a
    joint's rate beside its angle, :attr:`~aurora_flow.contracts.SystemMetadata.output_rates`).
    Output i's reference is then the exact derivative of output j's (product rule on envelope
    and shape; a step's or a square wave's jumps count as zero), so a trajectory and its rate
    agree; output i's own amplitude is not used.
    """
    amp = np.broadcast_to(np.asarray(spec["amplitude"], dtype=float), (p,))
    active, d_active = _envelope(spec, t)
    kind = spec["kind"]
    if kind == "step":
        shape, d_shape = np.ones_like(t), np.zeros_like(t)
    else:
        period = spec.get("period") or (t[-1] - spec["start"]) / 2.0
        phase = 2.0 * math.pi * (t - spec["start"]) / period
        if kind == "square":
            shape, d_shape = np.sign(np.sin(phase) + 1e-12), np.zeros_like(t)
        else:
            shape, d_shape = np.sin(phase), np.cos(phase) * (2.0 * math.pi / period)
    Y = (active * shape)[:, None] * amp[None, :]
    if rates:
        rate = (d_active * shape + active * d_shape)[:, None]
        for i, j in rates:
            Y[:, i] = rate[:, 0] * amp[j]
    return Y


def _envelope(spec: Mapping[str, Any], t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The switch-on envelope of :func:`reference_signal` and its time derivative."""
    start = spec["start"]
    active = (t >= start).astype(float)
    d_active = np.zeros_like(t)
    ramp = spec.get("ramp") or 0.0
    if ramp > 0.0:
        rising = (t >= start) & (t < start + ramp)
        active[rising] = 0.5 * (1.0 - np.cos(math.pi * (t[rising] - start) / ramp))
        d_active[rising] = 0.5 * math.pi / ramp * np.sin(math.pi * (t[rising] - start) / ramp)
    return active, d_active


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


@dataclass(frozen=True)
class ScenarioSignals:
    """Everything a scenario fixes before the loop runs (module docstring)."""

    name: str
    plant: System
    Ts: float
    t: np.ndarray
    Y_ref: np.ndarray
    noise: np.ndarray | None
    u_min: np.ndarray | None
    u_max: np.ndarray | None
    disturbance: tuple[Any, np.ndarray] | None
    reference: Mapping[str, Any]
    duration: float
    simulation: str = "auto"
    output_offset: np.ndarray | None = None
    #: the scenario's mid-run parameter change (``perturbation`` with ``at``), None from t = 0
    change: ScheduledChange | None = None

    @property
    def offset(self) -> np.ndarray:
        """ȳ, the output the references are measured from (0 for a linear model)."""
        return np.zeros(self.Y_ref.shape[1]) if self.output_offset is None else self.output_offset

    @property
    def n_steps(self) -> int:
        return int(self.t.size)


def scenario_signals(config: Mapping[str, Any], system: System, Ts: float, *, n_steps: int | None = None,
                     reference: Mapping[str, Any] | None = None, noise_seed: Any = None) -> ScenarioSignals:
    """The signals of ``config["scenario"]`` at sample time ``Ts``. The horizon is ``duration``
    (default 12 dominant time constants, at least 20 steps), or ``n_steps`` when given; the
    reference is the scenario's (else the evaluation's), or ``reference``; the noise is seeded by
    the scenario's seed, or ``noise_seed``."""
    scenario = config["scenario"]
    perturbation = scenario["perturbation"]
    mid_run = is_mid_run(perturbation)
    plant = system.at(parameter_scales(perturbation)) if perturbation and not mid_run else system
    if n_steps is None:
        duration = config.get("duration") or 12.0 * system.metadata.dominant_time_constant
        n_steps = max(int(math.ceil(duration / Ts)), 20)
    else:
        duration = n_steps * Ts
    t = np.arange(n_steps) * Ts
    ref_spec = reference or scenario.get("reference") or config["reference"]
    offset = trim_output(system)
    excursion = reference_signal(ref_spec, t, system.p, system.metadata.output_rates)
    Y_ref = offset[None, :] + excursion
    rng = np.random.default_rng(scenario["seed"] if noise_seed is None else noise_seed)
    scale = config["noise_std"] * float(np.max(np.abs(excursion))) if Y_ref.size else 0.0
    noise = rng.standard_normal(Y_ref.shape) * scale if scale > 0 else None
    u_min, u_max = system.metadata.input_bounds() or (None, None)
    disturbance = scenario_disturbance(config, scenario, plant, t, u_max)
    return ScenarioSignals(scenario["name"], plant, Ts, t, Y_ref, noise, u_min, u_max, disturbance, ref_spec,
                           duration, config.get("simulation_method", "auto"), offset if np.any(offset) else None,
                           ScheduledChange.from_perturbation(perturbation, Ts) if mid_run else None)


def trim_output(system: System) -> np.ndarray:
    """ȳ = C x̄: the nominal model's output at its initial state (0 for a linear model, the
    trim's output for a nonlinear one). References are excursions from it, and J_track
    scores y − ȳ against y_ref − ȳ: a robot's pose is where the task starts, not part of the
    trajectory it must track (docs/readings.md §14)."""
    x0 = initial_state(system)
    return np.asarray(system.C @ x0, dtype=float).ravel()


class PlantModifier(Protocol):
    """What a fault does to a running scenario (:class:`~aurora_flow.supervision.plan.FaultPlan`)."""

    def forcing(self) -> tuple[Any, np.ndarray] | None:
        """An extra input channel (G, W), unmeasured, or None."""

    def reference(self, Y_ref: np.ndarray) -> np.ndarray:
        """The reference the run tracks."""

    def disturbance(self, W: np.ndarray) -> np.ndarray:
        """The scenario's disturbance as the run applies it."""

    def parameters_at(self, k: int, Ts: float) -> Mapping[str, float] | None:
        """The parameter scales in force from step k on, when step k changes them (else None)."""


class _Retargetable:
    """The plant's stepper, re-targeted when a modifier moves the parameters: a linear stepper
    updates its operators on [B, G]; a nonlinear one is rebuilt at the new parameters. The
    scales accumulate: a move of one parameter keeps the others where earlier moves put them."""

    def __init__(self, plant: System, Ts: float, simulation: str, G: Any) -> None:
        self.plant, self.Ts, self.simulation, self.G = plant, Ts, simulation, G
        self.inner = scenario_stepper(plant, Ts, simulation, G)
        self.n, self.m = self.inner.n, self.inner.m
        self.scales: dict[str, float] = {}

    def retarget(self, scales: Mapping[str, float]) -> None:
        self.scales.update(scales)
        p = self.plant.at(self.scales)
        if isinstance(p, LinearSystem):
            self.inner.update_operators(p.A, stack_inputs(p.B, self.G), p.E)
        else:
            self.inner = scenario_stepper(p, self.Ts, self.simulation, self.G)

    def reset(self) -> None:
        self.inner.reset()

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.inner.step(x, u)


def channels(signals: ScenarioSignals, modifier: PlantModifier | None = None) -> tuple[Any, np.ndarray | None]:
    """(G, W) of the run: the scenario's disturbance (as the modifier scales it), then the
    modifier's forcing; (None, None) without either."""
    Gs, Ws = [], []
    if signals.disturbance is not None:
        G_d, W_d = signals.disturbance
        Gs.append(G_d)
        Ws.append(W_d if modifier is None else modifier.disturbance(W_d))
    forcing = modifier.forcing() if modifier is not None else None
    if forcing is not None:
        Gs.append(forcing[0])
        Ws.append(forcing[1])
    if not Gs:
        return None, None
    return (Gs[0] if len(Gs) == 1 else stack_inputs(Gs[0], Gs[1])), np.hstack(Ws)


def run(signals: ScenarioSignals, policy: Any, *, steps: int | None = None, observers: Sequence[Observer] = (),
        modifier: PlantModifier | None = None, clip: bool = True, oracle_state: bool = False) -> ClosedLoopResult:
    """The closed loop of ``policy`` over the first ``steps`` samples (default all) of the
    scenario (module docstring). ``clip`` False leaves the actuator limits to the policy (a
    supervisor that cuts them mid-run); ``oracle_state`` hands the policy the full state. The
    scenario's own mid-run change (``signals.change``) applies together with ``modifier``."""
    modifier = combine(signals.change, modifier)
    G, W = channels(signals, modifier)
    Y_ref = signals.Y_ref if modifier is None else modifier.reference(signals.Y_ref)
    stepper = _Retargetable(signals.plant, signals.Ts, signals.simulation, G)
    n = signals.n_steps if steps is None else steps

    def on_step(k: int, x: np.ndarray, y: np.ndarray, u: np.ndarray, y_ref: np.ndarray) -> None:
        if modifier is not None:
            scales = modifier.parameters_at(k, signals.Ts)
            if scales is not None:
                stepper.retarget(scales)
        for observer in observers:
            observer(k, x, y, u, y_ref)

    return run_closed_loop(stepper, signals.plant.C, policy, Y_ref[:n], x0=initial_state(signals.plant),
                           u_min=signals.u_min if clip else None, u_max=signals.u_max if clip else None,
                           noise=None if signals.noise is None else signals.noise[:n],
                           disturbance=None if W is None else W[:n], oracle_state=oracle_state,
                           on_step=on_step if (observers or modifier is not None) else None)


class ZeroPolicy:
    """u = 0: the open loop, for the regulation score."""

    def __init__(self, m: int) -> None:
        self.u = np.zeros(m)
        self.state_estimate = np.zeros(0)

    def reset(self, y0: np.ndarray, x0: np.ndarray | None = None) -> None:
        pass

    def step(self, y: np.ndarray, y_ref: np.ndarray, x: np.ndarray | None = None, *, t: float = 0.0) -> np.ndarray:
        return self.u


def regulation_score(signals: ScenarioSignals, result: ClosedLoopResult, t_trans: float) -> float:
    """J = 100·sqrt(∫‖y − y_ref‖² / ∫‖y_ol‖²) over t ≥ t_trans: the loop relative to the open loop
    under the same disturbance (a regulation scenario, y_ref ≡ 0: the paper's J_track divides by
    ‖y_ref‖ = 0). One open-loop simulation, through j_track's windowing."""
    open_loop = run(signals, ZeroPolicy(signals.plant.m), steps=result.Y_ref.shape[0], clip=False)
    excursion = open_loop.Y - signals.offset
    return j_track(result.t, excursion + (result.Y - result.Y_ref), excursion, t_trans=t_trans)
