"""Online adaptation efficiency: Criterion 3's η(k) and k90 for a mid-run change
(``aurora compare --efficiency``; docs/readings.md §18).

For a scenario whose plant changes mid-run (θ = s·θ₀ from ``at``, :mod:`aurora_flow.stages.changes`),
every J below is J_track from the change's arrival on (``change.j_track_after``):

- J⁽⁰⁾, the static design's;
- J⁽ᵏ⁾, AURORA's when at most k supervisory cycles may act (``supervision.max_responses: k``;
  a cycle is a diagnosis answered with a response);
- J*, the same design procedure applied to the full-order model, knowing the change: the
  pipeline's controller and parameters designed on the full model at θ₀ and at s·θ₀, the second
  deployed at the first window boundary after the plant changes (gain scheduling on the measured
  parameter with the full model as its ROM, no dwell, a window boundary every W·(1 − overlap)
  control steps). It keeps the change's transient, which no supervisor can avoid; the
  changed plant under the full-order design from the start (``j_star_settled``) has none.

η(k) = (J⁽⁰⁾ − J⁽ᵏ⁾) / (J⁽⁰⁾ − J*) is what the run reached after k cycles, not the best of the
first k (a deployed response stays until a revert rule takes it back, so a bad cycle costs what
it costs), and k90 is the first k with η(k) > 0.9 (Criterion 3). η is undefined when J* ≥ J⁽⁰⁾:
a full-order redesign at the new θ would not track better than the static design.

A budget only acts when the run asks for more responses than it allows, so with R responses in
the unbudgeted run J⁽ᵏ⁾ = J⁽ᴿ⁾ for k ≥ R, and only the budgets 1 … R − 1 need runs of their own.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from aurora_flow.stages.changes import is_mid_run, parameter_scales

#: Criterion 3's horizon: η(10)
DEFAULT_CYCLES = 10
#: k90: the first k with η(k) above this
CAPTURE_TARGET = 0.9


def changed_parameter(name: str, perturbation: Mapping[str, float]) -> tuple[str, float]:
    """The one parameter and scale of scenario ``name``'s mid-run change; a change from t = 0 or
    of several parameters at once has no single changed plant to design J* on."""
    if not is_mid_run(perturbation):
        raise ValueError(f"scenario {name!r}: adaptation efficiency needs a mid-run change (perturbation.at)")
    scales = parameter_scales(perturbation)
    if len(scales) != 1:
        raise ValueError(f"scenario {name!r} changes {len(scales)} parameters ({', '.join(scales) or 'none'}); "
                         "J* on the changed plant is designed for one changed parameter")
    (parameter, scale), = scales.items()
    return parameter, scale


def budgets(responses: int, cycles: int) -> list[int]:
    """The budgets k ≤ ``cycles`` that need a run of their own, given the unbudgeted run's
    ``responses`` (module docstring)."""
    return [k for k in range(1, cycles + 1) if k < responses]


def j_series(j0: float, unbudgeted: float, responses: int, budgeted: Mapping[int, float], cycles: int) -> list[float]:
    """[J⁽⁰⁾, J⁽¹⁾, …, J⁽ᶜʸᶜˡᵉˢ⁾]: the budgeted runs' J below ``responses``, the unbudgeted run's from there."""
    return [j0] + [budgeted[k] if k < responses else unbudgeted for k in range(1, cycles + 1)]


def capture(j_values: Sequence[float], j_star: float | None) -> tuple[list[float] | None, int | None]:
    """η(k) for each J⁽ᵏ⁾ of ``j_values`` (J⁽⁰⁾ first) and k90; (None, None) when η is undefined.
    An unstable run (J = ∞) has η = −∞."""
    j0 = j_values[0]
    if j_star is None or not (math.isfinite(j0) and math.isfinite(j_star) and j0 > j_star):
        return None, None
    etas = [(j0 - j) / (j0 - j_star) for j in j_values]
    k90 = next((k for k, eta in enumerate(etas) if eta > CAPTURE_TARGET), None)
    return etas, k90


def summary(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Across the scenarios with η defined: the mean of η at the last cycle (None when a run
    there was unstable), the k90 values (None: 0.9 not reached) and how many reached 0.9."""
    defined = [r for r in rows if r.get("eta") is not None]
    finals = [r["eta_final"] for r in defined]
    mean = sum(finals) / len(finals) if finals and all(math.isfinite(v) for v in finals) else None
    return {"scenarios": len(rows), "eta_defined": len(defined), "eta_final_mean": mean,
            "k90": [r["k90"] for r in defined], "reached_90": sum(r["k90"] is not None for r in defined)}
