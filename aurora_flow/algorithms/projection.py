"""Petrov-Galerkin projection of a linear (descriptor) model onto a trial and a test basis.

For E ẋ = A x + B u, y = C x + D u, a trial basis Φ (N×r) and a test basis Ψ (N×r; Ψ = Φ is the
Galerkin case) the reduced operators are

    A_r = Ψᵀ A Φ,   B_r = Ψᵀ B,   C_r = C Φ,   E_r = Ψᵀ E Φ (None when E is None),

a sparse A applied once to the r columns of Φ, Ψᵀ (A Φ): O(nnz(A)·r + N·r²); a dense A is
multiplied as (Ψᵀ A) Φ (2N²r flops either way). Every reductor (POD-Galerkin, balanced and modal truncation, POD-DEIM's
linear part) and the adaptation responses project through this one routine.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

__all__ = ["ReducedOperators", "affine_lift", "affine_project", "as_dense", "petrov_galerkin"]


class ReducedOperators(NamedTuple):
    """(A_r, B_r, C_r, E_r) of :func:`petrov_galerkin`."""

    Ar: np.ndarray
    Br: np.ndarray
    Cr: np.ndarray
    Er: np.ndarray | None


def as_dense(M: Any) -> np.ndarray:
    """A scipy.sparse matrix or array-like as a float ndarray."""
    return M.toarray() if hasattr(M, "toarray") else np.asarray(M, dtype=float)


def petrov_galerkin(A: Any, B: Any, C: Any, trial: np.ndarray, test: np.ndarray | None = None,
                    E: Any = None) -> ReducedOperators:
    """Ψᵀ(A, B, E)Φ and CΦ (module docstring); ``test`` None is the Galerkin case Ψ = Φ."""
    test = trial if test is None else test
    Br = test.T @ as_dense(B)
    Cr = as_dense(C @ trial)
    Er = None if E is None else _sandwich(test, E, trial)
    return ReducedOperators(_sandwich(test, A, trial), Br, Cr, Er)


def _sandwich(test: np.ndarray, M: Any, trial: np.ndarray) -> np.ndarray:
    """Ψᵀ M Φ, associated as the module docstring says."""
    if isinstance(M, np.ndarray):
        return (test.T @ M) @ trial
    return test.T @ as_dense(M @ trial)


def affine_project(left: np.ndarray, x_bar: np.ndarray, x: np.ndarray) -> np.ndarray:
    """r = Ψᵀ(x − x̄) of a state (N,) or states (N×K): coordinates about an operating point x̄."""
    x = np.asarray(x, dtype=float)
    return left.T @ (x - (x_bar if x.ndim == 1 else x_bar[:, None]))


def affine_lift(trial: np.ndarray, x_bar: np.ndarray, r: np.ndarray) -> np.ndarray:
    """x ≈ x̄ + Φr of reduced coordinates (r,) or (r×K)."""
    r = np.asarray(r, dtype=float)
    return (x_bar if r.ndim == 1 else x_bar[:, None]) + trial @ r
