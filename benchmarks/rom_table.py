"""ROM validation table: every linear benchmark × {balanced_truncation, pod_galerkin}.

For each system (plugins ``cdplayer``, ``building``, ``iss1r``, ``iss12a``, ``steel_profile``
with N = 1357) the data stage runs one PRBS training and one validation experiment (another
seed, noise-free, x₀ = 0), then the ROM stage (:func:`aurora_flow.stages.rom.run`, the
pipeline's own code) builds and validates each ROM with the default ``rom.validation``
thresholds. Both methods see the same data, so their ε_L2 are comparable (BT itself uses no
data). The experiment length is min(10 τ_dom, ``--max-steps`` samples) — the paper's 10 τ_dom
would be up to 6.4·10⁵ steps for ISS 1R — which the ``duration`` column records.

Prints one JSON row per (system, method label): order, l2_error, hinf_relative (and absolute),
spectral_radius with its bound and pass flag, pole_error, energy (POD), error_bound (BT),
gramian solver, rom seconds (reduction + validation) and data seconds.

Usage: AURORA_DATA_DIR=... python benchmarks/rom_table.py [--systems cdplayer,building]
       [--methods balanced_truncation,pod_galerkin] [--max-steps 20000]
"""

from __future__ import annotations

import argparse
import json
import math
import time
import warnings

from aurora_flow.spec import DataSpec, ROMValidationSpec
from aurora_flow.stages import data as data_stage
from aurora_flow.stages import rom as rom_stage
from aurora_flow.registry import default_registry

SYSTEMS = {
    "cdplayer": {},
    "building": {},
    "iss1r": {},
    "iss12a": {},
    "steel_profile": {"refinement": 1357},
}
#: label -> (plugin, params); "balanced_truncation" orders by the plugin's default bound
#: (2 Σ_{i>r} σᵢ ≤ 0.01 σ₁), "bt_r20" is the fixed r = 20 of the paper's rail benchmark.
METHODS = {
    "balanced_truncation": ("balanced_truncation", {}),
    "bt_r20": ("balanced_truncation", {"order": 20}),
    "pod_galerkin": ("pod_galerkin", {"energy": 0.995}),
}


def _data_config(duration: float) -> dict:
    cfg = DataSpec().model_dump(mode="json", exclude={"excitation"})
    cfg["excitation"] = {"plugin": "prbs", "params": {}}
    cfg["duration"] = duration
    cfg["sample_time"] = None
    cfg["quality"]["enforce"] = False
    return cfg


def rows(systems: list[str], methods: list[str], max_steps: int) -> list[dict]:
    registry = default_registry()
    out = []
    for name in systems:
        plugin = registry.get("system", name)
        system = plugin.build(plugin.Params(**SYSTEMS.get(name, {})))
        meta = system.metadata
        duration = min(10.0 * meta.dominant_time_constant, max_steps * meta.sample_time)
        t0 = time.perf_counter()
        dataset = data_stage.run(_data_config(duration), {"system": system}).artifact
        t_data = time.perf_counter() - t0
        for method in methods:
            plugin_name, params = METHODS.get(method, (method, {}))
            config = {"plugin": plugin_name, "params": params,
                      "validation": ROMValidationSpec().model_dump(mode="json")}
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                result = rom_stage.run(config, {"system": system, "data": dataset})
            seconds = time.perf_counter() - t0
            report = result.report
            checks = {c["name"]: c for c in report["validation"]}
            row = {
                "system": name, "n": system.n, "method": method, "order": report["order"],
                "l2_error": checks["l2_error"]["value"],
                "hinf_relative": checks["hinf_relative"]["value"],
                "hinf_absolute": checks["hinf_absolute"]["value"],
                "spectral_radius": checks["spectral_radius"]["value"],
                "spectral_radius_bound": checks["spectral_radius"]["threshold"],
                "stable_check_passed": checks["spectral_radius"]["passed"],
                "pole_error": checks["pole_error"]["value"],
                "all_passed": all(c["passed"] for c in report["validation"]),
                "failed": [c["name"] for c in report["validation"] if not c["passed"]],
                "seconds": round(seconds, 2),
                "data_seconds": round(t_data, 2),
                "duration": duration,
                "sample_time": meta.sample_time,
            }
            if "energy" in checks:
                row["energy"] = checks["energy"]["value"]
            if "error_bound" in report:
                row["error_bound"] = report["error_bound"]
                row["gramian_solver"] = report["gramian_solver"]
                row["error_bound_relative"] = report["error_bound"] / report["hsv"][0]
            out.append({k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()})
            print(json.dumps(out[-1]), flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--systems", default=",".join(SYSTEMS))
    ap.add_argument("--methods", default="balanced_truncation,pod_galerkin", help=f"labels of {list(METHODS)}")
    ap.add_argument("--max-steps", type=int, default=20000)
    args = ap.parse_args()
    rows(args.systems.split(","), args.methods.split(","), args.max_steps)


if __name__ == "__main__":
    main()
