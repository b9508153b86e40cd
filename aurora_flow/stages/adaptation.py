"""Adaptation stage: the ROM variants the supervisor asks the graph for (paper Sec. 4.4
responses; the gain-scheduling baseline of issue 5).

One node derives a new ROM from an upstream ROM (input ``rom``) and the full model (input
``system``); ``config["operation"]`` says how:

- ``reproject``: the ROM's bases on the plant at θ = s·θ₀ (``config["scales"]``):
  A_r(θ) = Ψᵀ A(θ) Φ, B_r(θ) = Ψᵀ B(θ), E_r(θ) = Ψᵀ E(θ) Φ (:meth:`LinearSystem.at`), then ZOH.
  For a Galerkin ROM Ψ = Φ; for balanced truncation Ψᵀ Φ = I (Petrov–Galerkin).
- ``rls_update`` (C2, RLS-A): the operators (A, B) of a ROM linear in them
  (:class:`~aurora_flow.contracts.LinearInOperators`: (A_d, B_d) of a linear ROM, the
  dictionary's [A B] of EDMDc) replaced by the RLS estimate carried in the config (``Ad``,
  ``Bd``), or the physical parameters of a ROM linear in those
  (:class:`~aurora_flow.contracts.LinearInParameters`: a Lagrangian ROM's mass and damping
  scales) set to the estimate (``parameters``).
- ``enrichment`` (C1): new directions Δ from the recent snapshots in the config, the part of
  them the ROM's projection discards, then the ROM of the nominal model on the extended bases,
  ZOH. A Galerkin ROM (Ψ = Φ orthonormal): Φ_new = Ψ_new = [Φ, orth((I − ΦΦᵀ) POD((I − ΦΦᵀ) X_new))]
  (:func:`~aurora_flow.algorithms.enrichment.enrich_basis`). A Petrov–Galerkin ROM (balanced or
  modal truncation, ΨᵀΦ = S) keeps its oblique projection: Δ = POD(P⊥ X_new) with
  P⊥ = I − Φ S⁻¹Ψᵀ (so ΨᵀΔ = 0), Φ_new = [Φ, Δ], Ψ_new = [Ψ, P⊥ᵀΔ] (so Ψ_newᵀΦ_new =
  diag(S, I)): the validated ROM is the leading block of the enriched one, unchanged. Making it
  Galerkin on orth(Φ) instead replaced that ROM by a different one: on ISS 1R (modal r = 32)
  the controller redesigned on it drove the plant into saturation (ē_w ≈ 1500, J_track 3·10⁴ %).
  The enriched ROM keeps the leading new directions that leave A_d stable (a stable base ROM
  stays stable; none: StageFailure, the response fails and the run says so).

Arrays travel inside the config as base64 float64 with their SHA-256 (:func:`encode_array`),
so a node's fingerprint is the content hash of the new data: identical redesigns are cache hits.
The named check ``spectral_radius`` (ρ(A_d) < 1) is reported.
"""

from __future__ import annotations

import base64
import hashlib
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from aurora_flow.algorithms.discretization import zoh
from aurora_flow.algorithms.enrichment import enrich_basis
from aurora_flow.algorithms.metrics import spectral_radius
from aurora_flow.algorithms.projection import petrov_galerkin
from aurora_flow.contracts import (
    Check,
    LinearInOperators,
    LinearInParameters,
    LinearROM,
    LinearSystem,
    ReducedModel,
    StageFailure,
)
from aurora_flow.graph import StageOutput

OPERATIONS = ("reproject", "rls_update", "enrichment")


def encode_array(a: np.ndarray) -> dict[str, Any]:
    """JSON form of a float array: shape, SHA-256 of the bytes, base64 data."""
    arr = np.ascontiguousarray(np.asarray(a, dtype=np.float64))
    raw = arr.tobytes()
    return {"shape": list(arr.shape), "sha256": hashlib.sha256(raw).hexdigest(),
            "data": base64.b64encode(raw).decode("ascii")}


def decode_array(obj: Mapping[str, Any]) -> np.ndarray:
    """Inverse of :func:`encode_array` (checks the hash)."""
    raw = base64.b64decode(obj["data"])
    if hashlib.sha256(raw).hexdigest() != obj["sha256"]:
        raise ValueError("array payload does not match its sha256")
    return np.frombuffer(raw, dtype=np.float64).reshape(obj["shape"]).copy()


def _galerkin(system: LinearSystem, Phi: np.ndarray, Psi: np.ndarray, rom: LinearROM) -> LinearROM:
    """Ψᵀ(A, B, E)Φ of ``system`` on the given bases, ZOH at the ROM's sample time. O(nnz(A) r + N r²)."""
    Ar, Br, Cr, Er = petrov_galerkin(system.A, system.B, system.C, Phi, Psi, system.E)
    Ad, Bd = zoh(Ar, Br, rom.sample_time, Er)
    return replace(rom, basis=Phi, left_basis=Psi, Ar=Ar, Br=Br, Cr=Cr, Ad=Ad, Bd=Bd, Er=Er)


def _oblique_enrichment(Phi: np.ndarray, Psi: np.ndarray, X: np.ndarray, energy: float,
                        max_new: int | None) -> tuple[np.ndarray, np.ndarray, int]:
    """Φ_new = [Φ, Δ], Ψ_new = [Ψ, P⊥ᵀΔ] with Δ = POD(P⊥ X) (orthonormal, energy criterion),
    P⊥ = I − Φ(ΨᵀΦ)⁻¹Ψᵀ (module docstring). O(N r K + N K²)."""
    S_inv_PsiT = np.linalg.solve(Psi.T @ Phi, Psi.T)

    def discard(M: np.ndarray) -> np.ndarray:
        for _ in range(2):  # twice against rounding
            M = M - Phi @ (S_inv_PsiT @ M)
        return M

    Delta, added = enrich_basis(np.zeros((Phi.shape[0], 0)), discard(X), energy=energy, max_new=max_new)
    if added == 0:
        return Phi.copy(), Psi.copy(), 0
    Delta = discard(Delta)  # ΨᵀΔ = 0 to rounding; the columns stay orthonormal to rounding
    Lam = Delta - S_inv_PsiT.T @ (Phi.T @ Delta)  # P⊥ᵀΔ: ΛᵀΦ = 0, ΛᵀΔ = ΔᵀΔ = I
    return np.hstack([Phi, Delta]), np.hstack([Psi, Lam]), added


def _stable_enrichment(system: LinearSystem, Phi: np.ndarray, Psi: np.ndarray, base: LinearROM,
                       added: int) -> tuple[LinearROM, int]:
    """The ROM on the first r + k enriched directions for the largest k ≤ ``added`` whose A_d is
    stable (ρ < 1), if the base ROM is; StageFailure when no added direction keeps it stable.
    Why: a projection onto new directions of a stable but non-normal A can be unstable (ISS 1R,
    modal r = 32 + 7 snapshot directions: ρ(A_d) = 1.04), and a controller designed on an
    unstable ROM spends its gain on modes the plant does not have. O(added · (N r² + r³))."""
    r = base.order
    base_stable = spectral_radius(base.Ad) < 1.0
    for k in range(added, 0, -1):
        rom = _galerkin(system, Phi[:, : r + k], Psi[:, : r + k], base)
        if not base_stable or spectral_radius(rom.Ad) < 1.0:
            return rom, k
    if added == 0:
        return _galerkin(system, Phi[:, :r], Psi[:, :r], base), 0
    raise StageFailure("adaptation", f"enrichment: every one of the {added} new directions makes the ROM unstable "
                       "(ρ(A_d) ≥ 1); the basis is left as it is")


def run(config: Mapping[str, Any], inputs: Mapping[str, Any]) -> StageOutput:
    system: LinearSystem = inputs["system"]
    base: ReducedModel = inputs["rom"]  # a LinearROM but for rls_update
    op = config["operation"]
    report: dict[str, Any] = {"operation": op, "base_order": base.order}
    if op == "reproject":
        if base.basis is None or base.left_basis is None:
            raise StageFailure("adaptation", f"{base.method} ROM has no projection bases to re-project")
        scales = {k: float(v) for k, v in config["scales"].items()}
        rom = _galerkin(system.at(scales), base.basis, base.left_basis, base)
        rom = replace(rom, info={**base.info, "scales": scales})
        report["scales"] = scales
    elif op == "rls_update" and "parameters" in config:
        if not isinstance(base, LinearInParameters):
            raise StageFailure("adaptation", f"{base.method} ROM has no physical parameters RLS could update")
        theta, theta0 = np.asarray(config["parameters"], dtype=float), np.asarray(base.parameters, dtype=float)
        if theta.shape != theta0.shape:
            raise StageFailure("adaptation", f"RLS estimate of {theta.size} parameters for a ROM with "
                                             f"{theta0.size} ({', '.join(base.parameter_names)})")
        rom = base.with_parameters(theta, {"rls_samples": int(config.get("samples", 0))})
        report["parameters"] = dict(zip(base.parameter_names, theta.tolist()))
        report["relative_change"] = float(np.linalg.norm(theta - theta0) / max(np.linalg.norm(theta0), 1e-300))
    elif op == "rls_update":
        if not isinstance(base, LinearInOperators):
            raise StageFailure("adaptation", f"{base.method} ROM is not linear in its operators; RLS cannot update it")
        Ad, Bd = decode_array(config["Ad"]), decode_array(config["Bd"])
        A0, B0 = base.operators
        if Ad.shape != A0.shape or Bd.shape != B0.shape:
            raise StageFailure("adaptation", f"RLS estimate shapes {Ad.shape}, {Bd.shape} do not match the ROM's "
                                             f"{A0.shape}, {B0.shape}")
        rom = base.with_operators(Ad, Bd, {"rls_samples": int(config.get("samples", 0))})
        report["relative_change"] = float(np.linalg.norm(np.hstack([Ad - A0, Bd - B0]))
                                          / max(np.linalg.norm(np.hstack([A0, B0])), 1e-300))
    elif op == "enrichment":
        if base.basis is None:
            raise StageFailure("adaptation", f"{base.method} ROM has no basis to enrich")
        Phi, Psi = base.basis, base.left_basis
        X = decode_array(config["snapshots"])
        energy, max_new = float(config.get("energy", 0.99)), config.get("max_new")
        galerkin = Psi is None or Psi is Phi or np.array_equal(Psi, Phi)
        if galerkin:
            if not np.allclose(Phi.T @ Phi, np.eye(base.order), atol=1e-8):
                Phi = np.linalg.qr(Phi)[0]
            Phi_new, added = enrich_basis(Phi, X, energy=energy, max_new=max_new)
            Psi_new = Phi_new
        else:
            Phi_new, Psi_new, added = _oblique_enrichment(Phi, Psi, X, energy, max_new)
        rom, kept = _stable_enrichment(system, Phi_new, Psi_new, base, added)
        rom = replace(rom, info={**base.info, "enriched_modes": kept})
        report |= {"added_modes": kept, "proposed_modes": added}
    else:
        raise ValueError(f"unknown adaptation operation {op!r} (expected one of {OPERATIONS})")
    if isinstance(rom, LinearROM):
        checks = [Check.compare("spectral_radius", spectral_radius(rom.Ad), 1.0, "<", "ρ(A_d) of the adapted ROM")]
    else:
        lin = rom.linearize(np.zeros(rom.order), np.zeros(system.m))
        checks = [Check.compare("spectral_radius", spectral_radius(lin.Ad), 1.0, "<",
                                "ρ(A_d) of the adapted ROM linearized at r = 0, u = 0 (the trim)")]
    report |= {"method": rom.method, "order": rom.order, "checks": [c.to_dict() for c in checks]}
    return StageOutput(rom, report)
