"""Steps per second of the full-order linear steppers on every benchmark system found.

Usage: ``python benchmarks/bench_simulation.py [--steps 500] [--seed 0]``

Looks for the matrices in ``AURORA_DATA_DIR``, else ``../shared/benchmarks`` beside the
repository. For each system: the dense exact-ZOH path when N <= 1500 (setup = the one-off
block matrix exponential), and the sparse Crank–Nicolson and BDF2 paths (setup = the
sparse LU). Each stepper runs ``--steps`` steps with random inputs. Prints one JSON
document: a list of records ``{system, N, m, method, setup_seconds, steps_per_second}``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import scipy.io as sio
import scipy.sparse as sp

from aurora_flow.algorithms.simulation import make_stepper

REPO = Path(__file__).resolve().parents[1]
MAT_SYSTEMS = ("cdplayer", "building", "iss1r", "iss12a")
RAIL_SYSTEMS = ("rail_1357", "rail_5177")
DENSE_LIMIT = 1500
# Sample times (s), for timing only: the per-step cost does not depend on Ts (the LU
# pattern is that of E and A); the one-off expm grows with log2(‖A‖ Ts) squarings.
SAMPLE_TIME = {
    "cdplayer": 1e-3,
    "building": 1e-2,
    "iss1r": 1e-2,
    "iss12a": 1e-2,
    "rail_1357": 1.0,
    "rail_5177": 1.0,
}


def data_dir() -> Path | None:
    """``AURORA_DATA_DIR`` if set and holding data, else ``../shared/benchmarks``, else None."""
    for candidate in (os.environ.get("AURORA_DATA_DIR"), REPO.parent / "shared" / "benchmarks"):
        if candidate and Path(candidate).is_dir():
            return Path(candidate)
    return None


def load_systems(folder: Path):
    """Yield ``(name, A, B, E)`` for each benchmark file present (E None for ODE systems)."""
    for name in MAT_SYSTEMS:
        path = folder / f"{name}.mat"
        if path.is_file():
            data = sio.loadmat(path)
            A = sp.csc_array(data["A"], dtype=float)
            B = data["B"]
            B = sp.csr_array(B, dtype=float) if sp.issparse(B) else np.asarray(B, dtype=float)
            yield name, A, B, None
    for name in RAIL_SYSTEMS:
        stem = folder / name / f"{name}_c60"
        if all(Path(f"{stem}.{s}").is_file() for s in "ABE"):
            A, B, E = (sp.csc_array(sio.mmread(f"{stem}.{s}"), dtype=float) for s in "ABE")
            yield name, A, B, E


def time_method(A, B, E, Ts: float, method: str, steps: int, rng: np.random.Generator) -> tuple[float, float]:
    """(setup seconds, steps per second) of one stepper over ``steps`` random-input steps."""
    start = time.perf_counter()
    stepper = make_stepper(A, B, Ts, E=E, method=method, dense_limit=DENSE_LIMIT)
    setup = time.perf_counter() - start
    U = rng.standard_normal((steps, stepper.m))
    x = np.zeros(stepper.n)
    start = time.perf_counter()
    for u in U:
        x = stepper.step(x, u)
    elapsed = time.perf_counter() - start
    if not np.all(np.isfinite(x)):
        raise RuntimeError(f"{method} produced a non-finite state")
    return setup, steps / elapsed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500, help="steps per stepper (>= 200)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.steps < 200:
        parser.error("--steps must be at least 200")
    folder = data_dir()
    if folder is None:
        print("benchmark matrices not found: set AURORA_DATA_DIR", file=sys.stderr)
        return 1
    rng = np.random.default_rng(args.seed)
    records = []
    for name, A, B, E in load_systems(folder):
        n = A.shape[0]
        methods = (["zoh"] if n <= DENSE_LIMIT else []) + ["crank_nicolson", "bdf2"]
        for method in methods:
            setup, rate = time_method(A, B, E, SAMPLE_TIME[name], method, args.steps, rng)
            records.append(
                {
                    "system": name,
                    "N": n,
                    "m": B.shape[1],
                    "method": method,
                    "setup_seconds": round(setup, 6),
                    "steps_per_second": round(rate, 1),
                }
            )
    json.dump(records, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
