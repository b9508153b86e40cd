"""Whether a fault trial met the premise its category's protocol states (paper Sec. 5, "Diagnostic
Routing Validation"), read from the trial's own monitored windows.

A trial is scored against its injected category only if the injection did what the protocol
says it does; otherwise a miss says nothing about the classifier. The windows read are those
from the onset to the first decisive diagnosis (all later windows if there is none): after a
response acts, the loop is no longer the injected one.

- **C1**: "an external forcing … driving the trajectory out of the ROM subspace" — some degraded
  window (ē_w > τ) shows it: θ_prin > θ_thr or rank ≥ r + max(2, ⌈0.2r⌉).
- **C2**: "a ramp … while the system trajectory remains within span(Φ)" — some window is degraded
  and every window keeps θ_prin ≤ θ_thr and rank ≤ r + 1.
- **C3**: actuator limits cut (with a demand shift) or the reference shifted "without altering
  the plant" — some window is degraded and every degraded window keeps the ROM accurate,
  ρ̄_w < ρ_lo.

A premise returns None when met, else the reason. Hand-written: the protocol is the paper's.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from aurora_flow.supervision.categories import CATEGORIES
from aurora_flow.supervision.monitor import WindowMetrics
from aurora_flow.supervision.thresholds import SupervisorThresholds

Premise = Callable[[Sequence[WindowMetrics], SupervisorThresholds, float], "str | None"]


def _degraded(windows: Sequence[WindowMetrics], tau: float) -> list[WindowMetrics]:
    return [m for m in windows if math.isfinite(m.e_bar) and m.e_bar > tau]


def _outside_span(m: WindowMetrics, t: SupervisorThresholds) -> bool:
    """Definition 1's C1 reading of the snapshots (rank or angle)."""
    return CATEGORIES["C1"].evidence(m, t, None) is not None


def _inside_span(m: WindowMetrics, t: SupervisorThresholds) -> bool:
    """Definition 1's C2 reading of the snapshots (rank and angle)."""
    return CATEGORIES["C2"].evidence(m, t, None) is not None


def subspace_premise(windows: Sequence[WindowMetrics], t: SupervisorThresholds, tau: float) -> str | None:
    """C1: a degraded window whose trajectory left span Φ (module docstring)."""
    degraded = _degraded(windows, tau)
    if not degraded:
        return "the forcing never degraded the loop (ē_w ≤ τ in every window)"
    if not any(_outside_span(m, t) for m in degraded):
        return "no degraded window left span Φ (θ_prin ≤ θ_thr and rank < r + margin)"
    return None


def parametric_premise(windows: Sequence[WindowMetrics], t: SupervisorThresholds, tau: float) -> str | None:
    """C2: the drift degraded the loop while every window stayed in span Φ (module docstring)."""
    if not _degraded(windows, tau):
        return "the drift never degraded the loop (ē_w ≤ τ in every window)"
    left = [m for m in windows if not _inside_span(m, t)]
    if left:
        worst = max(left, key=lambda m: m.theta_max if m.theta_max is not None else math.inf)
        return (f"the trajectory left span Φ (window {worst.index}: θ_prin = "
                f"{'n/a' if worst.theta_deg is None else f'{worst.theta_deg:.3g}°'}, rank {worst.rank}, r = {worst.order})")
    return None


def control_premise(windows: Sequence[WindowMetrics], t: SupervisorThresholds, tau: float) -> str | None:
    """C3: the loop degraded while the ROM stayed accurate on every degraded window (module docstring)."""
    degraded = _degraded(windows, tau)
    if not degraded:
        return "the injection never degraded the loop (ē_w ≤ τ in every window)"
    inaccurate = [m for m in degraded if not m.rho_bar < t.rho_lo]
    if inaccurate:
        return (f"the ROM did not stay accurate: ρ̄_w = {max(m.rho_bar for m in inaccurate):.3g} ≥ ρ_lo on "
                f"{len(inaccurate)} of {len(degraded)} degraded windows")
    return None
