"""Fault injection for the routing experiment (paper Sec. 5, "Diagnostic Routing Validation").

A trial is one supervised scenario with a :class:`~aurora_flow.supervision.plan.FaultPlan`
from ``onset``, after the classifier has calibrated τ on the healthy loop. Seeds vary the noise,
the forcing direction and the ramp's sign; ``magnitude`` ∈ {1, 2, …} scales the injection.
Every injection is sized on the deployed loop so that ē_w (median of three windows) reaches
(1 + 0.5·magnitude)·τ̂, τ̂ the threshold the classifier will calibrate (:func:`first_degraded`):
an injection that left ē_w inside τ would be no degradation Definition 1 can route.

- **C1** (:func:`inject_forcing`): a persistent forcing through G = −A d that moves the
  equilibrium out of span Φ, d chosen to show in both of Definition 1's C1 readings (ρ̄_w and
  θ_prin).
- **C2** (:func:`inject_ramp`): the paper's ramp θ(t) = θ₀(1 + α(t − t_onset)) of a declared
  parameter, sized by an unsupervised probe of the trial that also checks the protocol's
  "trajectory stays in span Φ".
- **C3** (:func:`inject_control_fault`), the protocol's two injections: actuator limits × 0.6,
  with a demand shift where the cut alone leaves the healthy loop inside the new limits
  (:func:`inject_limit_cut`); or, on a system without limits, the reference shifted in
  frequency to where the deployed loop's gain is insufficient, the plant unchanged
  (:func:`inject_reference_shift`).
- **mixed**: C1 and C2 together (truth C1, the primary source).

Ground truth is the injected category; the prediction is the classifier's first decisive
diagnosis after onset. The measurements behind these choices are in docs/notes.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from aurora_flow.algorithms.subspace import directions_outside, numerical_rank, principal_angles
from aurora_flow.contracts import Controller, LinearROM, LinearSystem, System
from aurora_flow.stages import runner

RAMP_PROBE_END = {1.0: 8.0, -1.0: 0.125}  # the probe ramp's end scale, by the ramp's sign
#: Amplitude of C3's reference shift, a fraction of each reference channel's level: y_ref stays
#: within [0.5, 1.5] of a step's level, so ē_w's normalizer ‖y_ref‖ never approaches zero.
REFERENCE_SHIFT = 0.5
#: Ratio of consecutive frequencies C3's reference shift tries (:func:`shift_frequencies`).
SHIFT_FREQUENCY_RATIO = math.sqrt(2.0)
#: The highest frequency tried: this many control steps per half period.
SHIFT_MIN_STEPS_PER_HALF_PERIOD = 10


def _avoided_basis(rom: LinearROM, healthy: np.ndarray | None = None) -> np.ndarray | None:
    """An orthonormal basis Q of the directions a C1 direction must avoid: the first of
    span[Φ, H, Ψ], span[Φ, H], span[Φ, Ψ], span Φ that leaves a complement (rank < N), with H
    the healthy trajectory's dominant directions outside span Φ (``healthy``, N×k, orthonormal
    and ⟂ Φ: the part of the monitor's angle reference beyond span Φ) and Ψ the Petrov–Galerkin
    left basis. span Φ alone is the paper's "orthogonal to span(Φ)"; H keeps d out of the
    directions healthy operation already occupies (a forcing along them excites nothing new
    and hides in the monitor's reference, :func:`inject_forcing`); Ψ makes the ROM's projection
    discard d too (Ψᵀd = 0). A
    Petrov–Galerkin ROM with 2r ≥ N leaves no room for [Φ, Ψ]. None: the ROM has no basis.
    Cost O(N (r + k)²)."""
    if rom.basis is None:
        return None
    H = healthy if healthy is not None and healthy.shape[1] else None
    psi = rom.left_basis
    for parts in ([rom.basis, H, psi], [rom.basis, H], [rom.basis, psi], [rom.basis]):
        M = np.hstack([P for P in parts if P is not None])
        U, sv, _ = np.linalg.svd(M, full_matrices=False)
        rank = int(np.sum(sv > 1e-10 * sv[0]))
        if rank < M.shape[0]:
            break
    return U[:, :rank]


def _discard(Q: np.ndarray | None, d: np.ndarray) -> np.ndarray:
    """(I − QQᵀ) d normalized (applied twice against rounding)."""
    if Q is not None:
        for _ in range(2):
            d = d - Q @ (Q.T @ d)
    return d / np.linalg.norm(d)


def out_of_subspace_direction(rom: LinearROM, C: Any, seed: int, gain: float | None = None,
                              healthy: np.ndarray | None = None) -> np.ndarray:
    """A unit state direction d = P⊥d (:func:`inject_forcing`) with ‖C d‖ = ``gain``
    (d = normalize(cos β·c + sin β·g), c = P⊥Cᵀv, g = P⊥n, seeded Gaussians;
    β = 0 when ``gain`` is None or ‖C c‖ ≤ gain; else β by bisection on ‖C d(β)‖ − gain,
    which is positive at 0 and, for a generic g, below gain at π/2); ``healthy``: the healthy
    directions H of :func:`_avoided_basis`. (N,). Cost O(N (p + r) + r³) plus 60 products with C."""
    rng = np.random.default_rng([seed, 101])
    Q = _avoided_basis(rom, healthy)
    c = _discard(Q, np.asarray(C.T @ rng.standard_normal(C.shape[0])).ravel())
    if gain is None:
        return c
    g = _discard(Q, rng.standard_normal(c.size))
    g = g - (g @ c) * c  # orthonormal pair: d(β) has unit norm
    g /= np.linalg.norm(g)

    def excess(beta: float) -> float:
        return float(np.linalg.norm(C @ (math.cos(beta) * c + math.sin(beta) * g))) - gain

    if excess(0.0) <= 0.0:
        return c
    lo, hi = 0.0, 0.5 * math.pi
    if excess(hi) > 0.0:
        return g
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if excess(mid) > 0.0 else (lo, mid)
    beta = 0.5 * (lo + hi)
    return math.cos(beta) * c + math.sin(beta) * g


def orthogonal_forcing(system: LinearSystem, rom: LinearROM, seed: int, gain: float | None = None,
                       healthy: np.ndarray | None = None) -> np.ndarray:
    """G = −A d (N, 1) with d from :func:`out_of_subspace_direction`: a constant forcing w through G
    moves the equilibrium of E ẋ = A x + G w by exactly d·w, out of the ROM subspace. Cost: one
    sparse product."""
    d = out_of_subspace_direction(rom, system.C, seed, gain, healthy)
    return -np.asarray(system.A @ d).reshape(-1, 1)


def forced_gain(system: LinearSystem, G: np.ndarray, omega: float) -> float:
    """‖C (jωE − A)⁻¹ G‖₂ (one sparse LU of the complex pencil; ω = 0: the static gain)."""
    A = sp.csc_matrix(system.A, dtype=complex)
    E = sp.identity(system.n, format="csc", dtype=complex) if system.E is None else sp.csc_matrix(system.E, dtype=complex)
    x = spla.spsolve((1j * omega) * E - A, G[:, 0].astype(complex))
    return float(np.linalg.norm(np.asarray(system.C @ x).ravel()))


def closed_loop_response(system: LinearSystem, controller: Controller, G: np.ndarray, profile: np.ndarray,
                         Ts: float, method: str = "auto") -> np.ndarray | None:
    """Outputs y_k (K, p) of the deployed loop on the full model driven only by w_k = profile_k
    through G (N×q): from rest, y_ref = 0, no noise, no limits beyond the controller's own;
    None when the loop diverges. profile: (K, q). Cost: K closed-loop steps (one stepper on [B G])."""
    return _response_from_rest(system, controller, np.zeros((profile.shape[0], system.p)), (G, profile), Ts, method)


def reference_response(system: System, controller: Controller, Y_ref: np.ndarray, Ts: float,
                       method: str = "auto") -> np.ndarray | None:
    """Outputs y_k (K, p) of the deployed loop on the full model following ``Y_ref`` (K, p)
    alone: from rest, no noise, no disturbance, no limits beyond the controller's own; None
    when the loop diverges. Cost: K closed-loop steps."""
    return _response_from_rest(system, controller, Y_ref, None, Ts, method)


def _response_from_rest(system: System, controller: Controller, Y_ref: np.ndarray,
                        forcing: tuple[np.ndarray, np.ndarray] | None, Ts: float, method: str) -> np.ndarray | None:
    K = Y_ref.shape[0]
    signals = runner.ScenarioSignals("response from rest", system, Ts, np.arange(K) * Ts, Y_ref, None, None, None,
                                     forcing, {"start": 0.0}, K * Ts, method)
    res = runner.run(signals, controller.policy(), clip=False, oracle_state=controller.needs_full_state)
    return res.Y[: res.steps] if res.stable else None


def closed_loop_peak(system: LinearSystem, controller: Controller, G: np.ndarray, profile: np.ndarray,
                     Ts: float, method: str = "auto") -> float:
    """max_k ‖y_k‖₂ of :func:`closed_loop_response` (inf when the loop diverges)."""
    Y = closed_loop_response(system, controller, G, profile, Ts, method)
    return math.inf if Y is None else float(np.max(np.linalg.norm(Y, axis=1)))


def healthy_directions(rom: LinearROM, snapshots: np.ndarray | None, *, noise_level: float,
                       rtol: float) -> np.ndarray | None:
    """H: the directions the healthy loop's states (N×K, at the monitor's samples) occupy outside
    span Φ, as the monitor adds them to its angle reference
    (:func:`~aurora_flow.algorithms.subspace.directions_outside` with the monitor's
    ``snapshot_noise`` and ``rank_rtol``). N×k; None without snapshots or basis."""
    if snapshots is None or rom.basis is None:
        return None
    return directions_outside(snapshots, np.linalg.qr(rom.basis)[0], noise_level=noise_level, rtol=rtol)


def angle_reference(rom: LinearROM, healthy: np.ndarray | None) -> np.ndarray | None:
    """Orthonormal basis of span[Φ, H], the monitor's θ_prin reference; None without a basis."""
    if rom.basis is None:
        return None
    Q = np.linalg.qr(rom.basis)[0]
    return Q if healthy is None or not healthy.shape[1] else np.hstack([Q, healthy])


def window_angles(reference: np.ndarray, samples: np.ndarray, sample_steps: np.ndarray, ends: np.ndarray,
                  span: int, *, noise_level: float, rtol: float) -> np.ndarray:
    """The largest principal angle (radians) between span ``reference`` and each window's states:
    window j holds the samples (columns of ``samples``, N×K, taken at ``sample_steps``) in
    [ends[j] − span, ends[j]), truncated as the monitor truncates (``noise_level``, ``rtol``:
    :func:`~aurora_flow.algorithms.subspace.principal_angles`), which makes this the monitor's
    θ_prin of an unsupervised run. A window whose numerical rank exceeds dim span ``reference``
    cannot lie in it although every one of the min(dims) angles may be 0 (the angle's blind
    spot, which the monitor covers with its rank test): π/2. NaN for a window without samples,
    0 for one of zero states. Cost O(N (r + K_w) K_w) per window."""
    out = np.full(len(ends), np.nan)
    for j, end in enumerate(ends):
        sel = (sample_steps >= end - span) & (sample_steps < end)
        if not np.any(sel):
            continue
        X = samples[:, sel]
        if not np.any(X):
            out[j] = 0.0
        elif numerical_rank(X, noise_level=noise_level, rtol=rtol) > reference.shape[1]:
            out[j] = math.pi / 2
        else:
            out[j] = float(principal_angles(reference, X, noise_level=noise_level, rtol=rtol)[0])
    return out


def first_degraded(errors: np.ndarray, target: float, persistence: int = 3) -> int | None:
    """Index of the first window whose median ē_w over the last ``persistence`` windows
    (``errors`` in order, NaN where undefined) reaches ``target``; None when none does: the rule
    an injection is sized by. Cost O(windows)."""
    for j in range(persistence - 1, len(errors)):
        if np.nanmedian(errors[j - persistence + 1 : j + 1]) >= target:
            return j
    return None


@dataclass(frozen=True)
class InjectionContext:
    """What an injector sizes its fault on (:func:`build_plan`'s keywords): the perturbed plant,
    the deployed ROM and controller, the trial's horizon (``n_steps``, ``onset``, ``window`` in
    control steps), its reference, the actuator limits and the healthy loop's levels.
    ``output_scale`` replaces max|y_ref| as the size of the outputs (a regulation loop, y_ref ≡ 0:
    its healthy RMS output); ``healthy_input_peak`` (m,): max_k |u_k,i| of the healthy loop, what
    C3 sizes its demand shift on; ``healthy_gain``: RMS‖y‖ / RMS‖x‖ of the healthy loop, the
    observability C1's direction is matched to; ``ramp``: (parameter, rate per second, s* or None)
    of the sized C2 ramp (the probe's rate; s* where the probe first degrades,
    :func:`first_degraded`; None: not held), required for C2 without ``ramp_per_window``;
    ``tau_estimate``: τ̂, the classifier's calibration rule on the healthy windows, and
    ``healthy_e_bar``: their median ē_w (C1's and a regulation C3's sizing; None: ignored);
    ``healthy_outside``: H of :func:`healthy_directions`, which C1's direction avoids (None: span
    Φ alone); ``reference_shift``: (ω rad/s, relative amplitude) of C3's sized reference shift,
    required for that injection."""

    system: LinearSystem
    rom: LinearROM
    controller: Controller
    Ts: float
    n_steps: int
    onset: int
    window: int
    Y_ref: np.ndarray
    u_max: np.ndarray | None
    output_scale: float | None = None
    simulation: str = "auto"
    healthy_input_peak: np.ndarray | None = None
    healthy_gain: float | None = None
    ramp: tuple[str, float, float | None] | None = None
    tau_estimate: float | None = None
    healthy_e_bar: float | None = None
    healthy_outside: np.ndarray | None = None
    reference_shift: tuple[float, float] | None = None

    @property
    def output_amplitude(self) -> float:
        """The size of the outputs an injection is scaled to."""
        return self.output_scale if self.output_scale is not None else (float(np.max(np.abs(self.Y_ref))) or 1.0)


def fade_in(n_steps: int, onset: int, window: int) -> np.ndarray:
    """h_k (n_steps,): 0 before the onset, ½(1 − cos(π s)) over the window after it (s the
    fraction of the window elapsed), then 1 — an injection switched on without ringing the
    lightly damped modes."""
    s = (np.arange(n_steps) - onset) / float(window)
    return np.where(s < 0, 0.0, np.where(s < 1, 0.5 * (1.0 - np.cos(math.pi * np.clip(s, 0, 1))), 1.0))


def inject_forcing(fault: Mapping[str, Any], ctx: InjectionContext) -> dict[str, Any]:
    """C1's persistent forcing: the FaultPlan fields G, W.

    w(t) = a·h(t − t_onset) through G = −A d moves the equilibrium by d·w; h(s) = ½(1 − cos(π s/T_w))
    over one window, then 1 (a load switched on without ringing the lightly damped modes).
    d ⟂ span Φ (the paper's words), ⟂ H (the healthy loop's own out-of-span directions, which the
    monitor adds to its angle reference) and ⟂ Ψ where N leaves room (:func:`_avoided_basis`);
    d = normalize(cos β·c + sin β·g) mixes the most observable discarded direction c and a generic
    one g so that ‖C d‖ matches the healthy output-to-state gain: C1 must show in the outputs
    (ρ̄_w) and in the state (θ_prin). a is sized on the closed loop, which amplifies truncated
    directions (:func:`closed_loop_peak`): a peak deviation of max(0.5·mag, (1 + 0.5·mag)·τ̂)
    times the output amplitude; the scenario then scales it up until ē_w reaches the target."""
    seed, mag = int(fault.get("seed", 0)), float(fault.get("magnitude", 1))
    system, onset, ref_amp = ctx.system, ctx.onset, ctx.output_amplitude
    if not isinstance(system, LinearSystem) or not isinstance(ctx.rom, LinearROM):
        raise ValueError(f"C1 forcing: the state-space channel G = −A d needs a linear full-order model and ROM "
                         f"({system.metadata.name!r} / {ctx.rom.method!r}); a nonlinear plant's stepper takes "
                         "no state forcing")
    G = orthogonal_forcing(system, ctx.rom, seed, ctx.healthy_gain, ctx.healthy_outside)
    h = fade_in(ctx.n_steps, onset, ctx.window)
    # a small probe keeps the controller's own input clipping out of the (linear) response
    probe = 1e-6 * ref_amp / max(forced_gain(system, G, 0.0), 1e-300)
    peak = closed_loop_peak(system, ctx.controller, G, probe * h[onset:, None], ctx.Ts, ctx.simulation) / probe
    if not math.isfinite(peak) or peak <= 0.0:
        raise ValueError(f"C1 forcing: the deployed loop's response to the forcing is {peak} (cannot size it)")
    deviation = max(0.5 * mag, (1.0 + 0.5 * mag) * (ctx.tau_estimate or 0.0)) * ref_amp
    return {"G": G, "W": (deviation / peak) * h[:, None]}


def inject_ramp(fault: Mapping[str, Any], ctx: InjectionContext) -> dict[str, Any]:
    """C2's ramp of a declared physical parameter: the FaultPlan's ramp fields.

    The sized ramp (``ctx.ramp``) comes from a probe, the same trial unsupervised ramping to 8×
    (or 1/8 by the seed's parity): its rate, held at the scale s* where the probe first degrades,
    so a response can recover. The probe reads θ_prin window by window (:func:`window_angles`) and
    prefers a drift that stays in span Φ, as the protocol asks. A ramped loop's error depends on
    the rate, so frozen-parameter loops are no substitute. ``ramp_per_window`` replaces the sizing
    by a fixed rate per window; the operators update every ``ramp_every`` steps."""
    seed, mag = int(fault.get("seed", 0)), float(fault.get("magnitude", 1))
    every = int(fault.get("ramp_every", ctx.window))
    if fault.get("ramp_per_window") is not None:  # a fixed rate, continued to the end
        param = ramp_parameter(fault, ctx.system)
        per_window = float(fault["ramp_per_window"]) * mag
        return {"ramp_parameter": param, "ramp_rate": ramp_sign(seed) * per_window / (ctx.window * ctx.Ts),
                "ramp_every": every, "ramp_steps": None}
    if ctx.ramp is None:
        raise ValueError("C2 injection: a sized ramp (rate, end scale) or ramp_per_window is required")
    param, rate, end = ctx.ramp
    steps = None
    if end is not None:  # held at s*: after the last operator update that has not passed it
        steps = every * int(math.floor((end - 1.0) / (rate * ctx.Ts * every) + 1e-9))
    return {"ramp_parameter": param, "ramp_rate": rate, "ramp_every": every, "ramp_steps": steps}


def c3_injection(fault: Mapping[str, Any], u_max: np.ndarray | None) -> str:
    """Which of the protocol's C3 injections a trial uses: the fault's ``c3_injection``
    ("limit_cut" or "reference_shift"), else the limit cut where the system declares actuator
    limits and the reference shift where it declares none."""
    chosen = fault.get("c3_injection") or ("limit_cut" if u_max is not None else "reference_shift")
    if chosen not in ("limit_cut", "reference_shift"):
        raise ValueError(f"c3_injection: {chosen!r} is not 'limit_cut' or 'reference_shift'")
    return str(chosen)


def inject_control_fault(fault: Mapping[str, Any], ctx: InjectionContext) -> dict[str, Any]:
    """C3's injection (:func:`c3_injection`): :func:`inject_limit_cut` or :func:`inject_reference_shift`."""
    if c3_injection(fault, ctx.u_max) == "reference_shift":
        return inject_reference_shift(fault, ctx)
    return inject_limit_cut(fault, ctx)


def shift_amplitudes(Y_ref: np.ndarray, onset: int, seed: int) -> np.ndarray:
    """Per reference channel, the signed level C3's reference shift is scaled to (p,): the
    channel's level before the onset, max_k |y_ref,k,i| (0 on a channel regulated to zero), with
    the sign of bit i − 1 of the seed for channel i ≥ 1, so the seeds shift a multi-output
    reference in different directions (in phase, in opposition)."""
    levels = np.max(np.abs(Y_ref[:onset]), axis=0) if onset > 0 else np.zeros(Y_ref.shape[1])
    signs = np.array([1.0] + [-1.0 if (seed >> (i - 1)) & 1 else 1.0 for i in range(1, levels.size)])
    return signs * levels


def shift_frequencies(omega0: float, Ts: float) -> np.ndarray:
    """The frequencies C3's reference shift tries, in order: ω₀ times powers of √2, up to
    π / (10 Ts) (ten control steps per half period)."""
    top = math.pi / (SHIFT_MIN_STEPS_PER_HALF_PERIOD * Ts)
    if not (math.isfinite(omega0) and 0 < omega0 < top):
        return np.array([top])
    n = math.floor(math.log(top / omega0) / math.log(SHIFT_FREQUENCY_RATIO) + 1e-9)
    return omega0 * SHIFT_FREQUENCY_RATIO ** np.arange(n + 1)


def shift_profile(n_steps: int, onset: int, window: int, omega: float, Ts: float, levels: np.ndarray,
                  relative: float) -> np.ndarray:
    """The reference offset (n_steps, p) of C3's reference shift: relative·level_i·h(t)·sin(ω(t − t_onset))
    on every channel, h the half-cosine fade-in over one window (as C1's forcing), 0 before the onset."""
    k = np.arange(n_steps) - onset
    wave = fade_in(n_steps, onset, window) * np.sin(omega * Ts * np.maximum(k, 0))
    return relative * wave[:, None] * np.asarray(levels, dtype=float)[None, :]


def inject_reference_shift(fault: Mapping[str, Any], ctx: InjectionContext) -> dict[str, Any]:
    """C3's second injection, "the reference is shifted to a region where the current controller
    has insufficient gain without altering the plant": the FaultPlan's ``reference_offset``.

    A linear loop's gain does not depend on the level, so the region is a frequency: from the
    onset, y_ref gains a sinusoid of up to REFERENCE_SHIFT times each channel's signed level
    (:func:`shift_amplitudes`, :func:`shift_profile`). The scenario sizes it
    (``ctx.reference_shift``): the lowest of :func:`shift_frequencies` from max(1/τ_cl, 2π/T_w)
    (the loop's bandwidth scale; at least a period per window, so ē_w does not swing with the
    phase) at which ē_w (median of three windows) reaches (1 + 0.5·mag)·max(τ̂, e_hi), the level
    Definition 1's C3 acts on, and there the least amplitude that reaches it. The lowest
    frequency, because the ROM stays accurate longest there."""
    if ctx.reference_shift is None:
        raise ValueError("C3 reference shift: a sized shift (frequency, amplitude) is required")
    omega, relative = ctx.reference_shift
    levels = shift_amplitudes(ctx.Y_ref, ctx.onset, int(fault.get("seed", 0)))
    return {"reference_offset": shift_profile(ctx.n_steps, ctx.onset, ctx.window, omega, ctx.Ts, levels, relative)}


def inject_limit_cut(fault: Mapping[str, Any], ctx: InjectionContext) -> dict[str, Any]:
    """C3's actuator-limit cut and demand shift: the FaultPlan's factors.

    Limits × 0.6; where the healthy loop's peak inputs stay inside the cut limits, the demand is
    shifted so they need (1 + 0.5·mag) times the remaining authority: the reference on a tracking
    loop, the disturbance on a regulation loop (y_ref ≡ 0), there by at least (1 + 0.5·mag)·τ̂/ē_h
    since its ē_w grows with the disturbance it rejects (ē_h: the healthy windows' median)."""
    mag = float(fault.get("magnitude", 1))
    if ctx.u_max is None:
        raise ValueError("C3 limit cut: the system declares no actuator limits (use c3_injection: reference_shift)")
    factor = 0.6
    demand = 1.0
    if ctx.healthy_input_peak is not None:
        need = float(np.max(ctx.healthy_input_peak / (factor * np.abs(ctx.u_max))))
        target = 1.0 + 0.5 * mag
        if 0 < need < target:
            demand = target / need
    if ctx.output_scale is not None and ctx.tau_estimate and ctx.healthy_e_bar:
        demand = max(demand, (1.0 + 0.5 * mag) * ctx.tau_estimate / ctx.healthy_e_bar)
    key = "disturbance_factor" if ctx.output_scale is not None else "reference_factor"
    return {"limit_factor": factor, key: demand}


def ramp_parameter(fault: Mapping[str, Any], system: LinearSystem) -> str:
    """The parameter a fixed-rate C2 trial ramps: ``parameter``, else the system's first."""
    return ramp_candidates(fault, system)[0]


def ramp_candidates(fault: Mapping[str, Any], system: LinearSystem) -> list[str]:
    """The parameters a sized C2 trial may ramp, in the order they are probed: ``parameter``
    alone when given, else every declared parameter in declaration order."""
    if fault.get("parameter"):
        return [str(fault["parameter"])]
    if not system.parameters:
        raise ValueError(f"system {system.metadata.name!r} declares no physical parameter to ramp")
    return [p.name for p in system.parameters]


def ramp_sign(seed: int) -> float:
    """The C2 ramp's direction: increasing for an even seed, decreasing for an odd one."""
    return 1.0 if seed % 2 == 0 else -1.0
