"""The supervised closed loop (paper Algorithm 1, Phase 2); the scenario around it is
:mod:`aurora_flow.supervision.scenario`.

Per step k, on the full-order plant (possibly time-varying, :class:`FaultPlan`):

1. the active policy computes u_k, clipped to the limits in force (a clip it did not make is
   reported back, ``applied(u)``, so its estimator predicts with what the plant got);
2. the :class:`~aurora_flow.supervision.monitor.WindowMonitor` gets (x_k, y_k, u_k, y_ref,k, r̂_k),
   x_k the full-state snapshot (docs/readings.md §4), sampled every ``stride`` control steps
   (:func:`monitor_stride`: a window of W samples spans one closed-loop time constant). An RLS
   estimator of what the ROM is linear in (:mod:`~aurora_flow.supervision.estimation`) gets
   (r_{k−1}, u_{k−1}, r_k), r = project(x), every control step (``rls``) or every monitoring
   sample (``aurora``). An input-channel scenario disturbance counts as measured (u + w in the
   prediction and the regressor); a fault's forcing never does;
3. at a window boundary the mode acts:
   - ``aurora``: the Definition-1 :class:`DegradationClassifier` diagnoses; C1/C2/C3 go to the
     :class:`~aurora_flow.supervision.responses.Redesigner`, ``instability`` reverts at once,
     ``escalate`` is recorded (the Central Agent's redesign is offline, not modelled). With
     ``routing: retrain`` (Ablation B) every C1/C2/C3 or escalated diagnosis is answered alike,
     by the whole design procedure on the plant as it is (:meth:`Redesigner.retrain`);
   - ``rls`` (RLS-A): when ‖Θ − Θ_design‖/‖Θ_design‖ > ``rls_redesign_tol`` the ROM with the
     estimate and a recomputed controller are asked for; both RLS users take the estimate only
     in the directions the data excited (``rls_rcond``): closed-loop data do not determine the
     ROM along the feedback law's graph;
   - ``gain_scheduled``: the design precomputed at the scale nearest the *measured* θ(t) (perfect
     scheduling information), re-projected or re-identified at θ (:meth:`Redesigner.schedule`);
4. a redesign becomes available ``redesign_latency`` steps after it was asked for (offline
   redesign; the old controller keeps running), then the
   :class:`~aurora_flow.supervision.switching.SwitchSupervisor` deploys, withholds (dwell τ_d
   of Theorem 1) or rejects it (λ̄ ≥ 1: one retry, then revert and escalate). The dwell is
   AURORA's (``supervision.dwell: auto``): the classical baselines GS and RLS-A record τ_d but
   deploy at once (docs/readings.md §7).

The swap is bumpless (:func:`_transfer`): the new policy's estimate starts at Ψ_newᵀ x_k, and
its internal-model state is set so that its first input is the one applied last. After a
deployment the monitor gets the new ROM and the classifier restarts its counters (τ is
kept: re-calibrating on a degraded loop would hide the degradation). The calibration windows also
fix the monitor's healthy reference subspace for θ_prin and, for a regulation loop (y_ref ≡ 0),
the output scale ē_w is measured against (its healthy RMS output).

C3 attempts: ρ ← 0.7ρ (saturation, insufficient gain) or 1.3ρ (margins); after
``c3_max_attempts`` retunings a further C3 escalates. ``max_responses`` bounds the responses of a
run (supervisory cycles): J_track after k cycles is the run with budget k. The classifier sees
``margins_ok`` of the deployed design (control-stage verification).

Guards the paper does not state (docs/readings.md §15): a new ROM is validated on the live loop
first (``validate_rom``: its shadow monitor's ρ̄_w over one window must beat the current ROM's);
the new controller must also stabilize the loop on the current ROM (``robust_to_current``,
:func:`cross_loop_radius` < 1); and a response whose first full window tracks worse than the
window before it is reverted and not asked for again (``degradation_margin``; the paper reverts
on instability only).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pydantic import Field

from aurora_flow.algorithms.closed_loop import ClosedLoopResult
from aurora_flow.algorithms.interconnection import closed_loop
from aurora_flow.algorithms.metrics import closed_loop_time_constant, spectral_radius
from aurora_flow.contracts import LinearROM, System, loop_sample_time, report_applied
from aurora_flow.spec import SupervisionSpec
from aurora_flow.stages import runner
from aurora_flow.stages.changes import combine
from aurora_flow.stages.runner import ScenarioSignals
from aurora_flow.supervision.categories import CATEGORIES, RETRAIN
from aurora_flow.supervision.classifier import DegradationClassifier, Diagnosis, SupervisorThresholds
from aurora_flow.supervision.estimation import OnlineEstimator, design_value, estimator_for
from aurora_flow.supervision.monitor import WindowMetrics, WindowMonitor, windows_per_length
from aurora_flow.supervision.plan import FaultPlan
from aurora_flow.supervision.responses import Design, Event, GraphWork, Redesigner
from aurora_flow.supervision.switching import SwitchSupervisor


class LoopSettings(SupervisionSpec):
    """What one supervised loop runs with: the pipeline's ``supervision`` section with its
    thresholds validated, the monitoring stride resolved (:func:`monitor_stride`) and whether
    the supervisor responds (a fault trial with ``respond: false`` only diagnoses)."""

    thresholds: SupervisorThresholds = Field(default_factory=SupervisorThresholds)
    stride: int = Field(default=1, ge=1)
    respond: bool = True


@dataclass
class SupervisedRun:
    """Outcome of one supervised loop."""

    loop: ClosedLoopResult
    metrics: list[WindowMetrics]
    diagnoses: list[Diagnosis]
    events: list[Event]
    switches: list[dict[str, Any]]
    deployments: list[int]
    tau: float | None
    monitor_start: int
    designs_deployed: list[str] = field(default_factory=list)
    #: diagnoses answered with a response (supervisory cycles; ``supervision.max_responses``)
    responses: int = 0


#: A response asked of the Redesigner: (operation, the diagnosis' evidence).
Request = tuple[str, Mapping[str, Any]]

CARRIED_STATE = ("z", "ref_prev")


def _transfer(old: Any, new: Any, y: np.ndarray, x: np.ndarray, *, u_last: np.ndarray | None = None,
              y_ref: np.ndarray | None = None) -> None:
    """Bumpless hand-over: the new policy's estimate from the projected state, and the loop
    state that belongs to the *signals* rather than to the design carried over when shapes
    agree (``CARRIED_STATE``): the internal-model state z and the reference memory ``ref_prev``
    of the harmonic feedforward, whose phasor (y_ref cos θ − ref_prev)/sin θ would otherwise
    start from ref_prev = 0, an input step of order y_ref/θ.

    Then, with ``u_last`` (the input applied at the previous step) and a policy that can
    (``align``), z is initialized so that the new law continues from ``u_last`` (Åström and
    Hägglund's bumpless transfer): the carried z corrects the *old* design's steady-state error,
    and under the new feedforward and gains it would make the input jump."""
    new.reset(y, x)
    for name in CARRIED_STATE:
        a, b = getattr(old, name, None), getattr(new, name, None)
        if isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape:
            setattr(new, name, a.copy())
    align = getattr(new, "align", None)
    if u_last is not None and y_ref is not None and callable(align):
        align(u_last, y, y_ref, x)


def _same_basis(a: Any, b: Any) -> bool:
    """Whether two ROMs project with the same left basis Ψ, by value: a ROM read back from the
    cache holds an equal copy, not the same array, and a run must not depend on which."""
    if a.order != b.order:
        return False
    pa, pb = getattr(a, "left_basis", None), getattr(b, "left_basis", None)
    if pa is None or pb is None:
        return pa is pb
    return pa is pb or np.array_equal(pa, pb)


class _SwitchedPolicy:
    """The policy run_closed_loop sees: the active design's policy, clipped to the current limits."""

    def __init__(self, design: Design, u_min: np.ndarray | None, u_max: np.ndarray | None) -> None:
        self.design = design
        self.policy = design.controller.policy()
        self.pending: Design | None = None
        self.set_limits(u_min, u_max)
        self.u_last: np.ndarray | None = None  # the input applied at the previous step

    def set_limits(self, u_min: np.ndarray | None, u_max: np.ndarray | None) -> None:
        """The actuator limits in force, kept as ufunc bounds (±∞ on an open side): np.clip's
        dispatch costs more than the few inputs it clips, at every control step."""
        self.u_min, self.u_max = u_min, u_max
        if u_min is None and u_max is None:
            self._bounds = None
        else:
            some = np.asarray(u_max if u_min is None else u_min, dtype=float)
            self._bounds = (np.full_like(some, -np.inf) if u_min is None else np.asarray(u_min, dtype=float),
                            np.full_like(some, np.inf) if u_max is None else np.asarray(u_max, dtype=float))

    def reset(self, y0: np.ndarray, x0: np.ndarray | None = None) -> None:
        self.policy.reset(y0, x0 if self.design.controller.needs_full_state else None)
        self.u_last = None

    @property
    def state_estimate(self) -> np.ndarray:
        return self.policy.state_estimate

    def step(self, y: np.ndarray, y_ref: np.ndarray, x: np.ndarray | None = None, *, t: float = 0.0) -> np.ndarray:
        if self.pending is not None:
            new = self.pending.controller.policy()
            u_last = None if self.u_last is None else self.u_last - _offset(self.pending)
            _transfer(self.policy, new, y, x, u_last=u_last, y_ref=y_ref)
            self.design, self.policy, self.pending = self.pending, new, None
        offset = _offset(self.design)  # the design's trim in the nominal input coordinates
        u = offset + np.asarray(self.policy.step(y, y_ref, x if self.design.controller.needs_full_state else None, t=t),
                                dtype=float)
        if self._bounds is not None:
            u_policy, u = u, np.minimum(np.maximum(u, self._bounds[0]), self._bounds[1])
            if (u != u_policy).any():
                report_applied(self.policy, u_policy - offset, u - offset)
        self.u_last = u
        return u


def _offset(design: Design) -> np.ndarray | float:
    return 0.0 if design.input_offset is None else design.input_offset


def cross_loop_radius(controller: Any, rom: Any) -> float | None:
    """Spectral radius of ``controller``'s output-feedback compensator closed on ``rom``
    (x⁺ = A_d x + B_d u, y = C_r x; :func:`~aurora_flow.algorithms.interconnection.closed_loop`),
    or None when either is not linear (no compensator, the oracle estimator, a nonlinear ROM)."""
    compensator = getattr(controller, "compensator_state_space", None)
    if not isinstance(rom, LinearROM) or not callable(compensator) or controller.needs_full_state:
        return None
    return spectral_radius(closed_loop(rom.Ad, rom.Bd, rom.Cr, compensator()))


def dwell_rule(settings: SupervisionSpec) -> str:
    """The switching rule a mode runs under: ``supervision.dwell``, where ``auto`` is Theorem 1's
    dwell (``paper``) for AURORA and none for the classical baselines GS and RLS-A, which have no
    supervisory switching (docs/readings.md §7)."""
    if settings.dwell != "auto":
        return settings.dwell
    return "paper" if settings.mode == "aurora" else "none"


def monitor_start_step(controller: Any, ref_start: float, Ts: float, n_steps: int, explicit: float | None,
                       *, time_constants: float) -> int:
    """First monitored step: ``explicit`` seconds, else after the reference transient
    (start + ``time_constants`` · τ_cl of the ROM closed loop; ``supervision.settle_time_constants``),
    at most a quarter of the run."""
    if explicit is not None:
        return min(int(round(explicit / Ts)), n_steps - 1)
    tau = closed_loop_time_constant(controller.closed_loop_matrix(), loop_sample_time(controller))
    return min(int(math.ceil((ref_start + time_constants * tau) / Ts)), n_steps // 4)


def monitor_stride(controller: Any, Ts: float, window: int, explicit: int | None, time_constants: float) -> int:
    """Control steps per monitoring sample: ``explicit``, else so that a window of ``window``
    samples spans ``time_constants`` · τ_cl of the ROM closed loop (at least 1). The paper's
    W = 50 is in samples of the supervisor; at the benchmarks' control rates 50 control steps
    are a small fraction of the loop's time constants (CD player: 50 ms against τ_cl ≈ 8 s), and
    a window that short cannot show a drift in the ROM residual."""
    if explicit is not None:
        return int(explicit)
    tau = closed_loop_time_constant(controller.closed_loop_matrix(), loop_sample_time(controller))
    return max(1, int(round(time_constants * tau / (window * Ts))))


class SupervisedLoop:
    """One supervised run (module docstring)."""

    def __init__(self, plant: System, redesigner: Redesigner, initial: Design, settings: LoopSettings, *,
                 Ts: float, u_min: np.ndarray | None, u_max: np.ndarray | None, monitor_start: int,
                 fault: FaultPlan | None = None, schedule_parameter: str | None = None) -> None:
        self.plant, self.rd, self.s = plant, redesigner, settings
        self.mode = settings.mode
        self.Ts = Ts
        self.fault = fault
        self.u_min0, self.u_max0 = u_min, u_max
        self.monitor_start = monitor_start
        self.thresholds = settings.thresholds
        self.classifier = DegradationClassifier(self.thresholds,
                                                windows_per_length=windows_per_length(settings.window, settings.overlap))
        self.design = initial
        self.policy = _SwitchedPolicy(initial, u_min, u_max)
        self.monitor = self._monitor(initial)
        self.switch = self._supervisor(initial)
        self._stride = settings.stride
        # RLS-A (mode rls) is the classical continuous estimator: one update per control step. AURORA's
        # C2 response regresses one step pair (r_k, u_k) → r_{k+1} per monitoring sample. λ_f is per
        # monitoring sample (the paper's 0.99: a memory of 100 samples, two windows); RLS-A forgets
        # λ_f^{1/M} per control step, the same memory in time — 0.99 per 1 ms step of the CD player is
        # a memory of 0.1 s against τ_cl ≈ 8 s, and its redesigns drove J_track to 10⁴ %.
        self._rls_every = 1 if self.mode == "rls" else self._stride
        self._forgetting = settings.rls_forgetting ** (self._rls_every / self._stride)
        self.rls = self._rls(initial)
        # samples older than a few forgetting memories 1/(1 − λ) carry no weight in the estimate
        self._rls_memory = self._rls_every * int(math.ceil(5.0 / max(1.0 - self._forgetting, 1e-6)))
        self.theta_design = design_value(initial.rom)
        self.snapshots: deque[np.ndarray] = deque(maxlen=settings.c1_snapshots)
        self._healthy: list[np.ndarray] | None = []  # snapshots of the calibration windows
        self._healthy_X: np.ndarray | None = None
        self._y_sq, self._y_n = 0.0, 0  # output energy of the calibration windows
        self._error_scale: float | None = None
        self._w_measured: np.ndarray | None = None
        self._regulation = False
        self.metrics: list[WindowMetrics] = []
        self.diagnoses: list[Diagnosis] = []
        self.events: list[Event] = []
        self.deployments: list[int] = []
        self.deployed_labels: list[str] = []
        # ready step, design, event, request (operation, evidence), tries
        self._inflight: tuple[int, Design | None, Event, Request, int] | None = None
        self._prev: tuple[np.ndarray, np.ndarray] | None = None
        self._cut: tuple[np.ndarray, np.ndarray] | None = None  # the fault's reduced actuator limits
        self._attempts: dict[str, int] = dict.fromkeys(CATEGORIES, 0)  # responses asked for, per category
        self._window_steps = settings.window * settings.stride
        # a deployed response on probation: (deployed at, ē_w before it, its operation)
        self._probation: tuple[int, float, str] | None = None
        self._asked: str | None = None  # the operation of the response in flight
        self._reverted: set[str] = set()  # operations whose response made the loop worse
        # a redesign whose new ROM is being validated: (shadow monitor, design, event, request, tries)
        self._trial: tuple[WindowMonitor, Design, Event, Request, int] | None = None
        self._withheld: Event | None = None
        self._scales = dict(plant.scales)
        self._modifier: Any = None  # the run's plant modifier (fault plan and scenario change)
        self._param = schedule_parameter
        self._schedule: list[tuple[float, Design]] = []
        if self.mode == "gain_scheduled":
            self._schedule, work = self.rd.schedule(self._param, list(settings.gs_scales))
            self.events.append(Event(-1, 0, "none", "gain_schedule_precompute", graph=work.to_dict()))

    # ------------------------------------------------------------------ helpers
    def _monitor(self, d: Design) -> WindowMonitor:
        u_min, u_max = self.policy.u_min, self.policy.u_max  # the limits in force
        return WindowMonitor.for_rom(d.rom, window=self.s.window, overlap=self.s.overlap, stride=self.s.stride,
                                     u_max=u_max, u_min=u_min, snapshot_noise=self.s.snapshot_noise,
                                     rank_rtol=self.s.rank_rtol)

    def _supervisor(self, d: Design) -> SwitchSupervisor:
        return SwitchSupervisor(d, d.controller.closed_loop_matrix(), label=d.label, rule=dwell_rule(self.s),
                                certificate=self.s.dwell_certificate, time_limit=self.s.dwell_time_limit,
                                max_order=self.s.dwell_max_order)

    def _rls(self, d: Design) -> OnlineEstimator | None:
        if self.mode not in ("rls", "aurora"):
            return None
        return estimator_for(d.rom, forgetting=self._forgetting, p0=self.s.rls_p0)

    def _limits(self, k: int) -> tuple[np.ndarray | None, np.ndarray | None]:
        f = self.fault
        if f is None or k < f.onset or f.limit_factor == 1.0 or self.u_max0 is None:
            return self.u_min0, self.u_max0
        if self._cut is None:
            self._cut = (self.u_min0 * f.limit_factor, self.u_max0 * f.limit_factor)
        return self._cut

    # ------------------------------------------------------------------ run
    def run(self, signals: ScenarioSignals) -> SupervisedRun:
        """Simulate the scenario through the runner, the fault plan as its plant modifier and
        this loop as its observer; the inputs are clipped here, to the limits in force."""
        f, plant = self.fault, self.plant
        Y_ref = signals.Y_ref if f is None else f.reference(signals.Y_ref)
        # a scenario disturbance on the input channel is measured (like a building's ground
        # acceleration): the ROM prediction and the RLS regressor use u + w; a fault's forcing is not
        d = signals.disturbance
        self._w_measured = None
        if d is not None and d[0] is plant.B:
            self._w_measured = d[1] if f is None else f.disturbance(d[1])
        self._regulation = not np.any(Y_ref)
        if self.mode == "gain_scheduled":
            self._gs_select(0, initial=True)
        self._modifier = combine(signals.change, f)  # what moves the plant: GS measures it
        loop = runner.run(signals, self.policy, observers=(self._on_step,), modifier=f, clip=False, oracle_state=True)
        return SupervisedRun(loop, self.metrics, self.diagnoses, self.events, [e.to_dict() for e in self.switch.events],
                             self.deployments, self.classifier.tau, self.monitor_start, self.deployed_labels,
                             sum(self._attempts.values()))

    def _on_step(self, k: int, x: np.ndarray, y: np.ndarray, u: np.ndarray, y_ref: np.ndarray) -> None:
        moved = self._modifier.parameters_at(k, self.Ts) if self._modifier is not None else None
        if moved:  # the runner has moved the plant; GS measures it
            self._scales.update(moved)
        limits = self._limits(k + 1)
        if limits[1] is not self.policy.u_max:
            self.policy.set_limits(*limits)
            self.monitor.set_input_limits(*limits)
        rom = self.design.rom
        sample = k % self._stride == 0  # a monitoring sample (every stride control steps)
        u_model = np.asarray(u, dtype=float) if self._w_measured is None else u + self._w_measured[k]
        if self.rls is not None and k + self._rls_memory >= self.monitor_start:
            closes = self._prev is not None and k % self._rls_every == 0
            opens = (k + 1) % self._rls_every == 0
            r = rom.project(x) if closes or opens else None  # Ψᵀx only at the pairs' ends
            if closes:
                self.rls.observe(self._prev[0], self._prev[1], r)
            self._prev = (r, u_model.copy()) if opens else None
        if self.mode == "aurora" and sample:
            self.snapshots.append(np.asarray(x, dtype=float).copy())
        # pending redesign becomes available, or a withheld one may now deploy
        if self._inflight is not None and k >= self._inflight[0]:
            self._offer(k)
        ev = self.switch.poll(k)
        if ev is not None:
            self._deploy(k, self.switch.active, ev)
        if k < self.monitor_start:
            return
        if self._healthy is not None:
            if sample:
                self._healthy.append(np.asarray(x, dtype=float).copy())
            self._y_sq += float(y @ y)
            self._y_n += 1
        r_hat = self.policy.state_estimate
        if self.policy.pending is not None or np.size(r_hat) != self.monitor.r:
            r_hat = None  # the new policy takes over at the next step
        m = self.monitor.update(k, x, y, u, y_ref, r_hat=r_hat, u_model=u_model - _offset(self.design))
        if self._trial is not None:
            shadow = self._trial[0].update(k, x, y, u, y_ref, u_model=u_model)
            if shadow is not None:
                self._validated(k, shadow)
        if m is None:
            return
        self.metrics.append(m)
        if self._healthy is not None and len(self.metrics) >= self.thresholds.calibration_windows:
            self._healthy_X = np.array(self._healthy).T
            self._healthy = None
            if self.monitor.N is not None:
                self.monitor.set_healthy_snapshots(self._healthy_X)
            if self._regulation:  # ē_w relative to the healthy output level (y_ref ≡ 0)
                self._error_scale = math.sqrt(self._y_sq / max(self._y_n, 1))
                self.monitor.set_error_scale(self._error_scale)
        if self._probation is not None and self._judge_response(k, m):
            return
        d = self.classifier.update(m, margins_ok=self.design.margins_ok)
        self.diagnoses.append(d)
        if self.mode == "aurora" and self.s.respond:
            self._route(k, d)
        elif self.mode == "rls":
            self._rls_window(k, m)
        elif self.mode == "gain_scheduled":
            self._gs_select(k)

    # ------------------------------------------------------------------ modes
    def _judge_response(self, k: int, m: WindowMetrics) -> bool:
        """Revert-on-degradation: no window closed after a response's deployment, up to the
        first that lies wholly after it, may track worse than the window before it (by
        ``degradation_margin``) while above τ; a response that does is reverted like an
        unstable one, and its operation is not asked for again (the category escalates).
        Returns whether it reverted. The windows that still hold samples of the old loop are
        judged too: a redesign that diverges shows within a fraction of a window."""
        deployed, before, operation = self._probation
        if m.step <= deployed:
            return False
        if m.step - self._window_steps >= deployed:  # the first full window: the last one judged
            self._probation = None
        margin, tau = self.s.degradation_margin, self.classifier.tau
        if margin is None or tau is None or not math.isfinite(before):
            return False
        if not (m.e_bar > max((1.0 + margin) * before, tau)):  # NaN: no error measured, keep it
            return False
        self._probation = None
        ev = self.switch.revert(k, reason="degradation")
        self.events.append(Event(m.index, k, "degradation", "revert",
                                 {"e_bar": m.e_bar, "e_bar_before": before, "reverted_operation": operation},
                                 switch=[ev.to_dict()]))
        self._reverted.add(operation)
        self._inflight = self._trial = None
        self._deploy(k, self.switch.active, ev)
        return True

    def _ask(self, k: int, request: Request, event: Event, tries: int = 0) -> None:
        self._asked = request[0]
        design, work = self._respond(*request)
        event.graph = work.to_dict()
        if design is not None:
            acl_old = self.design.controller.closed_loop_matrix()
            acl_new = design.controller.closed_loop_matrix()
            if acl_old.shape == acl_new.shape:
                lo, ln = np.sort(np.abs(np.linalg.eigvals(acl_old))), np.sort(np.abs(np.linalg.eigvals(acl_new)))
                event.pole_shift = float(np.max(np.abs(lo - ln)))
        self._inflight = (k + self.s.redesign_latency, design, event, request, tries)

    def _respond(self, operation: str, evidence: Mapping[str, Any]) -> tuple[Design | None, GraphWork]:
        """Run a response operation (:class:`~aurora_flow.supervision.categories.Response`)
        through the Redesigner: enrichment with the recent snapshots, the RLS estimate's ROM, or
        ρ ← c3_decrease·ρ (saturation, insufficient gain) / c3_increase·ρ (margins)."""
        if operation == "enrich":
            X = np.array(self.snapshots).T
            return self.rd.enrich(self.design, X, self.s.c1_energy, self.s.c1_max_new)
        if operation == "rls_update":
            return self.rd.rls_update(self.design, self.rls.payload(self.s.rls_rcond), self.rls.n_updates)
        if operation == "retune":
            factor = self.s.c3_increase if evidence.get("cause") == "margins" else self.s.c3_decrease
            return self.rd.retune(self.design, factor)
        if operation == "retrain":
            return self.rd.retrain(self._scales)
        raise ValueError(f"unknown response operation {operation!r}")

    def _offer(self, k: int) -> None:
        _, design, event, request, tries = self._inflight
        self._inflight = None
        if design is None:
            event.switch.append({"kind": "failed", "step": k, "reason": (event.graph or {}).get("error", "redesign failed")})
            return
        if (self.mode == "aurora" and self.s.validate_rom and design.rom_node != self.design.rom_node
                and k >= self.monitor_start):
            shadow = self._monitor(design)
            if shadow.N is not None:  # the new ROM predicts from Ψᵀx: validate it on the live loop first
                if self._healthy_X is not None:
                    shadow.set_healthy_snapshots(self._healthy_X)
                if self._error_scale is not None:
                    shadow.set_error_scale(self._error_scale)
                self._trial = (shadow, design, event, request, tries)
                event.switch.append({"kind": "validating", "step": k, "label": design.label})
                return
        self._propose(k, design, event, request, tries)

    def _validated(self, k: int, shadow: WindowMetrics) -> None:
        """A redesign's new ROM has predicted one window of the live loop (ρ̄_w of the shadow
        monitor): it is proposed for deployment when that residual is below the current ROM's
        latest ρ̄_w, else rejected (a later diagnosis asks again, with more data). RLS fits
        [A_d B_d] one step ahead; its open-loop prediction over a window is what the loop relies
        on, and closed-loop data after an abrupt change can fit the first and fail the second."""
        _, design, event, request, tries = self._trial
        current = next((w.rho_bar for w in reversed(self.metrics) if math.isfinite(w.rho_bar)), math.nan)
        self._trial = None
        record = {"step": k, "label": design.label, "rho_bar_new": shadow.rho_bar, "rho_bar_current": current}
        if math.isfinite(shadow.rho_bar) and math.isfinite(current) and not shadow.rho_bar < current:
            event.switch.append({"kind": "rejected", **record,
                                 "reason": "the new ROM predicted the last window no better than the current one"})
            return
        event.switch.append({"kind": "validated", **record})
        self._propose(k, design, event, request, tries)

    def _propose(self, k: int, design: Design, event: Event, request: Request, tries: int) -> None:
        if self.mode == "aurora" and self.s.robust_to_current:
            rho = cross_loop_radius(design.controller, self.design.rom)
            if rho is not None and not rho < 1.0:
                event.switch.append({"kind": "rejected", "step": k, "label": design.label, "cross_radius": rho,
                                     "reason": "the new controller destabilizes the loop on the current ROM"})
                return
        ev = self.switch.propose(k, design, design.controller.closed_loop_matrix(), label=design.label)
        event.switch.append(ev.to_dict())
        if ev.kind == "deployed":
            self._deploy(k, design, ev)
        elif ev.kind == "withheld":
            self._withheld = event
        elif ev.kind == "rejected" and ev.retry:
            self._ask(k, request, event, tries + 1)

    def _deploy(self, k: int, design: Design, ev: Any) -> None:
        if self._withheld is not None and ev.kind == "deployed":
            self._withheld.switch.append(ev.to_dict())
        self._withheld = None
        old = self.design
        self.design = design
        self.policy.pending = design
        self.deployments.append(k)
        self.deployed_labels.append(design.label)
        if design.rom_node != old.rom_node:
            self.monitor = self._monitor(design)
            if self._healthy_X is not None and self.monitor.N is not None:
                self.monitor.set_healthy_snapshots(self._healthy_X)
            if self._error_scale is not None:
                self.monitor.set_error_scale(self._error_scale)
            if self.rls is None or not _same_basis(design.rom, old.rom):
                self.rls = self._rls(design)
                self._prev = None
        self.theta_design = design_value(design.rom)
        self.classifier.reset()
        self._probation = None
        if self.mode == "aurora" and ev.kind == "deployed" and self._asked is not None and self.metrics:
            self._probation = (k, self.metrics[-1].e_bar, self._asked)
            self._asked = None

    def _route(self, k: int, d: Diagnosis) -> None:
        cat = d.category
        if cat == "instability":
            ev = self.switch.revert(k)
            self.events.append(Event(d.window, k, cat, "revert", d.evidence, switch=[ev.to_dict()]))
            self._inflight = self._trial = None
            self._deploy(k, self.switch.active, ev)
            return
        if cat != "escalate" and cat not in CATEGORIES:
            return
        retrain = self.s.routing == "retrain"
        recorded_only = cat == "escalate" and not retrain  # the Central Agent's redesign is not modelled
        if recorded_only or self._inflight is not None or self._trial is not None or self.switch.has_pending:
            self.events.append(Event(d.window, k, cat, "escalate" if recorded_only else "busy", d.evidence))
            return
        recipe = RETRAIN if retrain else CATEGORIES[cat].response
        if recipe.needs_linear_rom and not isinstance(self.design.rom, LinearROM):
            self.events.append(Event(d.window, k, cat, "escalate", d.evidence | {
                "reason": f"{recipe.operation} needs a linear ROM ({self.design.rom.method} is not)"}))
            return
        if recipe.needs_estimator and self.rls is None:
            self.events.append(Event(d.window, k, cat, "escalate", d.evidence | {
                "reason": f"RLS needs a ROM with a projection basis, linear in its operators or its physical "
                          f"parameters ({self.design.rom.method} is not)"}))
            return
        if recipe.operation in self._reverted:
            self.events.append(Event(d.window, k, cat, "escalate", d.evidence | {
                "reason": f"a {recipe.operation} response made the loop worse and was reverted"}))
            return
        if recipe.max_attempts_setting is not None:
            if self._attempts[cat] >= getattr(self.s, recipe.max_attempts_setting):
                self.events.append(Event(d.window, k, cat, "escalate",
                                         d.evidence | {"reason": f"{cat} persists after {self._attempts[cat]} "
                                                                 f"{recipe.operation} response(s)"}))
                return
        budget = self.s.max_responses
        if budget is not None and sum(self._attempts.values()) >= budget:
            self.events.append(Event(d.window, k, cat, "budget", d.evidence | {
                "reason": f"the response budget is spent (supervision.max_responses = {budget})"}))
            return
        self._attempts[cat] = self._attempts.get(cat, 0) + 1
        event = Event(d.window, k, cat, recipe.event(d.evidence), d.evidence)
        self.events.append(event)
        self._ask(k, (recipe.operation, d.evidence), event)

    def _rls_window(self, k: int, m: WindowMetrics) -> None:
        if self.rls is None or self._inflight is not None or self.switch.has_pending:
            return
        theta = self.rls.estimate(self.s.rls_rcond)
        change = float(np.linalg.norm(theta - self.theta_design) / max(np.linalg.norm(self.theta_design), 1e-300))
        if change <= self.s.rls_redesign_tol:
            return
        event = Event(m.index, k, "none", "rls_redesign",
                      {"relative_change": change} | self.rls.summary(self.s.rls_rcond))
        self.events.append(event)
        self._ask(k, ("rls_update", {}), event)

    def _gs_select(self, k: int, initial: bool = False) -> None:
        if not self._schedule:
            return
        theta = self._scales.get(self._param, 1.0)
        s, design = min(self._schedule, key=lambda sd: abs(sd[0] - theta))
        if design.label == self.design.label:
            return
        if initial:  # the schedule is known before the run: start on the scheduled design
            self.design = design
            self.policy = _SwitchedPolicy(design, self.u_min0, self.u_max0)
            self.monitor = self._monitor(design)
            self.switch = self._supervisor(design)
            self.deployed_labels.append(design.label)
            return
        if self.switch.has_pending:
            return
        event = Event(len(self.metrics) - 1, k, "none", "gain_schedule", {"theta_scale": theta, "scheduled": s})
        ev = self.switch.propose(k, design, design.controller.closed_loop_matrix(), label=design.label)
        event.switch.append(ev.to_dict())
        self.events.append(event)
        if ev.kind == "deployed":
            self._deploy(k, design, ev)
        elif ev.kind == "withheld":
            self._withheld = event


def window_series(metrics: list[WindowMetrics], diagnoses: list[Diagnosis]) -> dict[str, list[Any]]:
    """The four monitored metrics (and θ_prin, rank, diagnosis) per window, JSON-ready."""
    def f(v: Any) -> Any:
        return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v
    return {
        "step": [m.step for m in metrics],
        "e_bar": [f(m.e_bar) for m in metrics],
        "rho_bar": [f(m.rho_bar) for m in metrics],
        "s_bar": [f(m.s_bar) for m in metrics],
        "rho_hat": [f(m.rho_hat) for m in metrics],
        "theta_deg": [f(m.theta_deg) for m in metrics],
        "rank": [m.rank for m in metrics],
        "order": [m.order for m in metrics],
        "diagnosis": [d.category for d in diagnoses],
    }


def first_decisive(run: SupervisedRun, after_step: int) -> Diagnosis | None:
    """The first decisive diagnosis (C1, C2, C3, escalate, instability) at or after ``after_step``."""
    for d in run.diagnoses:
        if d.step >= after_step and d.decisive:
            return d
    return None


def recovery(run: SupervisedRun, after_step: int) -> tuple[bool, int | None]:
    """Whether ē_w returns to ≤ τ after the first deployment following ``after_step``, and
    after how many windows (counted from that deployment)."""
    deployed = [k for k in run.deployments if k >= after_step]
    if not deployed or run.tau is None:
        return False, None
    n = 0
    for m in run.metrics:
        if m.step <= deployed[0]:
            continue
        n += 1
        if math.isfinite(m.e_bar) and m.e_bar <= run.tau:
            return True, n
    return False, None


