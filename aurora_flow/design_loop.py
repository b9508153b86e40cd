"""The design loop (Algorithm 1, Phase 1): what is diagnosed, which node is redesigned, and η.

After each design the evidence is read from the run itself (:func:`evidence`): the ROM's
accuracy ε — its relative output error on the unseen validation experiment (``l2_error``, or
``nrmse`` for a nonlinear ROM), the design-time reading of Definition 1's ROM residual ρ̄
(docs/readings.md §13) — the failed named checks, the mean saturation of the evaluation and,
with a reference design, J/J*. Definition 1's zones route it:

- ε > ρ_hi, or a failed accuracy check (``l2_error``, ``hinf_relative``, ``nrmse``): **C1**, the
  ROM's subspace is inadequate → the ROM node's ``order`` becomes ⌈growth·r⌉ (≤ N), and if that
  is rejected ⌈growth²·r⌉ (J need not fall monotonically with r);
- ρ_lo ≤ ε ≤ ρ_hi: **indeterminate** → escalate to the richer ROM as for C1;
- ε < ρ_lo (the ROM is accurate): **C3**, the controller is responsible → ρ × factor when a
  robustness check failed, a loop is unstable or the inputs saturate (s̄ > saturation_hi);
  ρ / factor otherwise, unless J/J* ≤ 1 + j_tolerance (the design is at its yardstick: stop);
- a routed response used up (rejected, or no option left) while J/J* > 1 + j_tolerance:
  **escalate** to the richer ROM (Remark "Indeterminate Cases": the Central Agent redesigns).

C2 (parametric drift) has no design-time meaning: the ROM is built at the nominal θ. The choice
among the :func:`candidates` is the LLM backend's (``choose("redesign", …)``; the rule-based one
applies the zones above); the loop keeps a redesign when it fails fewer named checks, or as
many and lowers the mean J_track by ``min_improvement`` (1 %); a rejected one is not offered
again. η(k) = (J⁽⁰⁾ − J⁽ᵏ⁾) / (J⁽⁰⁾ − J*) with J* the reference
design's at iteration 0, k90 the first k with η > 0.9 (:func:`efficiency`; Criterion 3).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from aurora_flow.online_efficiency import CAPTURE_TARGET
from aurora_flow.pipeline import Pipeline, from_spec
from aurora_flow.registry import Registry
from aurora_flow.spec import PipelineSpec
from aurora_flow.supervision.thresholds import SupervisorThresholds
from aurora_flow.verdict import rom_accuracy_check

#: ROM checks whose failure says the ROM is inaccurate (not, e.g., an unstable plant's ρ)
ACCURACY_CHECKS = ("l2_error", "hinf_relative", "nrmse")
#: control checks whose failure says the loop is fragile
ROBUSTNESS_CHECKS = ("gain_margin_db", "phase_margin_deg", "sigma_min_return_difference",
                     "closed_loop_spectral_radius", "full_order_spectral_radius")
STOP = "stop"
#: ROM params that choose the order other than ``order`` itself: unset when the loop sets the order
ORDER_CRITERIA = ("tol", "rel_tol", "energy")


@dataclass(frozen=True)
class Change:
    """One redesign: ``node``'s plugin parameter ``parameter`` from ``old`` to ``new``."""

    node: str
    parameter: str
    old: Any
    new: Any

    @property
    def label(self) -> str:
        return f"{self.node}.{self.parameter}={self.new:g}" if isinstance(self.new, float) else \
            f"{self.node}.{self.parameter}={self.new}"

    def to_dict(self) -> dict[str, Any]:
        return {"node": self.node, "parameter": self.parameter, "from": self.old, "to": self.new}


def evidence(record: Mapping[str, Any], pipeline: Pipeline) -> dict[str, Any]:
    """The facts a redesign is decided on (module docstring), from a run record."""
    thresholds = SupervisorThresholds(**pipeline.spec.supervision.threshold_overrides())
    rom_checks = (record.get("rom") or {}).get("validation") or []
    control_checks = (record.get("control") or {}).get("verification") or []
    check = rom_accuracy_check(record)
    accuracy = None if check is None else check["value"]
    scenarios = (record.get("evaluation") or {}).get("scenarios") or []
    saturation = [s.get("saturation_fraction", 0.0) for s in scenarios]
    failed_nodes = [n["id"] for n in record["nodes"] if n["status"] == "failed"]
    loop = pipeline.spec.design_loop
    control = pipeline.params.get(("control",))
    return {
        "rom_error": accuracy if isinstance(accuracy, float) else (math.inf if accuracy is not None else None),
        "rom_order": (record.get("rom") or {}).get("order"),
        "rom_failed_checks": [c["name"] for c in rom_checks if not c["passed"] and c["name"] in ACCURACY_CHECKS],
        "control_failed_checks": [c["name"] for c in control_checks
                                  if not c["passed"] and c["name"] in ROBUSTNESS_CHECKS],
        "unstable_scenarios": [s["name"] for s in scenarios if not s.get("stable", True)],
        "saturation": sum(saturation) / len(saturation) if saturation else 0.0,
        "j_track": (record.get("evaluation") or {}).get("j_track_mean"),
        "j_ratio": (record.get("evaluation") or {}).get("j_ratio"),
        "failed_nodes": failed_nodes,
        "rho": float(control.rho) if control is not None and hasattr(control, "rho") else None,
        "rho_lo": thresholds.rho_lo, "rho_hi": thresholds.rho_hi, "saturation_hi": thresholds.saturation_hi,
        "j_tolerance": loop.j_tolerance if loop is not None else 0.1,
    }


def candidates(pipeline: Pipeline, record: Mapping[str, Any], registry: Registry) -> list[Change]:
    """The redesigns the two nodes allow: a richer ROM (its ``order``), a gentler and a bolder ρ,
    each one and two steps away (a rejected first step is followed by the second)."""
    spec, loop = pipeline.spec, pipeline.spec.design_loop
    growth, factor = (loop.order_growth, loop.rho_factor) if loop is not None else (1.5, 4.0)
    out = []
    rom_fields = registry.get("rom_method", spec.rom.plugin).Params.model_fields
    order, n = (record.get("rom") or {}).get("order"), (record.get("system") or {}).get("n_states")
    if "order" in rom_fields and isinstance(order, int) and isinstance(n, int) and order < n:
        steps = sorted({min(n, math.ceil(growth**k * order)) for k in (1, 2)})  # J(r) need not be monotone
        out += [Change("rom", "order", order, new) for new in steps if new > order]
    control = pipeline.params[("control",)]
    if "rho" in type(control).model_fields:
        rho = float(control.rho)
        out += [Change("control", "rho", rho, rho * factor**k) for k in (1, 2)]
        out += [Change("control", "rho", rho, rho / factor**k) for k in (1, 2)]
    return out


def apply(pipeline: Pipeline, change: Change, registry: Registry) -> Pipeline:
    """The pipeline with ``change`` made (the plugin's params re-validated)."""
    spec = pipeline.spec
    section = getattr(spec, change.node)
    params = {k: v for k, v in pipeline.params[(change.node,)].model_dump(mode="json", exclude_unset=True).items()
              if not (change.parameter == "order" and k in ORDER_CRITERIA)} | {change.parameter: change.new}
    updated = spec.model_copy(update={change.node: section.model_copy(update={"params": params})})
    return from_spec(PipelineSpec.model_validate(updated.model_dump(mode="json", exclude_unset=True)), registry,
                     name=pipeline.filename)


def efficiency(j_values: Sequence[float], j_star: float | None) -> tuple[list[float | None], int | None]:
    """η(k) of the kept design's J after k iterations (``j_values``), and k90 (module docstring);
    None without J* < J⁽⁰⁾."""
    j0 = j_values[0]
    if j_star is None or not (math.isfinite(j0) and j0 > j_star):
        return [None] * len(j_values), None
    best, etas = j0, []
    for j in j_values:
        best = min(best, j) if math.isfinite(j) else best
        etas.append((j0 - best) / (j0 - j_star))
    k90 = next((k for k, eta in enumerate(etas) if eta > CAPTURE_TARGET), None)
    return etas, k90
