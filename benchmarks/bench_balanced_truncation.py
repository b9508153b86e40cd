"""Low-rank balanced truncation of the rail models to r = 20: aurora-flow vs pyMOR.

Each (model, implementation, repeat) runs in a fresh subprocess so that its peak RSS
(``resource.getrusage(RUSAGE_SELF).ru_maxrss`` after minus before the reduction, i.e. the
memory the reduction itself added on top of the loaded matrices and libraries) is honest.
The timed region is the whole BT: both Gramian factors (LR-ADI), the Hankel SVD and the
projection. The tracemalloc peak (numpy/Python allocations, not SuperLU's) comes from a
separate untimed run. pyMOR's side uses ``BTReductor(LTIModel.from_matrices(A, B, C, E=E))``,
whose Gramians come from its LRADI (N >= 1000). Both use the balancing-free square-root
projection. Prints one JSON document.

Usage: python benchmarks/bench_balanced_truncation.py [--data DIR] [--repeats 3] [--order 20]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

_REPO = Path(__file__).resolve().parents[1]


def _load(data: Path, n: int):
    import scipy.io as sio
    import scipy.sparse as sp

    base = data / f"rail_{n}" / f"rail_{n}_c60"
    A, E, B, C = (sio.mmread(f"{base}.{x}") for x in "AEBC")
    return sp.csr_matrix(A), np.asarray(B.toarray()), np.asarray(C.toarray()), sp.csr_matrix(E)


def _ours(A, B, C, E, order):
    from aurora_flow.algorithms.balanced_truncation import balanced_truncation

    res = balanced_truncation(A, B, C, E, order=order, method="bfsr", lowrank=True)
    return res.hsv, {"gramian_residuals": res.gramian_residuals}


def _pymor(A, B, C, E, order):
    from pymor.models.iosys import LTIModel
    from pymor.reductors.bt import BTReductor

    fom = LTIModel.from_matrices(A.tocsc(), B, C, E=E.tocsc())
    BTReductor(fom).reduce(order, projection="bfsr")
    return fom.hsv(), {}  # hsv() reuses the cached Gramian factors of the reduction


def _worker(impl: str, n: int, data: Path, order: int, trace: bool) -> dict:
    A, B, C, E = _load(data, n)
    run = _ours if impl == "ours" else _pymor
    if impl == "pymor":
        import pymor.models.iosys  # noqa: F401  (import cost outside the timed region)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    if trace:
        tracemalloc.start()
    t0 = time.perf_counter()
    hsv, extra = run(A, B, C, E, order)
    seconds = time.perf_counter() - t0
    out = {"seconds": seconds, "hsv": [float(x) for x in hsv[: max(order, 20)]]}
    if trace:
        out["tracemalloc_peak_mb"] = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
    else:
        out["maxrss_delta_mb"] = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024
    if impl == "ours":
        out["gramian_residuals"] = extra["gramian_residuals"]
    return out


def _spawn(impl: str, n: int, data: Path, order: int, trace: bool) -> dict:
    cmd = [sys.executable, __file__, "--worker", impl, "--n", str(n), "--data", str(data),
           "--order", str(order)] + (["--trace"] if trace else [])
    env = dict(os.environ, PYTHONPATH=str(_REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    if proc.returncode != 0:
        return {"error": proc.stderr.strip().splitlines()[-1] if proc.stderr else "failed"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _pymor_available() -> str | None:
    proc = subprocess.run([sys.executable, "-c", "import pymor; print(pymor.__version__)"],
                          capture_output=True, text=True, check=False)
    return proc.stdout.strip() if proc.returncode == 0 else None


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--data", type=Path, default=_REPO.parent / "shared" / "benchmarks")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--order", type=int, default=20)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1357, 5177])
    parser.add_argument("--worker")
    parser.add_argument("--n", type=int)
    parser.add_argument("--trace", action="store_true")
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(_worker(args.worker, args.n, args.data, args.order, args.trace)))
        return

    pymor_version = _pymor_available()
    impls = ["ours"] + (["pymor"] if pymor_version else [])
    report = {"order": args.order, "repeats": args.repeats, "pymor_version": pymor_version,
              "python": sys.version.split()[0], "models": {}}
    for n in args.sizes:
        entry = {}
        for impl in impls:
            runs = [_spawn(impl, n, args.data, args.order, False) for _ in range(args.repeats)]
            ok = [r for r in runs if "error" not in r]
            if not ok:
                entry[impl] = {"error": runs[0]["error"]}
                continue
            traced = _spawn(impl, n, args.data, args.order, True)
            entry[impl] = {
                "seconds_min": min(r["seconds"] for r in ok),
                "seconds_median": statistics.median(r["seconds"] for r in ok),
                "maxrss_delta_mb": max(r["maxrss_delta_mb"] for r in ok),
                "tracemalloc_peak_mb": traced.get("tracemalloc_peak_mb"),
                "hsv_leading": ok[0]["hsv"][:5],
                "_hsv": ok[0]["hsv"],
            }
            if impl == "ours":
                entry[impl]["gramian_residuals"] = ok[0]["gramian_residuals"]
        if "_hsv" in entry.get("ours", {}) and "_hsv" in entry.get("pymor", {}):
            a = np.array(entry["ours"]["_hsv"][:20])
            b = np.array(entry["pymor"]["_hsv"][:20])
            entry["hsv_max_rel_diff_leading20"] = float(np.max(np.abs(a - b) / b))
            entry["time_ratio_ours_over_pymor"] = (entry["ours"]["seconds_min"]
                                                   / entry["pymor"]["seconds_min"])
            entry["rss_ratio_ours_over_pymor"] = (entry["ours"]["maxrss_delta_mb"]
                                                  / max(entry["pymor"]["maxrss_delta_mb"], 1e-9))
        for impl in impls:
            entry.get(impl, {}).pop("_hsv", None)
        report["models"][f"rail_{n}"] = entry
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
