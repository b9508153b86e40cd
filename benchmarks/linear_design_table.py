"""The linear designs against their yardstick: J, J*, J/J*, the design loop's J⁽⁰⁾ → J and η, per system.

For each shipped linear pipeline (``pipelines/<system>.yaml``) the run adds
``evaluation.reference_design: full_order`` (J*, the same design on the full-order model) and
``design_loop: {iterations: N}`` (Algorithm 1's Phase 1, rule-based backend), and reports one
JSON row: the initial design's mean J_track and J/J*, the kept design's, the loop's η and k90,
every iteration's change and diagnosis, the failed checks of the final design and the seconds.
The pipelines' own files are not changed; the run goes through the cache (``--cache-dir``), so
a second run of the table costs nothing. The paper's "expert / best" numbers are printed beside
the rows for reading, not compared by code.

Usage: AURORA_DATA_DIR=../shared/benchmarks python benchmarks/linear_design_table.py
       [--systems cdplayer,building,iss1r,iss12a,steel_profile] [--iterations 10] [--cache-dir DIR]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import yaml

from aurora_flow import api
from aurora_flow.pipeline import parse_pipeline

ROOT = Path(__file__).resolve().parents[1]
SYSTEMS = ("cdplayer", "building", "iss1r", "iss12a", "steel_profile")
#: the paper's Table "Closed-loop tracking error under ±20 % perturbation": (expert, best) in %
PAPER = {"cdplayer": (4.82, 4.28), "building": (4.36, 3.85), "iss1r": (9.66, 8.79), "iss12a": (12.30, 10.95),
         "steel_profile": (6.48, 5.90)}


def table_row(system: str, iterations: int, cache_dir: str | None) -> dict[str, Any]:
    """One system's row (module docstring)."""
    path = ROOT / "pipelines" / f"{system}.yaml"
    spec = yaml.safe_load(path.read_text())
    spec.setdefault("evaluation", {})["reference_design"] = "full_order"
    spec["design_loop"] = {"iterations": iterations}
    start = time.perf_counter()
    outcome = api.run(parse_pipeline(yaml.safe_dump(spec), filename=str(path)).spec, cache_dir=cache_dir)
    loop = outcome.result["design_loop"]
    first = loop["iterations"][0]
    final = outcome.result["evaluation"]
    return {
        "system": system, "paper_expert_best": PAPER.get(system),
        "j0": loop["j0"], "j0_ratio": first.get("j_ratio"), "j_star": loop["j_star"],
        "j_final": loop["j_final"], "j_ratio_final": final.get("j_ratio"),
        "eta_final": loop["eta_final"], "k90": loop["k90"],
        "iterations": [{k: step.get(k) for k in ("iteration", "change", "accepted", "j_track", "diagnosis")}
                       for step in loop["iterations"][1:]],
        "failed_checks": [f"{c['stage']}:{c['name']}" for c in outcome.result["verdict"]["failed_checks"]],
        "verdict": outcome.result["verdict"]["passed"], "seconds": round(time.perf_counter() - start, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--systems", default=",".join(SYSTEMS), help="comma-separated shipped pipelines")
    parser.add_argument("--iterations", type=int, default=10, help="design-loop iterations")
    parser.add_argument("--cache-dir", default=None, help="result cache (default: the user cache)")
    args = parser.parse_args()
    rows = [table_row(s, args.iterations, args.cache_dir) for s in args.systems.split(",") if s]
    print(json.dumps(rows, indent=2, default=str))


if __name__ == "__main__":
    main()
