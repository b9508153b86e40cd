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
  ρ / factor when the loop is stable but decays slower than its radius bound; otherwise, unless
  J/J* ≤ 1 + j_tolerance (the design is at its yardstick: stop), a search along the trade-off
  ρ sets between bandwidth and robustness / noise (:class:`RhoSearch`):
  bolder (ρ / factor) first, gentler once the bolder side is closed, gentler only while the input
  weight is inactive (``input_cost_share`` < ``input_share_min``: the gain is at its
  cheap-control limit, so a smaller ρ cannot change it);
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
from aurora_flow.spec import DesignLoopSpec, PipelineSpec
from aurora_flow.supervision.thresholds import SupervisorThresholds
from aurora_flow.verdict import rom_accuracy_check

#: ROM checks whose failure says the ROM is inaccurate (not, e.g., an unstable plant's ρ)
ACCURACY_CHECKS = ("l2_error", "hinf_relative", "nrmse")
#: control checks whose failure says the loop is fragile
ROBUSTNESS_CHECKS = ("gain_margin_db", "phase_margin_deg", "sigma_min_return_difference",
                     "closed_loop_spectral_radius", "full_order_spectral_radius")
#: the loop-radius checks among them: failed below 1, the loop is slow rather than fragile
RADIUS_CHECKS = ("closed_loop_spectral_radius", "full_order_spectral_radius")
STOP = "stop"
#: the farthest ρ probe on either side: factor^this from the kept ρ
RHO_MAX_EXPONENT = 16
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


def evidence(record: Mapping[str, Any], pipeline: Pipeline, settings: DesignLoopSpec) -> dict[str, Any]:
    """The facts a redesign is decided on (module docstring), from a run record."""
    thresholds = SupervisorThresholds(**pipeline.spec.supervision.threshold_overrides())
    rom_checks = (record.get("rom") or {}).get("validation") or []
    control_checks = (record.get("control") or {}).get("verification") or []
    check = rom_accuracy_check(record)
    accuracy = None if check is None else check["value"]
    scenarios = (record.get("evaluation") or {}).get("scenarios") or []
    saturation = [s.get("saturation_fraction", 0.0) for s in scenarios]
    failed_nodes = [n["id"] for n in record["nodes"] if n["status"] == "failed"]
    control = pipeline.params.get(("control",))
    return {
        "rom_error": accuracy if isinstance(accuracy, float) else (math.inf if accuracy is not None else None),
        "rom_order": (record.get("rom") or {}).get("order"),
        "rom_failed_checks": [c["name"] for c in rom_checks if not c["passed"] and c["name"] in ACCURACY_CHECKS],
        "control_failed_checks": [c["name"] for c in control_checks if not c["passed"]
                                  and c["name"] in ROBUSTNESS_CHECKS and not _slow(c)],
        "slow_loop": [c["name"] for c in control_checks if not c["passed"] and _slow(c)],
        "unstable_scenarios": [s["name"] for s in scenarios if not s.get("stable", True)],
        "saturation": sum(saturation) / len(saturation) if saturation else 0.0,
        "j_track": (record.get("evaluation") or {}).get("j_track_mean"),
        "j_ratio": (record.get("evaluation") or {}).get("j_ratio"),
        "failed_nodes": failed_nodes,
        "rho": float(control.rho) if control is not None and hasattr(control, "rho") else None,
        "input_cost_share": (record.get("control") or {}).get("input_cost_share"),
        "rho_lo": thresholds.rho_lo, "rho_hi": thresholds.rho_hi, "saturation_hi": thresholds.saturation_hi,
        "j_tolerance": settings.j_tolerance, "input_share_min": settings.input_share_min,
    }


@dataclass
class RhoSide:
    """One side of the kept ρ in :class:`RhoSearch`: ``inner``, the farthest value known to track
    like the kept design (the kept ρ itself at first); ``outer``, the nearest value that tracked
    better but failed a check the kept design passes (the best passing ρ lies between); closed
    once a probe scored worse."""

    inner: float
    outer: float | None = None
    closed: bool = False


class RhoSearch:
    """The design loop's search of ρ around the kept design, each side on its own:

    - no bracket yet: the next probe doubles the distance in log ρ of the last probe that changed
      J by less than ``min_improvement`` (×factor, factor², factor⁴, … up to factor^16), so a
      weight given in units far from the plant's is reached in a few iterations;
    - a probe that tracked better but failed a check brackets the boundary of the checks: the
      next probe is the geometric mean of the bracket, its inner end moved to a probe that passes
      them (whatever its J: J need not be monotone in ρ) and its outer end to one that fails,
      until the ends are within a factor √factor;
    - outside a bracket, a probe that scored worse or failed a check closes its side; a kept probe
      closes the side it came from (the old ρ scored worse) and keeps the bracket ahead of it;
      another node's change starts afresh.
    """

    def __init__(self, rho: float, factor: float) -> None:
        self.factor = factor
        self.reset(rho)

    def reset(self, rho: float) -> None:
        self.kept = rho
        self.sides = {"gentler": RhoSide(rho), "bolder": RhoSide(rho)}

    @staticmethod
    def side_of(old: float, new: float) -> str:
        return "gentler" if new > old else "bolder"

    def next_probe(self, side: str) -> float | None:
        """The next ρ to try on ``side``, or None when the side is closed or used up."""
        state, step = self.sides[side], math.log(self.factor)
        sign = 1.0 if side == "gentler" else -1.0
        if state.closed:
            return None
        if state.outer is not None:
            if abs(math.log(state.outer / state.inner)) <= 0.5 * step:
                return None
            return math.sqrt(state.inner * state.outer)
        distance = abs(math.log(state.inner / self.kept))
        distance = step if distance == 0.0 else 2.0 * distance
        return None if distance > RHO_MAX_EXPONENT * step * (1 + 1e-12) else self.kept * math.exp(sign * distance)

    def bracketed(self) -> list[str]:
        return [side for side, state in self.sides.items() if state.outer is not None and not state.closed]

    def observe(self, change: Change, outcome: str) -> None:
        """Learn from a tried redesign; ``outcome`` (``api._outcome``): "kept", "flat", "worse" (as
        many failed checks, J within / above the margin), "overshoot" or "fragile" (more failed
        checks, J below the margin / not)."""
        if (change.node, change.parameter) != ("control", "rho"):
            if outcome == "kept":
                self.reset(self.kept)
            return
        side = self.side_of(change.old, change.new)
        state = self.sides[side]
        if outcome == "kept":
            ahead = state.outer if state.outer is not None and self.side_of(change.new, state.outer) == side else None
            other = "bolder" if side == "gentler" else "gentler"
            self.kept = change.new
            self.sides = {side: RhoSide(change.new, ahead), other: RhoSide(change.new, closed=True)}
        elif outcome == "overshoot" or (state.outer is not None and outcome == "fragile"):
            state.outer = change.new
        elif outcome == "flat" or state.outer is not None:
            state.inner = change.new
        else:
            state.closed = True


def _slow(check: Mapping[str, Any]) -> bool:
    """A radius check failed by a stable loop: it decays slower than its bound, not unstably."""
    value = check.get("value")
    return check["name"] in RADIUS_CHECKS and isinstance(value, float) and value < 1.0


def candidates(pipeline: Pipeline, record: Mapping[str, Any], registry: Registry, settings: DesignLoopSpec,
               search: RhoSearch | None = None) -> list[Change]:
    """The redesigns the two nodes allow: a richer ROM (its ``order``, one and two steps away), and
    the next gentler and bolder ρ of ``search`` (default: one factor each way)."""
    spec = pipeline.spec
    out = []
    rom_fields = registry.get("rom_method", spec.rom.plugin).Params.model_fields
    order, n = (record.get("rom") or {}).get("order"), (record.get("system") or {}).get("n_states")
    if "order" in rom_fields and isinstance(order, int) and isinstance(n, int) and order < n:
        steps = sorted({min(n, math.ceil(settings.order_growth**k * order)) for k in (1, 2)})  # J(r) need not be monotone
        out += [Change("rom", "order", order, new) for new in steps if new > order]
    control = pipeline.params[("control",)]
    if "rho" in type(control).model_fields:
        rho = float(control.rho)
        search = search if search is not None and search.kept == rho else RhoSearch(rho, settings.rho_factor)
        out += [Change("control", "rho", rho, new) for new in map(search.next_probe, ("gentler", "bolder"))
                if new is not None]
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
