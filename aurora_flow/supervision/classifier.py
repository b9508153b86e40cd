"""Degradation-source classification, paper Definition 1 (with Remark "Indeterminate Cases" and
"Instability Handling"), applied window by window to :class:`~aurora_flow.supervision.monitor.WindowMetrics`.

Rules, in the order they are checked for each window (r = ROM order of the window):

1. Instability: ρ̂_w > 1.02 over 2 consecutive windows that share no sample → ``instability``
   (revert + emergency): with windows closing every hop < W samples that is every window from
   the first to the one ⌈W/hop⌉ later (``windows_per_length``; docs/readings.md §6). Two
   overlapping windows fit ρ̂ on nearly the same samples, and a forced transient — an unmeasured
   load ramping in — reads as growth for about one window length; an unstable loop keeps growing
   in fresh data. A degraded window while instability is being confirmed reports ``pending``
   (no other route is taken).
2. Calibration (docs/readings.md §5): if τ is not configured, it is set from the first
   ``calibration_windows`` windows after deployment,
   τ = max(tau_factor · q_{tau_quantile}(ē_w), tau_floor) — a high quantile, not the median:
   a healthy loop's ē_w swings with noise-driven lightly damped modes, and a multiple of the
   median fires on them. Those windows report ``none``.
3. No degradation (ē_w ≤ τ or NaN) → ``none``; all persistence counters restart.
4. ρ̄_w > ρ_hi (ROM-related):
   - C1 evidence: rank ≥ r + max(2, ⌈0.2 r⌉) or θ_prin > θ_thr; ``C1`` once it holds for
     3 consecutive degraded windows (``pending`` before);
   - C2 evidence: rank ≤ r + 1 and θ_prin ≤ θ_thr; ``C2`` when in addition ρ̄ rose strictly over
     the last 3 consecutive windows (``pending`` otherwise);
   - neither (r + 1 < rank < r + margin with a small angle, or no snapshots) → ``indeterminate``.
5. ρ̄_w < ρ_lo (ROM accurate): ``C3`` when ē_w > e_hi and (s̄_w > 0.3 or the caller reports a
   robustness-margin deficit) for 2 consecutive windows; ē_w ≤ e_hi → ``pending``; ē_w > e_hi
   without either cause → ``indeterminate`` (no response named; persistent, it escalates), or
   ``C3`` with cause "gain" under ``c3_gain_cause`` (Proposition 1's Case 1, docs/readings.md §19).
6. ρ_lo ≤ ρ̄_w ≤ ρ_hi (or ρ̄ NaN) → ``indeterminate``.
7. More than 5 consecutive ``indeterminate`` windows → ``escalate`` (Central Agent redesign).

Rules 4 and 5 are the rows of :mod:`aurora_flow.supervision.categories` (evidence, zone,
confirmation), checked zone by zone in declaration order; this module holds the rest.

After a decisive diagnosis (C1, C2, C3, escalate, instability) the counters restart, so a response
is asked for once; the caller resets the classifier when it deploys a new ROM/controller (τ is
kept: re-calibrating on a degraded loop would hide the degradation).
The rule uses only the monitored metrics: no per-system branch, no fault ground truth.

Hand-written: the rule itself is the paper's contribution; there is nothing to reuse.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from aurora_flow.supervision.categories import CATEGORIES, in_zone
from aurora_flow.supervision.monitor import WindowMetrics
from aurora_flow.supervision.thresholds import SupervisorThresholds

#: A window's outcome: "none", "pending", "indeterminate", "escalate", "instability" or a
#: declared category's name (:data:`~aurora_flow.supervision.categories.CATEGORIES`).
Category = str
#: Outcomes that act (besides the declared categories): revert, or hand over to the Central Agent.
ESCALATIONS: frozenset[str] = frozenset({"escalate", "instability"})


def is_decisive(category: str) -> bool:
    """Whether a window's outcome asks for action: a declared category or an escalation."""
    return category in CATEGORIES or category in ESCALATIONS


#: Why a degraded window is indeterminate, by residual zone (None: ρ_lo ≤ ρ̄_w ≤ ρ_hi or NaN).
INDETERMINATE_REASON = {"rom_inadequate": "rom_residual_high_subspace_unresolved",
                        "rom_accurate": "low_residual_without_cause", None: "residual_in_indeterminate_zone"}


@dataclass(frozen=True)
class Diagnosis:
    """Outcome for one window: category, window index, global step, and the evidence used."""

    category: Category
    window: int
    step: int
    evidence: dict[str, Any] = field(default_factory=dict)

    @property
    def decisive(self) -> bool:
        return is_decisive(self.category)


class DegradationClassifier:
    """Stateful Definition-1 classifier; feed windows in order with :meth:`update`."""

    def __init__(self, thresholds: SupervisorThresholds | None = None, *, windows_per_length: int = 1) -> None:
        self.thresholds = thresholds or SupervisorThresholds()
        if windows_per_length < 1:
            raise ValueError(f"windows_per_length must be ≥ 1, got {windows_per_length}")
        # instability is confirmed on windows that share no sample: the first, the one a window
        # length later, and every window between them
        self._unstable_needed = (self.thresholds.instability_windows - 1) * windows_per_length + 1
        self._tau: float | None = self.thresholds.tau
        self._calib: list[float] = []
        self.reset()

    @property
    def tau(self) -> float | None:
        """Current degradation threshold τ (None while calibrating)."""
        return self._tau

    def reset(self) -> None:
        """Restart all persistence counters and the ρ̄ history; τ is kept."""
        self._n_unstable = 0
        self._persistence: dict[str, int] = dict.fromkeys(CATEGORIES, 0)
        self._n_indet = 0
        self._rho_hist: deque[float] = deque(maxlen=self.thresholds.c2_windows)

    def _restart(self) -> None:
        self._persistence = dict.fromkeys(CATEGORIES, 0)
        self._n_indet = 0

    def update(self, m: WindowMetrics, *, margins_ok: bool | None = None) -> Diagnosis:
        """Classify one window. ``margins_ok=False`` reports a robustness-margin deficit of the
        active controller (counted as C3 cause); None/True: no deficit known. Cost O(1)."""
        t = self.thresholds
        ev: dict[str, Any] = {**m.to_dict(), "tau": self._tau}

        def out(cat: Category, **extra: Any) -> Diagnosis:
            if is_decisive(cat):
                self._restart()
                self._rho_hist.clear()
            return Diagnosis(cat, m.index, m.step, {**ev, **extra})

        self._rho_hist.append(m.rho_bar)
        self._n_unstable = self._n_unstable + 1 if m.rho_hat > t.instability_rho else 0
        if self._n_unstable >= self._unstable_needed:
            self._n_unstable = 0
            return out("instability", unstable_windows=self._unstable_needed)

        if self._tau is None:
            if math.isfinite(m.e_bar):
                self._calib.append(m.e_bar)
            if len(self._calib) >= t.calibration_windows:
                self._tau = max(t.tau_factor * float(np.quantile(self._calib, t.tau_quantile)), t.tau_floor)
            return out("none", calibrating=True, tau=self._tau)

        if not (math.isfinite(m.e_bar) and m.e_bar > self._tau):
            self._restart()
            return out("none")
        if self._n_unstable > 0:  # instability takes precedence: await its confirmation
            return out("pending", candidate="instability", unstable_windows=self._n_unstable)

        rho = m.rho_bar
        # NaN (no prediction) compares false: no zone; +∞ (a diverged prediction) is above ρ_hi
        zone = "rom_inadequate" if rho > t.rho_hi else "rom_accurate" if rho < t.rho_lo else None
        for category in in_zone(zone) if zone else ():
            found = category.evidence(m, t, margins_ok)
            if found is None:
                continue
            self._n_indet = 0
            count = self._persistence[category.name] + 1 if found.counts else 0
            self._persistence = dict.fromkeys(CATEGORIES, 0) | {category.name: count}
            history = list(self._rho_hist)
            extra = dict(found.extra) | {"persistence": count, "rho_history": history}
            if found.counts and category.confirmed(count, history, t):
                return out(category.name, **extra)  # type: ignore[arg-type]
            return out("pending", candidate=category.name, **extra)
        self._persistence = dict.fromkeys(CATEGORIES, 0)
        return self._indeterminate(out, INDETERMINATE_REASON[zone])

    def _indeterminate(self, out: Any, reason: str) -> Diagnosis:
        self._n_indet += 1
        if self._n_indet > self.thresholds.indeterminate_limit:
            return out("escalate", reason=reason, indeterminate_windows=self._n_indet)
        return out("indeterminate", reason=reason, indeterminate_windows=self._n_indet)
