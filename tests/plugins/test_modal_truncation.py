"""``modal_truncation``: kept modes, the H∞ bound, and structure (2×2 oscillator blocks)."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from aurora_flow.algorithms.frequency import frequency_response, log_grid
from aurora_flow.contracts import LinearSystem
from aurora_flow.testing import check_plugin, tiny_system
from aurora_flow_plugins.rom_methods.modal_truncation import ModalParams, ModalTruncation


def _oscillators(n_modes=12, seed=0):
    """Random second-order system M q'' + D q' + K q = F u, y = q' (velocity, zero DC gain)."""
    rng = np.random.default_rng(seed)
    k = rng.uniform(1.0, 50.0, n_modes)
    Q, _ = np.linalg.qr(rng.standard_normal((n_modes, n_modes)))
    K = Q @ np.diag(k) @ Q.T
    D = 0.02 * K + 0.01 * np.eye(n_modes)
    F = rng.standard_normal((n_modes, 2))
    A = np.block([[np.zeros((n_modes, n_modes)), np.eye(n_modes)], [-K, -D]])
    B = np.vstack([np.zeros((n_modes, 2)), F])
    C = np.hstack([np.zeros((2, n_modes)), F.T])
    meta = tiny_system().metadata
    return LinearSystem(A=A, B=B, C=C, metadata=meta)


def test_contract():
    assert check_plugin(ModalTruncation()) == []


def test_bound_holds_and_structure_is_modal():
    system = _oscillators()
    rom = ModalTruncation().reduce(system, None, ModalParams(order=10), 0.01)
    assert rom.order == 10
    np.testing.assert_allclose(rom.left_basis.T @ rom.basis, np.eye(10), atol=1e-8)
    # block diagonal: decoupled 2×2 oscillators
    mask = sla.block_diag(*[np.ones((2, 2))] * 5).astype(bool)
    assert np.max(np.abs(rom.Ar[~mask])) < 1e-8 * np.max(np.abs(rom.Ar))
    w = log_grid(1e-2, 1e2, 400)
    G = frequency_response(system.A, system.B, system.C, omegas=w)
    Gr = frequency_response(rom.Ar, rom.Br, rom.Cr, omegas=w)
    err = np.linalg.svd(G - Gr, compute_uv=False)[:, 0].max()
    assert err <= rom.info["error_bound"] * (1 + 1e-6)
    full = ModalTruncation().reduce(system, None, ModalParams(order=24), 0.01)
    Gf = frequency_response(full.Ar, full.Br, full.Cr, omegas=w)
    np.testing.assert_allclose(Gf, G, atol=1e-8 * np.abs(G).max())


def test_rel_tol_orders_by_contribution():
    system = _oscillators()
    loose = ModalTruncation().reduce(system, None, ModalParams(rel_tol=0.3), 0.01)
    tight = ModalTruncation().reduce(system, None, ModalParams(rel_tol=0.01), 0.01)
    assert loose.order < tight.order and loose.order % 2 == 0
    assert tight.info["error_bound"] < loose.info["error_bound"]


def test_a_model_in_modal_form_is_decomposed_block_by_block_with_the_same_modes_and_weights():
    """Block-diagonal A (decoupled oscillators, optionally with E) takes the block-by-block path;
    its modes, their H∞ weights and the ROM's transfer function equal those of the same model in
    coordinates that mix every block (the dense path), and Wᴴ E V = I holds."""
    from aurora_flow.algorithms.discretization import decoupled_blocks
    from aurora_flow_plugins.rom_methods.modal_truncation import modal_weights

    rng = np.random.default_rng(4)
    n_modes = 15
    blocks = [np.array([[-s, w], [-w, -s]]) for s, w in zip(rng.uniform(0.01, 0.3, n_modes), rng.uniform(1, 40, n_modes))]
    A = sla.block_diag(*blocks, -0.5)  # 15 oscillators and one real mode: 31 states
    B, C = rng.standard_normal((31, 2)), rng.standard_normal((3, 31))
    for E in (None, sla.block_diag(*[np.diag(rng.uniform(0.5, 2.0, 2)) for _ in range(n_modes)], 1.5)):
        assert decoupled_blocks(A, E) is not None
        T = rng.standard_normal((31, 31)) + 5 * np.eye(31)  # x = T z: every state coupled
        E_mixed = None if E is None else np.linalg.solve(T, E @ T)
        A_mixed, B_mixed, C_mixed = np.linalg.solve(T, A @ T), np.linalg.solve(T, B), C @ T
        assert decoupled_blocks(A_mixed, E_mixed) is None
        lam, V, WH, weight = modal_weights(A, B, C, E)
        lam_d, _, _, weight_d = modal_weights(A_mixed, B_mixed, C_mixed, E_mixed)
        np.testing.assert_allclose(WH @ (V if E is None else E @ V), np.eye(31), atol=1e-10)
        order, order_d = np.argsort(lam.imag), np.argsort(lam_d.imag)  # every ω is distinct
        np.testing.assert_allclose(lam[order], lam_d[order_d], rtol=1e-9)
        np.testing.assert_allclose(weight[order], weight_d[order_d], rtol=1e-6)
        meta = tiny_system().metadata
        roms = [ModalTruncation().reduce(LinearSystem(A=a, B=b, C=c, E=e, metadata=meta), None, ModalParams(order=8), 0.01)
                for a, b, c, e in ((A, B, C, E), (A_mixed, B_mixed, C_mixed, E_mixed))]
        s = 1j * np.array([0.5, 5.0, 20.0])
        G = [np.array([r.Cr @ np.linalg.solve(si * np.eye(8) - r.Ar, r.Br) for si in s]) for r in roms]
        np.testing.assert_allclose(G[0], G[1], rtol=1e-6, atol=1e-9 * np.abs(G[1]).max())
