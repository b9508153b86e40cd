"""The robustness curve: J_track after a mid-run change of growing size, for the static design,
GS, RLS-A and AURORA side by side (``aurora compare --sweep``).

For each declared physical parameter θ and each size s in ``sizes`` and their inverses 1/s, one
scenario changes θ = s·θ₀ mid-run (a step, :mod:`aurora_flow.stages.changes`); a 40 % loss of
actuator gain (s = 0.6) is added when the system declares ``actuator_gain``. The change must
arrive on a supervised loop that is already watching: a probe run of the pipeline's nominal
scenario under AURORA gives the monitor's start and the time τ is set (calibrated on the healthy
loop, or specified). The change then arrives one window later, the monitor's start is fixed
there for every sweep run (its default is capped at a quarter of the horizon, which would move
with the longer runs), and the run continues for the pipeline's own evaluation horizon after
the change. The score is J_track from the change's arrival on (``change.j_track_after``).

A point *crosses τ* when AURORA's windowed tracking error ē_w exceeded τ after the change:
Definition 1 is triggered only there, so only there can AURORA differ from the static design.
The crossing point per parameter and direction is the smallest change that crossed.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

#: the paper-issue's change sizes (and their inverses)
DEFAULT_SIZES = (1.2, 1.5, 2.0, 3.0, 5.0)
#: a 40 % loss of actuator gain, when the system declares ``actuator_gain``
GAIN_LOSS = 0.6
#: AURORA may be worse than the static design by at most this fraction of its J_track
TOLERANCE = 0.01


def scales(sizes: Iterable[float]) -> list[float]:
    """The sizes and their inverses, ascending, without duplicates (nor 1)."""
    out = {round(float(s), 12) for s in sizes} | {round(1.0 / float(s), 12) for s in sizes}
    bad = [s for s in out if not s > 0]
    if bad:
        raise ValueError(f"change sizes must be > 0, got {sorted(bad)}")
    return sorted(s for s in out if s != 1.0)


def scenario_name(parameter: str, scale: float) -> str:
    return f"{parameter}x{scale:.4g}"


def sweep_scenarios(parameters: Sequence[str], sizes: Iterable[float], at: float,
                    reference: Mapping[str, Any] | None) -> list[dict[str, Any]]:
    """One scenario per (parameter, scale) (module docstring), the change arriving at ``at``."""
    points = [(p, s) for p in parameters for s in scales(sizes)]
    if "actuator_gain" in parameters and ("actuator_gain", GAIN_LOSS) not in points:
        points.append(("actuator_gain", GAIN_LOSS))
    base: dict[str, Any] = {"seed": 0} | ({"reference": dict(reference)} if reference else {})
    return [base | {"name": scenario_name(p, s), "perturbation": {p: s, "at": at}} for p, s in points]


def _number(value: Any) -> float:
    return value if isinstance(value, float) else math.inf if value == "inf" else math.nan


def table(compared: Mapping[str, Any], modes: Sequence[str]) -> list[dict[str, Any]]:
    """Rows {parameter, scale, <mode>: J after the change, crossed} from ``api.compare``'s result."""
    rows = []
    for sc in compared["scenarios"]:
        (parameter, scale), = ((k, v) for k, v in sc["perturbation"].items() if k != "at")
        row: dict[str, Any] = {"parameter": parameter, "scale": scale}
        for mode in modes:
            entry = sc.get(mode)
            row[mode] = None if entry is None else _number(entry.get("j_track_after", entry["j_track"]))
        peak = (sc.get("aurora") or {}).get("peak_e_bar_over_tau")
        row["crossed"] = None if peak is None else bool(peak > 1.0)
        row["peak_e_bar_over_tau"] = peak
        rows.append(row)
    rows.sort(key=lambda r: (r["parameter"], r["scale"]))
    return rows


def crossing_points(rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, float | None]]:
    """Per parameter, the smallest increase and the smallest decrease that crossed τ (None: none did)."""
    out: dict[str, dict[str, float | None]] = {}
    for row in rows:
        entry = out.setdefault(row["parameter"], {"up": None, "down": None})
        if not row["crossed"]:
            continue
        s = row["scale"]
        key = "up" if s > 1.0 else "down"
        best = entry[key]
        if best is None or abs(math.log(s)) < abs(math.log(best)):
            entry[key] = s
    return out


def goals(rows: Sequence[Mapping[str, Any]], tolerance: float = TOLERANCE) -> dict[str, Any]:
    """The issue's goals, counted: AURORA never worse than static by more than ``tolerance`` of
    its J_track; strictly better than static and than RLS-A wherever the change crossed τ."""
    worse, crossed, beats_static, beats_rls = [], 0, 0, 0
    for r in rows:
        a, s, rls = r.get("aurora"), r.get("none"), r.get("rls")
        if a is None or s is None:
            continue
        label = scenario_name(r["parameter"], r["scale"])
        if not (a <= s * (1.0 + tolerance) or (math.isinf(s) and math.isinf(a))):
            worse.append(label)
        if r["crossed"]:
            crossed += 1
            beats_static += bool(a < s)
            beats_rls += bool(rls is not None and a < rls)
    return {"points": len(rows), "aurora_worse_than_static": worse, "crossed": crossed,
            "better_than_static_where_crossed": beats_static, "better_than_rls_where_crossed": beats_rls}
