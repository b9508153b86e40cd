"""Adaptation stage: C1 enrichment keeps a Galerkin ROM Galerkin and a Petrov–Galerkin ROM oblique,
with the validated ROM as the unchanged leading block."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from aurora_flow.algorithms.balanced_truncation import balanced_truncation
from aurora_flow.algorithms.discretization import zoh
from aurora_flow.contracts import LinearROM
from aurora_flow.stages import adaptation
from aurora_flow.stages.adaptation import encode_array
from aurora_flow.testing import tiny_dataset, tiny_rom, tiny_system


def _snapshots(system, seed: int = 5) -> np.ndarray:
    return tiny_dataset(system, n_steps=200, seed=seed).train.X[:, 50:]


def _enrich(system, rom, X):
    cfg = {"operation": "enrichment", "snapshots": encode_array(X), "energy": 0.99, "max_new": 3}
    return adaptation.run(cfg, {"system": system, "rom": rom})


def test_galerkin_rom_is_enriched_with_orthonormal_directions() -> None:
    system = tiny_system()
    rom = tiny_rom(system, order=4)
    out = _enrich(system, rom, _snapshots(system))
    new = out.artifact
    k = out.report["added_modes"]
    assert 1 <= k <= 3 and new.order == 4 + k
    assert new.left_basis is new.basis or np.array_equal(new.left_basis, new.basis)
    assert np.allclose(new.basis.T @ new.basis, np.eye(new.order), atol=1e-10)
    assert np.allclose(new.basis[:, :4], rom.basis)
    assert np.allclose(new.Ar, new.basis.T @ (system.A @ new.basis))


def test_petrov_galerkin_rom_keeps_its_oblique_projection_as_the_leading_block() -> None:
    system = tiny_system()
    bt = balanced_truncation(system.A, system.B, system.C, order=3)
    Ts = system.metadata.sample_time
    Ad, Bd = zoh(bt.Ar, bt.Br, Ts)
    rom = LinearROM("balanced_truncation", bt.V, bt.W, bt.Ar, bt.Br, bt.Cr, system.dense_D(), Ad, Bd, Ts)
    X = _snapshots(system)
    out = _enrich(system, rom, X)
    new, k = out.artifact, out.report["added_modes"]
    assert k >= 1 and new.order == 3 + k
    Phi, Psi = new.basis, new.left_basis
    assert np.allclose(Psi.T @ Phi, np.eye(new.order), atol=1e-8)  # W^T V = I extended by I
    # the balanced ROM is the leading block, unchanged; the new directions are what it discarded
    assert np.allclose(new.Ar[:3, :3], rom.Ar, atol=1e-10 * np.abs(rom.Ar).max())
    assert np.allclose(Phi[:, :3], rom.basis) and np.allclose(Psi[:, :3], rom.left_basis)
    assert np.abs(rom.left_basis.T @ Phi[:, 3:]).max() < 1e-10
    # the enriched oblique projection represents the snapshots better than the original one
    def miss(B, L):
        return np.linalg.norm(X - B @ (L.T @ X)) / np.linalg.norm(X)
    assert miss(Phi, Psi) < 0.5 * miss(rom.basis, rom.left_basis)
    assert out.report["checks"][0]["name"] == "spectral_radius"


def test_enrichment_needs_a_basis() -> None:
    system = tiny_system()
    rom = replace(tiny_rom(system, order=4), basis=None, left_basis=None)
    with pytest.raises(Exception, match="no basis to enrich"):
        _enrich(system, rom, _snapshots(system))


def test_enrichment_keeps_only_directions_that_leave_the_rom_stable() -> None:
    """A stable but non-normal A: the Galerkin projection on d = (e₂ + e₃)/√2 has dᵀAd = 4 > 0."""
    from aurora_flow.contracts import StageFailure

    A = np.array([[-1.0, 0.0, 0.0], [0.0, -1.0, 10.0], [0.0, 0.0, -1.0]])
    system = replace(tiny_system(n=3, m=1), A=A, B=np.array([[1.0], [1.0], [1.0]]), C=np.array([[1.0, 1.0, 1.0]]),
                     parameters=())
    Ts = 0.01
    Phi = np.array([[1.0], [0.0], [0.0]])
    Ad, Bd = zoh(Phi.T @ A @ Phi, Phi.T @ system.B, Ts)
    rom = LinearROM("pod_galerkin", Phi, Phi, Phi.T @ A @ Phi, Phi.T @ system.B, system.C @ Phi,
                    np.zeros((1, 1)), Ad, Bd, Ts)
    one = np.array([[0.0], [1.0], [1.0]]) @ np.ones((1, 5))
    with pytest.raises(StageFailure, match="makes the ROM unstable"):
        _enrich(system, rom, one)
    two = np.hstack([one, np.array([[0.0], [1.0], [-1.0]]) @ np.linspace(0.1, 0.5, 5)[None, :]])
    out = _enrich(system, rom, two)  # both directions: span{e₂, e₃}, eigenvalues −1 again
    assert out.report["added_modes"] == 2 and out.report["checks"][0]["passed"]
