"""The linear pipelines give the same J_track per scenario on this checkout as on a reference.

Runs each pipeline (default: the embedded demo and the five linear benchmarks) without cache
under this interpreter and under ``--reference-python`` (an environment with the reference
version installed, e.g. ``pip install`` of a ``git worktree`` at the commit to compare with),
each in a fresh subprocess started outside the repository so it imports its own installed
copy, and prints one JSON document: J_track per scenario on both sides, the relative
differences and their maximum, and the seconds of each run.

Usage: python benchmarks/compare_linear_results.py --reference-python /tmp/ref/bin/python
       [--data DIR] [pipelines ...]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_REPO = Path(__file__).resolve().parents[1]
DEFAULT = ["demo", "cdplayer", "building", "iss1r", "iss12a", "steel_profile"]
_RUN = ("import json, sys\nfrom aurora_flow import api\nout = api.run(sys.argv[1], no_cache=True)\n"
        "print(json.dumps({s['name']: s['j_track'] for s in out.result['evaluation']['scenarios']}))\n")


def _run(python: str, pipeline: Path, env: dict[str, str]) -> tuple[dict[str, float], float]:
    t0 = time.perf_counter()
    proc = subprocess.run([python, "-c", _RUN, str(pipeline)], capture_output=True, text=True, env=env,
                          cwd=tempfile.gettempdir(), check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"{python} on {pipeline.name}: {proc.stderr.strip().splitlines()[-1:]}")
    scores = json.loads(proc.stdout.strip().splitlines()[-1])
    return {k: (math.inf if v == "inf" else float(v)) for k, v in scores.items()}, time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference-python", required=True)
    parser.add_argument("--data", default=os.environ.get("AURORA_DATA_DIR") or str(_REPO.parent / "shared" / "benchmarks"))
    parser.add_argument("pipelines", nargs="*", default=DEFAULT)
    args = parser.parse_args()
    env = {**os.environ, "AURORA_DATA_DIR": str(Path(args.data).resolve()), "AURORA_OFFLINE": "1"}
    env.pop("PYTHONPATH", None)
    rows, worst = {}, 0.0
    for name in args.pipelines:
        path = (_REPO / "pipelines" / f"{name}.yaml").resolve()
        ours, t_ours = _run(sys.executable, path, env)
        ref, t_ref = _run(args.reference_python, path, env)
        diffs = {k: (0.0 if ours[k] == ref[k] else abs(ours[k] - ref[k]) / max(abs(ref[k]), 1e-300)) for k in ref}
        worst = max([worst, *diffs.values()])
        rows[name] = {"j_track": ours, "reference": ref, "relative_difference": diffs,
                      "same_scenarios": sorted(ours) == sorted(ref), "seconds": round(t_ours, 1),
                      "reference_seconds": round(t_ref, 1)}
    print(json.dumps({"benchmark": "J_track per scenario, this checkout vs reference", "pipelines": rows,
                      "max_relative_difference": worst, "within_1e-9": worst <= 1e-9}, indent=2))


if __name__ == "__main__":
    main()
