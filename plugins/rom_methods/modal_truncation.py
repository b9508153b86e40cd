"""``modal_truncation``: dominant-mode truncation of the full model, keeping whole modal pairs
(the honest stand-in for the paper's structure-preserving reduction of the ISS models).

Eigen-decomposition of the pencil (A, E) (dense; for N ≤ ``max_states``): A vᵢ = λᵢ E vᵢ,
with left vectors scaled so that Wᴴ E V = I. Mode i contributes
G_i(s) = Rᵢ / (s − λᵢ), Rᵢ = (C vᵢ)(wᵢᴴ B), whose H∞ norm is ‖Rᵢ‖₂ / |Re λᵢ| (the resonance
peak of a lightly damped mode). Modes are ranked by that contribution; a complex-conjugate
pair is kept or dropped *together* and becomes one real 2×2 block [[σ, ω], [−ω, σ]], so every
kept flexible mode stays a damped oscillator (the second-order modal structure is preserved:
block-diagonal A_r of decoupled oscillators, unlike BT's dense A_r). By the triangle
inequality the truncation error obeys ‖G − G_r‖∞ ≤ Σ_{dropped} ‖Rᵢ‖₂ / |Re λᵢ| (``error_bound``).

Order: ``order`` (rounded up to finish a pair), or the fewest dominant modes whose dropped sum
is ≤ ``rel_tol``·Σ_all (default 0.01). Bases: V = [Re v, Im v] per pair, W its dual so that
Wᵀ E V = I; A_r = Wᵀ A V, B_r = Wᵀ B, C_r = C V, E_r = I; ``left_basis`` = Eᵀ W (as BT).
Modes with Re λ ≥ 0 are refused (the bound needs stable modes). Cost: O(N³) dense QZ/eig
(Σ O(bᵢ³) on a model that decouples into blocks bᵢ); BT (``balanced_truncation``) is the
method for large sparse models.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from pydantic import Field, model_validator

from aurora_flow.algorithms.discretization import decoupled_blocks, zoh
from aurora_flow.algorithms.projection import as_dense, petrov_galerkin
from aurora_flow.contracts import Dataset, LinearROM, LinearSystem, PluginParams, ROMMethodPlugin
from aurora_flow.hookspecs import hookimpl

DEFAULT_REL_TOL = 0.01


class ModalParams(PluginParams):
    order: int | None = Field(default=None, ge=1, description="reduced order (a split pair is completed)")
    rel_tol: float | None = Field(default=None, gt=0.0, lt=1.0,
                                  description=f"dropped Σ‖Rᵢ‖/|Re λᵢ| ≤ rel_tol·Σ_all (default {DEFAULT_REL_TOL})")
    max_states: int = Field(default=3000, ge=2, description="largest N for the dense eigen-decomposition")

    @model_validator(mode="after")
    def _one_criterion(self) -> ModalParams:
        if self.order is not None and self.rel_tol is not None:
            raise ValueError("give at most one of order, rel_tol")
        return self


def _eig_and_dual(A: np.ndarray, E: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(λ, V, Wᴴ = (E V)⁻¹) of the pencil (A, E), dense."""
    import scipy.linalg as sla

    lam, V = (np.linalg.eig(A) if E is None else sla.eig(A, E))
    EV = V if E is None else E @ V
    return lam, V, np.linalg.solve(EV, np.eye(A.shape[0], dtype=complex))


def modal_weights(A: np.ndarray, B: np.ndarray, C: np.ndarray, E: np.ndarray | None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(λ, V, Wᴴ with Wᴴ E V = I, weights ‖C vᵢ wᵢᴴ B‖₂ / |Re λᵢ|) of the pencil (A, E).
    A model already in modal form (A, E decouple into small blocks, :func:`decoupled_blocks`:
    the ISS models' 2×2 oscillators) is decomposed block by block, so V and Wᴴ are block
    diagonal: Σ O(bᵢ³) instead of O(N³) (ISS 12A, N = 1412: 706 blocks)."""
    blocks = decoupled_blocks(A, E)
    if blocks is None:
        lam, V, WH = _eig_and_dual(A, E)
    else:
        n = A.shape[0]
        lam, V, WH = np.empty(n, dtype=complex), np.zeros((n, n), dtype=complex), np.zeros((n, n), dtype=complex)
        for idx in blocks:
            cell = np.ix_(idx, idx)
            lam[idx], V[cell], WH[cell] = _eig_and_dual(A[cell], None if E is None else E[cell])
    CV, WB = C @ V, WH @ B
    norms = np.array([np.linalg.norm(CV[:, i]) * np.linalg.norm(WB[i]) for i in range(lam.size)])  # rank one: ‖ab*‖ = ‖a‖‖b‖
    return lam, V, WH, norms / np.abs(lam.real)


class ModalTruncation(ROMMethodPlugin):
    name: ClassVar[str] = "modal_truncation"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = ModalParams
    description: ClassVar[str] = "dominant modal pairs by H∞ contribution (structure-preserving stand-in)"
    needs_data: ClassVar[bool] = False
    preferred_excitation: ClassVar[str] = "impulse"

    def reduce(self, system: LinearSystem, data: Dataset, params: PluginParams, sample_time: float) -> LinearROM:
        assert isinstance(params, ModalParams)
        if system.n > params.max_states:
            raise ValueError(f"modal_truncation needs a dense eigen-decomposition; N = {system.n} > max_states = "
                             f"{params.max_states} (use balanced_truncation)")
        A, B, C = as_dense(system.A), as_dense(system.B), as_dense(system.C)
        E = None if system.E is None else as_dense(system.E)
        lam, V, WH, weight = modal_weights(A, B, C, E)
        if np.any(lam.real >= 0):
            raise ValueError(f"modal_truncation needs stable modes; max Re λ = {lam.real.max():.3g}")
        tol = 1e-9 * np.abs(lam)
        reps = np.flatnonzero(lam.imag >= -tol)  # one representative per conjugate pair (Im ≥ 0)
        size = np.where(np.abs(lam[reps].imag) > tol[reps], 2, 1)
        order_idx = np.argsort(-weight[reps])
        reps, size = reps[order_idx], size[order_idx]
        pair_weight = weight[reps] * size
        if params.order is not None:
            n_keep = int(np.searchsorted(np.cumsum(size), params.order) + 1)
        else:
            rel = params.rel_tol or DEFAULT_REL_TOL
            dropped = pair_weight.sum() - np.cumsum(pair_weight)  # dropped sum after keeping the first j+1
            n_keep = int(np.argmax(dropped <= rel * pair_weight.sum()) + 1)
        n_keep = min(n_keep, reps.size)
        cols_v, cols_w = [], []
        for i, s in zip(reps[:n_keep], size[:n_keep]):
            v, w = V[:, i], WH[i].conj()
            if s == 1:
                cols_v.append(v.real), cols_w.append(w.real)
            else:  # [Re v, Im v] and its dual [2 Re w, 2 Im w] (w the left vector of λ, wᴴ E v = 1)
                cols_v += [v.real, v.imag]
                cols_w += [2.0 * w.real, 2.0 * w.imag]
        Vr, Wr = np.column_stack(cols_v), np.column_stack(cols_w)
        Ar, Br, Cr, _ = petrov_galerkin(A, B, C, Vr, Wr)  # wᴴ E v = 1: E_r = I
        Ad, Bd = zoh(Ar, Br, sample_time)
        left = Wr if E is None else E.T @ Wr
        return LinearROM(
            method=self.name, basis=Vr, left_basis=left, Ar=Ar, Br=Br, Cr=Cr, Dr=system.dense_D(),
            Ad=Ad, Bd=Bd, sample_time=sample_time, Er=None,
            info={
                "modes_kept": int(n_keep),
                "kept_eigenvalues_imag_max": float(np.abs(lam[reps[:n_keep]].imag).max()),
                "error_bound": float(pair_weight[n_keep:].sum()),
                "weights": pair_weight[: min(reps.size, 60)],
            },
        )


@hookimpl
def aurora_rom_methods() -> list[ROMMethodPlugin]:
    return [ModalTruncation()]
