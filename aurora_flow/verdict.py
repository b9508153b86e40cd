"""A run's verdict: the paper's success criterion and every failed named check, said plainly.

Rule (Table "Evaluation protocol"): a design succeeds when

1. the closed loop is **stable** — every scenario's simulation stayed bounded and, where the
   Control stage checked it, the loop closed on the full-order model is asymptotically stable
   (``full_order_spectral_radius`` < 1; a nonlinear model's linearization at its trim). A
   bounded simulation of a loop that check calls unstable is "bounded only by saturation"
   when an input saturated (the actuator limits, not the design, kept the state finite), else
   "bounded only over the simulated horizon" (a slow or undamped mode);
2. the **ROM is accurate**: ε_L2 < 0.05 on unseen data (``l2_error``; ``nrmse`` for a nonlinear
   ROM);
3. **no constraint is violated**: no input commanded outside the actuator limits;
4. the loop **performs** (Criterion 2, which the paper's success requires beside the table's
   three): the mean J_track (eq. jtrack) over the scenarios is finite and below
   ``evaluation.performance_limit`` (100 %: a tracking loop closer to its reference than a zero
   output, a regulation loop, scored relative to its open loop, better than no control). A
   stable loop that tracks worse than doing nothing does not do its job.

Every failed named check is listed with what it means. A stage whose pipeline section sets
``enforce: false`` explicitly has its failures accepted on purpose (listed, not failing the
run); the CLI exits 3 when the verdict fails or an unaccepted check fails.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from aurora_flow.spec import PipelineSpec

#: what a failed check means, for people
MEANINGS: dict[str, str] = {
    "snr_db": "the measurement noise drowns the excited response",
    "snapshot_condition": "the experiment excites the retained directions too unevenly to identify them",
    "sampling_factor": "the sample rate is too low for the fastest relevant dynamics",
    "stabilizer_radius": "the experiment's stabilizer does not stabilize the loop sampled at Ts",
    "spectral_radius": "the ROM decays slower than the bound (or grows)",
    "l2_error": "the ROM does not reproduce unseen data (ε_L2 too large)",
    "hinf_relative": "the ROM's frequency response departs from the full model's",
    "nrmse": "the nonlinear ROM does not predict the unseen experiments",
    "linearization_error": "the ROM's Jacobian disagrees with the projected full-order Jacobian",
    "energy": "the POD basis misses snapshot energy",
    "closed_loop_spectral_radius": "the loop closed on the ROM decays too slowly (or is unstable)",
    "gain_margin_db": "too little gain margin",
    "phase_margin_deg": "too little phase margin",
    "sigma_min_return_difference": "the loop is close to instability at some frequency (σ_min(I + L) small)",
    "full_order_spectral_radius": "the controller destabilizes the full-order plant",
    "rom_closed_loop_excursion": "the design run on its own ROM leaves the range of the outputs it tracks (or diverges)",
}
STAGES = (("data", "checks", ("data", "quality")), ("rom", "validation", ("rom", "validation")),
          ("control", "verification", ("control", "verification")))


def rom_accuracy_check(record: Mapping[str, Any]) -> Mapping[str, Any] | None:
    """The ROM's accuracy on unseen data in a run record: its ``l2_error`` check, or ``nrmse``
    for a nonlinear ROM (None when the ROM stage did not run)."""
    checks = {c["name"]: c for c in ((record.get("rom") or {}).get("validation") or [])}
    return checks.get("l2_error") or checks.get("nrmse")


def _accepted_on_purpose(spec: PipelineSpec, path: tuple[str, str]) -> bool:
    section = getattr(getattr(spec, path[0]), path[1])
    return "enforce" in section.model_fields_set and not section.enforce


def _bounded_why(rho: Any, scenarios: list[Mapping[str, Any]]) -> str:
    """Why a loop the full-order check calls unstable stayed bounded in every scenario: the
    actuator limits when an input saturated, else only the simulated horizon (a slow growth)."""
    radius = f"ρ = {rho:.8g}" if isinstance(rho, (int, float)) else f"ρ = {rho}"
    if any((s.get("saturation_fraction") or 0.0) > 0.0 for s in scenarios):
        return f"bounded only by saturation: the full-order closed loop has {radius} ≥ 1"
    return (f"bounded only over the simulated horizon: the full-order closed loop has {radius} ≥ 1 "
            "and no input saturated (a slowly growing or undamped mode)")


def _performs(mean: Any, limit: float, bounded: bool, reasons: list[str]) -> bool:
    """Criterion 2: the mean J_track is a finite number below the performance limit (a reason
    is added when it is not; an unstable loop's infinite J_track is already said as unstable)."""
    if not isinstance(mean, (int, float)):
        if bounded:
            reasons.append(f"does not perform: mean J_track = {mean}")
        return False
    if mean >= limit:
        reasons.append(f"does not perform: mean J_track = {mean:.4g} % ≥ {limit:g} % "
                       "(no better than a zero output, or than no control)")
        return False
    return True


def verdict(record: Mapping[str, Any], spec: PipelineSpec) -> dict[str, Any]:
    """``{passed, criteria: {stable, rom_accurate, constraints, performs}, reasons, failed_checks,
    accepted}``."""
    failed, accepted = [], []
    for stage, key, path in STAGES:
        for check in (record.get(stage) or {}).get(key) or []:
            if check["passed"]:
                continue
            entry = {"stage": stage, **{k: check[k] for k in ("name", "value", "threshold", "comparison")},
                     "meaning": MEANINGS.get(check["name"], check.get("detail", ""))}
            (accepted if _accepted_on_purpose(spec, path) else failed).append(entry)
    scenarios = (record.get("evaluation") or {}).get("scenarios") or []
    checks = {c["name"]: c for c in ((record.get("control") or {}).get("verification") or [])}
    reasons = []
    bounded = bool(scenarios) and all(s.get("stable", False) for s in scenarios)
    full = checks.get("full_order_spectral_radius")
    full_stable = full is None or full["passed"] or "skipped" in str(full.get("detail", ""))
    if not scenarios:
        reasons.append("no scenario was evaluated")
    elif not bounded:
        reasons.append("unstable: " + ", ".join(s["name"] for s in scenarios if not s.get("stable", False)))
    elif not full_stable:
        reasons.append(_bounded_why(full["value"], scenarios))
    accuracy = rom_accuracy_check(record)
    rom_accurate = accuracy is not None and accuracy["passed"]
    if accuracy is None:
        reasons.append("the ROM's accuracy was not measured")
    elif not rom_accurate:
        reasons.append(f"ROM inaccurate: {accuracy['name']} = {accuracy['value']:.4g} "
                       f"(required {accuracy['comparison']} {accuracy['threshold']:g})")
    violated = [s["name"] for s in scenarios if s.get("input_constraint_violation")]
    if violated:
        reasons.append("input constraints violated: " + ", ".join(violated))
    performs = _performs((record.get("evaluation") or {}).get("j_track_mean"), spec.evaluation.performance_limit,
                         bounded, reasons)
    criteria = {"stable": bounded and full_stable, "rom_accurate": rom_accurate, "constraints": not violated,
                "performs": performs}
    return {"passed": all(criteria.values()), "criteria": criteria, "reasons": reasons,
            "failed_checks": failed, "accepted": accepted,
            "performance_limit": spec.evaluation.performance_limit}


def passed_summary(judged: Mapping[str, Any]) -> str:
    """What a passed verdict established, in one line."""
    return ("stable closed loop, ε_L2 < 0.05, no constraint violated, "
            f"mean J_track < {judged.get('performance_limit', 100.0):g} %")
