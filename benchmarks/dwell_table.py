"""The paper's Table "Dwell-time verification", measured: λ̄, μ, τ_d and T_w per system, for the
Lyapunov matrices of AᵀPA − P = −I and for the tight (SDP) certificate, side by side.

The switches are the deployments of real fault trials (``aurora faults``, C2 and C3, one seed,
magnitude 1): each one records both certificates. T_w is the window in control steps (W·stride).
Prints one JSON document: per system, the switches' medians under both certificates, τ_d / T_w,
the certificate used per switch, the SDP seconds, and how many switches the supervisor withheld.

Usage: AURORA_DATA_DIR=../shared/benchmarks python benchmarks/dwell_table.py [pipelines ...]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

_REPO = Path(__file__).resolve().parents[1]
DEFAULT = ["cdplayer", "building", "iss1r", "iss12a", "burgers"]


def _median(values: list[float | None]) -> float | None:
    vals = [v for v in values if isinstance(v, (int, float))]
    return statistics.median(vals) if vals else None


def _row(result: dict) -> dict:
    switches = [d for t in result["trials"] for d in t["dwell"]]
    window = result["dwell"]["window_steps"]

    def side(prefix: str) -> dict:
        tau = _median([d.get(f"{prefix}tau_d") for d in switches])
        return {"lambda_bar": _median([d.get(f"{prefix}lambda_bar") for d in switches]),
                "mu": _median([d.get(f"{prefix}mu") for d in switches]),
                "tau_d": tau, "steps": _median([d.get(f"{prefix}steps") for d in switches]),
                "tau_d_over_T_w": None if tau is None or not window else tau / window}

    return {"switches": len(switches), "T_w": window, "withheld": result["dwell"]["withheld"],
            "lyapunov": side("baseline_"), "tight": side(""),
            "certificates": [d.get("certificate") for d in switches],
            "reasons": sorted({d["reason"] for d in switches if d.get("reason")}),
            "sdp_seconds": [round(d.get("solve_seconds", 0.0), 3) for d in switches],
            "trials": [{k: t[k] for k in ("id", "predicted", "correct", "withheld")} for t in result["trials"]],
            "failed": result["failed"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pipelines", nargs="*", default=DEFAULT)
    parser.add_argument("--categories", nargs="+", default=["C2", "C3"])
    args = parser.parse_args()

    from aurora_flow import api

    rows = {}
    for name in args.pipelines:
        path = _REPO / "pipelines" / f"{name}.yaml"
        start = time.perf_counter()
        with tempfile.TemporaryDirectory() as cache:
            result = api.faults(str(path), categories=args.categories, seeds=1, magnitudes=1, cache_dir=cache)
        rows[name] = {**_row(result), "seconds": round(time.perf_counter() - start, 1)}
        print(f"{name}: {rows[name]['switches']} switches, {rows[name]['seconds']} s", file=sys.stderr)
    print(json.dumps({"benchmark": "dwell-time certificates per system", "categories": args.categories,
                      "systems": rows}, indent=2))


if __name__ == "__main__":
    main()
