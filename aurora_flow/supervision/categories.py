"""The diagnostic categories of paper Definition 1, declared once.

Each :class:`DiagnosticCategory` holds what the rest of the supervision reads from it:

- its **evidence rule** on a degraded window (ē_w > τ) in its residual **zone** — ρ̄_w > ρ_hi
  (the ROM is inadequate: C1, C2) or ρ̄_w < ρ_lo (the ROM is accurate: C3) — and its
  **confirmation** (persistence over consecutive windows, or C2's strictly rising ρ̄);
  the classifier (:mod:`aurora_flow.supervision.classifier`) checks the categories of a zone
  in declaration order, and the first whose evidence holds is the candidate;
- its **response recipe**: the operation of the :class:`~aurora_flow.supervision.responses.Redesigner`
  (``enrich`` and ``rls_update`` re-execute an adaptation node and the control node through the
  engine, ``retune`` the control node) and the event it is recorded as;
- its **fault injector** for the routing experiment (:mod:`aurora_flow.supervision.faults`) and
  the **premise** a trial must meet to be scored (:mod:`aurora_flow.supervision.protocol`);
- its **label**, for reports and the CLI.

A fault trial (:data:`FAULT_TRIALS`) injects one or more categories; its ground truth is the
first (``mixed``: C1 and C2 together, C1 the primary source). A new category is one more entry
here (and a Redesigner operation if no existing one fits); the classifier, the runtime, the
fault trials, the API and the CLI read the tables.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:  # the table itself imports nothing numeric, so the CLI can read it at once
    from aurora_flow.supervision.thresholds import SupervisorThresholds
    from aurora_flow.supervision.monitor import WindowMetrics
    from aurora_flow.supervision.plan import FaultPlan

Zone = Literal["rom_inadequate", "rom_accurate"]


@dataclass(frozen=True)
class Evidence:
    """A category's evidence on one window: ``extra`` goes into the diagnosis; ``counts`` False
    is evidence below the category's level (pending, its persistence restarts)."""

    extra: Mapping[str, Any]
    counts: bool = True


@dataclass(frozen=True)
class Response:
    """A category's response recipe: the Redesigner ``operation`` (module docstring), the event
    name per evidence ``cause`` (key None: any cause), the setting that bounds the responses asked
    for in one run (None: unbounded), whether it needs the RLS estimator (a ROM linear in its
    operators, :class:`~aurora_flow.contracts.LinearInOperators`) and whether it needs a linear
    ROM (enrichment projects a linear full-order model)."""

    operation: Literal["enrich", "rls_update", "retune", "retrain"]
    events: Mapping[str | None, str]
    max_attempts_setting: str | None = None
    needs_estimator: bool = False
    needs_linear_rom: bool = False

    def event(self, evidence: Mapping[str, Any]) -> str:
        return self.events.get(evidence.get("cause"), self.events.get(None, self.operation))


Rule = Callable[["WindowMetrics", "SupervisorThresholds", "bool | None"], "Evidence | None"]
Confirmation = Callable[[int, Sequence[float], "SupervisorThresholds"], bool]


@dataclass(frozen=True)
class DiagnosticCategory:
    """One row of Definition 1 (module docstring)."""

    name: str
    label: str
    rule: str
    zone: Zone
    evidence: Rule
    confirmed: Confirmation
    response: Response
    injector: str  # "module:function" (fault, InjectionContext) -> FaultPlan fields, imported on use
    premise: str  # "module:function" (windows, thresholds, τ) -> None if the protocol was met, else why

    def inject(self, fault: Mapping[str, Any], context: Any) -> dict[str, Any]:
        return _load(self.injector)(fault, context)

    def premise_unmet(self, windows: Sequence[WindowMetrics], thresholds: SupervisorThresholds,
                      tau: float) -> str | None:
        """Why a trial of this category did not do what the protocol says (None: it did)."""
        return _load(self.premise)(windows, thresholds, tau)


def _load(target: str) -> Callable[..., Any]:
    module, _, function = target.partition(":")
    return getattr(importlib.import_module(module), function)


def _subspace_evidence(m: WindowMetrics, t: SupervisorThresholds, margins_ok: bool | None) -> Evidence | None:
    if m.rank is None or m.theta_max is None:
        return None
    if m.rank >= m.order + t.rank_margin(m.order) or m.theta_max > math.radians(t.theta_thr_deg):
        return Evidence({})
    return None


def _parametric_evidence(m: WindowMetrics, t: SupervisorThresholds, margins_ok: bool | None) -> Evidence | None:
    if m.rank is None or m.theta_max is None:
        return None
    if m.rank <= m.order + t.c2_rank_slack and m.theta_max <= math.radians(t.theta_thr_deg):
        return Evidence({})
    return None


def _control_evidence(m: WindowMetrics, t: SupervisorThresholds, margins_ok: bool | None) -> Evidence | None:
    if m.e_bar <= t.e_hi:
        return Evidence({"reason": "below_e_hi"}, counts=False)
    if m.s_bar > t.saturation_hi:
        return Evidence({"cause": "saturation"})
    if margins_ok is False:
        return Evidence({"cause": "margins"})
    if t.c3_gain_cause:  # an accurate ROM rules out C1/C2 (Proposition 1, Case 1): the gain falls short
        return Evidence({"cause": "gain"})
    return None


def _rising(history: Sequence[float], windows: int) -> bool:
    return len(history) >= windows and all(b > a for a, b in zip(history, history[1:]))


CATEGORIES: dict[str, DiagnosticCategory] = {c.name: c for c in (
    DiagnosticCategory(
        "C1", "subspace inadequacy",
        "ρ̄_w > ρ_hi and (rank ≥ r + max(2, ⌈0.2r⌉) or θ_prin > θ_thr), for c1_windows consecutive windows",
        "rom_inadequate", _subspace_evidence, lambda n, h, t: n >= t.c1_windows,
        Response("enrich", {None: "enrichment"}, needs_linear_rom=True),
        "aurora_flow.supervision.faults:inject_forcing", "aurora_flow.supervision.protocol:subspace_premise"),
    DiagnosticCategory(
        "C2", "parametric drift",
        "ρ̄_w > ρ_hi, rank ≤ r + 1 and θ_prin ≤ θ_thr, and ρ̄_w rose strictly over c2_windows windows",
        "rom_inadequate", _parametric_evidence, lambda n, h, t: _rising(h, t.c2_windows),
        Response("rls_update", {None: "rls_update"}, needs_estimator=True),
        "aurora_flow.supervision.faults:inject_ramp", "aurora_flow.supervision.protocol:parametric_premise"),
    DiagnosticCategory(
        "C3", "control inadequacy",
        "ρ̄_w < ρ_lo, ē_w > e_hi and (s̄_w > 0.3 or a margin deficit, or with c3_gain_cause neither), "
        "for c3_windows consecutive windows",
        "rom_accurate", _control_evidence, lambda n, h, t: n >= t.c3_windows,
        Response("retune", {"saturation": "retune_rho_down", "margins": "retune_rho_up", "gain": "retune_rho_down"},
                 max_attempts_setting="c3_max_attempts"),
        "aurora_flow.supervision.faults:inject_control_fault", "aurora_flow.supervision.protocol:control_premise"),
)}

#: Ablation B's one answer to every detected degradation (``supervision.routing: retrain``): the
#: design procedure again on the plant as it is, whatever the category
RETRAIN = Response("retrain", {None: "retrain"})

#: The fault trials of the routing experiment: the categories each injects (truth: the first).
FAULT_TRIALS: dict[str, tuple[str, ...]] = {"C1": ("C1",), "C2": ("C2",), "C3": ("C3",), "mixed": ("C1", "C2")}


def in_zone(zone: Zone) -> list[DiagnosticCategory]:
    """The categories of a residual zone, in the order Definition 1 checks them."""
    return [c for c in CATEGORIES.values() if c.zone == zone]


def single_trials(zone: Zone) -> tuple[str, ...]:
    """The fault trials that inject one category of ``zone`` (what a sweep of that zone's
    thresholds is scored on: ρ_hi and θ_thr move the ROM-inadequate categories)."""
    return tuple(t for t, cats in FAULT_TRIALS.items() if len(cats) == 1 and CATEGORIES[cats[0]].zone == zone)


def truth(trial: str) -> str:
    """Ground-truth label of a fault trial: the first category it injects."""
    return FAULT_TRIALS[trial][0]


def build_plan(fault: Mapping[str, Any], **context: Any) -> FaultPlan:
    """The :class:`FaultPlan` of one trial: the injections of its categories, composed
    (``context``: the fields of :class:`~aurora_flow.supervision.faults.InjectionContext`)."""
    from aurora_flow.supervision.faults import InjectionContext
    from aurora_flow.supervision.plan import FaultPlan

    trial = fault["category"]
    if trial not in FAULT_TRIALS:
        raise ValueError(f"unknown fault category {trial!r} (expected one of {tuple(FAULT_TRIALS)})")
    ctx = InjectionContext(**context)
    fields: dict[str, Any] = {"category": trial, "onset": ctx.onset}
    for name in FAULT_TRIALS[trial]:
        fields |= CATEGORIES[name].inject(fault, ctx)
    return FaultPlan(**fields)
