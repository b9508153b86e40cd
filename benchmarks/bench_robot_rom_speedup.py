"""Closed-loop speedup of each robot's ROM: the designed loop stepped on the full model against
the same loop stepped on the ROM (issue 19, "the robot's ROM speedup in closed loop").

For each robot pipeline (designed through the cache) and its first scenario:
:func:`aurora_flow.bench.speedup.loop_speedup` (``full_us``, ``rom_us``, ``controller_us``,
``speedup``, ``plant_speedup``, ``output_gap``; its docstring says how each is timed). BLAS
runs single-threaded, as in the evaluation's worker processes.

Usage: python benchmarks/bench_robot_rom_speedup.py [--robots panda,tiago,quadrotor]
       [--steps 4000] [--repeat 3] [--cache-dir DIR]
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from aurora_flow import api
from aurora_flow.bench.speedup import loop_speedup

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ("panda", "tiago", "quadrotor")


def robot_row(name: str, steps: int, repeat: int, cache_dir: str | None) -> dict[str, Any]:
    """One robot's figures (module docstring), designed through the cache."""
    outcome = api.run(str(ROOT / "pipelines" / f"{name}.yaml"), cache_dir=cache_dir)
    return {"robot": name, **loop_speedup(outcome, steps, repeat)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default=",".join(ROBOTS))
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--cache-dir")
    args = parser.parse_args()
    rows = [robot_row(name, args.steps, args.repeat, args.cache_dir) for name in args.robots.split(",")]
    print(json.dumps({"benchmark": "robot_rom_speedup", "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
