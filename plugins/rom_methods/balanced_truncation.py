"""``balanced_truncation``: Lyapunov balanced truncation of the full model (paper Sec. 2.2).

Square-root (``sr``) or balancing-free square-root (``bfsr``) BT of ``E ẋ = A x + B u``,
``y = C x + D u`` by :func:`aurora_flow.algorithms.balanced_truncation.balanced_truncation`:
Gramian factors from the modal block-pair solver (A block diagonal with 1×1/2×2 blocks, e.g.
CD player, ISS), low-rank ADI with automatic shifts (large sparse, e.g. rail 5177 — no dense
N×N Gramian) or dense Bartels–Stewart. The order comes from ``order``, or the smallest r whose
a-priori bound ``2·Σ_{i>r} σᵢ`` is ≤ ``tol`` (absolute) or ≤ ``rel_tol``·σ₁ (relative; as
‖G‖∞ ≥ σ₁ this bounds ‖G − G_r‖∞/‖G‖∞). Default: ``rel_tol = 0.01``. With a tolerance, r is
raised past near-equal HSV pairs (``pair_rtol``, 2 %): splitting the pair of a lightly damped
mode leaves a stable but spuriously slow real pole (seen on the building model at r = 31). D is passed through
(D_r = D; the bound is on the strictly proper part). BT preserves asymptotic stability.

Bases of the oblique projection (V, W) with Wᵀ E V = I:

- ``basis`` = V (lift, x ≈ V r), ``left_basis`` = Eᵀ W (so that ``rom.project(x)`` =
  (EᵀW)ᵀ x = Wᵀ E x is the reduced state — for E = I simply W; note WᵀE V = I makes project∘lift
  the identity);
- A_r = Wᵀ A V, B_r = Wᵀ B, C_r = C V, E_r = I (stored as None), D_r = D;
- A_d, B_d by the block-matrix-exponential ZOH (no inverse of A_r).

``info``: ``hsv`` (all computed Hankel singular values, descending; with low-rank factors the
leading min(rank) ones), ``error_bound`` (2·Σ_{i>r} σᵢ from the computed HSVs),
``bound_is_lower_estimate`` (low-rank path: tail HSVs missing), ``lowrank``,
``gramian_solver``, ``gramian_residuals`` (ADI), ``criterion``.
"""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from aurora_flow.algorithms.balanced_truncation import balanced_truncation
from aurora_flow.algorithms.discretization import zoh
from aurora_flow.contracts import Dataset, LinearROM, LinearSystem, PluginParams, ROMMethodPlugin
from aurora_flow.hookspecs import hookimpl

DEFAULT_REL_TOL = 0.01


class BTParams(PluginParams):
    order: int | None = Field(default=None, ge=1, description="fixed reduced order r")
    tol: float | None = Field(default=None, gt=0.0, description="absolute H∞ bound: 2 Σ_{i>r} σᵢ ≤ tol")
    rel_tol: float | None = Field(default=None, gt=0.0,
                                  description=f"relative bound: 2 Σ_{{i>r}} σᵢ ≤ rel_tol·σ₁ (default {DEFAULT_REL_TOL} "
                                              "when no criterion is given)")
    method: Literal["sr", "bfsr"] = Field(default="sr", description="square root or balancing-free square root")
    lowrank: bool | Literal["auto"] = Field(default="auto",
                                            description="Gramian factors: auto (modal / low-rank ADI / dense), "
                                                        "true (low-rank ADI), false (dense Bartels–Stewart)")
    pair_rtol: float = Field(default=0.02, ge=0.0, lt=1.0,
                             description="tolerance criteria: do not split HSVs closer than this (relative)")
    adi_tol: float = Field(default=1e-10, gt=0.0, lt=1.0, description="relative residual of the low-rank ADI")
    adi_maxiter: int = Field(default=500, ge=1, description="maximal ADI steps")

    @model_validator(mode="after")
    def _one_criterion(self) -> BTParams:
        given = [k for k in ("order", "tol", "rel_tol") if getattr(self, k) is not None]
        if len(given) > 1:
            raise ValueError(f"give at most one of order, tol, rel_tol (got {', '.join(given)})")
        return self


class BalancedTruncation(ROMMethodPlugin):
    name: ClassVar[str] = "balanced_truncation"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = BTParams
    description: ClassVar[str] = "square-root balanced truncation (dense, modal or low-rank ADI Gramians)"
    needs_data: ClassVar[bool] = False
    preferred_excitation: ClassVar[str] = "impulse"

    def reduce(self, system: LinearSystem, data: Dataset, params: PluginParams, sample_time: float) -> LinearROM:
        import scipy.sparse as sp

        assert isinstance(params, BTParams)
        criterion = {"order": params.order, "tol": params.tol, "rel_tol": params.rel_tol}
        if all(v is None for v in criterion.values()):
            criterion["rel_tol"] = DEFAULT_REL_TOL
        res = balanced_truncation(
            system.A, system.B, system.C, system.E, **criterion, method=params.method,
            lowrank=None if params.lowrank == "auto" else bool(params.lowrank),
            adi_tol=params.adi_tol, adi_maxiter=params.adi_maxiter, pair_rtol=params.pair_rtol,
        )
        left = res.W if system.E is None else np.asarray(system.E.T @ res.W)
        Ad, Bd = zoh(res.Ar, res.Br, sample_time)
        used = {k: v for k, v in criterion.items() if v is not None}
        return LinearROM(
            method=self.name, basis=res.V, left_basis=np.asarray(left), Ar=res.Ar, Br=res.Br, Cr=res.Cr,
            Dr=system.dense_D(), Ad=Ad, Bd=Bd, sample_time=sample_time, Er=None,
            info={
                "hsv": np.asarray(res.hsv),
                "error_bound": res.error_bound,
                "bound_is_lower_estimate": res.bound_is_lower_estimate,
                "lowrank": res.lowrank,
                "gramian_solver": res.gramian_solver,
                "gramian_residuals": None if res.gramian_residuals is None else list(res.gramian_residuals),
                "projection": res.method,
                "criterion": used,
                "sparse_input": bool(sp.issparse(system.A)),
            },
        )


@hookimpl
def aurora_rom_methods() -> list[ROMMethodPlugin]:
    return [BalancedTruncation()]
