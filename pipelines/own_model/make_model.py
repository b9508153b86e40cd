"""Write ``model.npz`` beside this file: the example "own model" of ``pipelines/own_model.yaml``.

A chain of five masses (m = 1 kg) joined by springs (k = 40 N/m) and dampers (c = 0.4 N s/m),
the first one tied to a wall, forces on masses 1 and 5, positions of masses 2 and 5 measured:
E ẋ = A x + B u, y = C x with x = (q, q̇), N = 10, m = p = 2. Deterministic, so running this
script again gives the same file (the test suite checks that).

    python pipelines/own_model/make_model.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

MASSES, MASS, STIFFNESS, DAMPING = 5, 1.0, 40.0, 0.4
FORCED, MEASURED = (0, 4), (1, 4)


def matrices() -> dict[str, np.ndarray]:
    """(A, B, C) of the chain in first-order form."""
    n = MASSES
    laplacian = 2 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)
    laplacian[-1, -1] = 1.0  # the last mass hangs free
    K, D = STIFFNESS * laplacian, DAMPING * laplacian
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K / MASS, -D / MASS]])
    B = np.zeros((2 * n, len(FORCED)))
    B[[n + i for i in FORCED], range(len(FORCED))] = 1.0 / MASS
    C = np.zeros((len(MEASURED), 2 * n))
    C[range(len(MEASURED)), list(MEASURED)] = 1.0
    return {"A": A, "B": B, "C": C}


def write(path: Path = Path(__file__).with_name("model.npz")) -> Path:
    np.savez(path, **matrices())
    return path


if __name__ == "__main__":
    print(f"wrote {write()}")
