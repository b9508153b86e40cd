"""Design time of the shipped linear pipelines: the data, ROM and control nodes on a cold cache.

Target (issue 16): data + ROM + control ≤ 5 s for every system with N ≤ 1412, and ≤ 60 s for the
steel profile at the paper's N = 5177 (``--steel-refinement 5177``; the shipped pipeline uses
1357). Each system's pipeline runs once with a fresh, empty result cache and its first scenario
only (the evaluation is not what is timed; one scenario keeps the run short), and each node's own
seconds come from the run record. ``system`` (loading the matrices) is reported beside the
design, not in it. BLAS runs single-threaded, as in the executor's workers on this machine.

Usage: AURORA_DATA_DIR=../shared/benchmarks python benchmarks/bench_design.py
       [--systems cdplayer,building,iss1r,iss12a,steel_profile] [--steel-refinement 5177]
Prints one JSON list, a record per system: N, each node's seconds and status, the design sum,
its target and whether it is met, and the named checks of the design nodes that failed.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import yaml

from aurora_flow import api
from aurora_flow.pipeline import parse_pipeline

ROOT = Path(__file__).resolve().parents[1]
SYSTEMS = ("cdplayer", "building", "iss1r", "iss12a", "steel_profile")
DESIGN_NODES = ("data", "rom", "control")
TARGET_SECONDS = {"steel_profile": 60.0}
DEFAULT_TARGET = 5.0


def design_row(system: str, steel_refinement: int | None) -> dict[str, Any]:
    """One system's record (module docstring)."""
    path = ROOT / "pipelines" / f"{system}.yaml"
    spec = yaml.safe_load(path.read_text())
    spec["evaluation"]["scenarios"] = spec["evaluation"]["scenarios"][:1]
    spec.pop("design_loop", None)
    spec["evaluation"].pop("reference_design", None)
    if system == "steel_profile" and steel_refinement is not None:
        spec["system"].setdefault("params", {})["refinement"] = steel_refinement
    pipeline = parse_pipeline(yaml.safe_dump(spec), filename=str(path)).spec
    with tempfile.TemporaryDirectory(prefix="aurora-bench-design-") as cache:
        start = time.perf_counter()
        outcome = api.run(pipeline, cache_dir=cache)
        wall = time.perf_counter() - start
    nodes = outcome.nodes
    seconds = {n: round(nodes[n].seconds, 2) for n in ("system", *DESIGN_NODES)}
    status = {n: nodes[n].status for n in ("system", *DESIGN_NODES)}
    design = round(sum(seconds[n] for n in DESIGN_NODES), 2)
    target = TARGET_SECONDS.get(system, DEFAULT_TARGET)
    failed = [c["name"] for n in DESIGN_NODES for c in nodes[n].checks if c.get("passed") is False]
    return {"system": system, "N": int(nodes["system"].output.artifact.n), "seconds": seconds, "status": status,
            "design_seconds": design, "target_seconds": target, "meets_target": design <= target,
            "failed_checks": failed, "run_wall_seconds": round(wall, 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--systems", default=",".join(SYSTEMS), help="comma-separated shipped linear pipelines")
    parser.add_argument("--steel-refinement", type=int, default=None,
                        help="the steel profile's mesh (1357 as shipped; 5177 is the paper's)")
    args = parser.parse_args()
    rows = [design_row(s, args.steel_refinement) for s in args.systems.split(",") if s]
    print(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
