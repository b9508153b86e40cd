"""Exact ZOH discretization against scipy.signal.cont2discrete, closed forms and analytic cases."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal as sig
import scipy.sparse as sp

from aurora_flow.algorithms.discretization import decoupled_blocks, zoh, zoh_decoupled
from aurora_flow.algorithms.metrics import continuous_eigenvalues


def _random_stable(rng: np.random.Generator, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.5) * np.eye(n)
    return A, rng.standard_normal((n, m))


@pytest.mark.parametrize("seed,n,m,Ts", [(0, 4, 1, 0.1), (1, 12, 3, 0.05), (2, 30, 2, 1.0)])
def test_zoh_matches_scipy_cont2discrete(seed: int, n: int, m: int, Ts: float) -> None:
    A, B = _random_stable(np.random.default_rng(seed), n, m)
    Ad_ref, Bd_ref, *_ = sig.cont2discrete((A, B, np.eye(n), np.zeros((n, m))), Ts, method="zoh")
    Ad, Bd = zoh(A, B, Ts)
    np.testing.assert_allclose(Ad, Ad_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Bd, Bd_ref, rtol=1e-10, atol=1e-12)


def test_zoh_matches_paper_closed_form_and_accepts_sparse() -> None:
    A, B = _random_stable(np.random.default_rng(3), 8, 2)
    Ts = 0.3
    Ad_ref = sla.expm(A * Ts)
    Bd_ref = np.linalg.solve(A, (Ad_ref - np.eye(8)) @ B)  # Ar^{-1}(e^{Ar Ts} - I) Br
    Ad, Bd = zoh(sp.csc_array(A), sp.csr_array(B), Ts)
    np.testing.assert_allclose(Ad, Ad_ref, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(Bd, Bd_ref, rtol=1e-10, atol=1e-12)


def test_zoh_singular_A_double_integrator_and_decoupled_mode() -> None:
    # x1' = x2, x2' = u (double integrator, A nilpotent) and x3' = -a x3 + u.
    a, Ts = 2.5, 0.4
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, -a]])
    B = np.array([[0.0], [1.0], [1.0]])
    Ad, Bd = zoh(A, B, Ts)
    Ad_exact = np.array([[1.0, Ts, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, np.exp(-a * Ts)]])
    Bd_exact = np.array([[Ts**2 / 2], [Ts], [(1 - np.exp(-a * Ts)) / a]])
    np.testing.assert_allclose(Ad, Ad_exact, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(Bd, Bd_exact, rtol=1e-13, atol=1e-15)


def test_zoh_zero_matrix_is_pure_integration() -> None:
    B = np.arange(6.0).reshape(3, 2)
    Ad, Bd = zoh(np.zeros((3, 3)), B, 0.7)
    np.testing.assert_allclose(Ad, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(Bd, 0.7 * B, rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("sparse", [False, True])
def test_descriptor_zoh_equals_explicit_inverse_conversion(sparse: bool) -> None:
    rng = np.random.default_rng(4)
    n, m, Ts = 10, 2, 0.2
    A, B = _random_stable(rng, n, m)
    E = np.eye(n) + 0.3 * rng.standard_normal((n, n))
    Einv = np.linalg.inv(E)
    Ad_ref, Bd_ref, *_ = sig.cont2discrete(
        (Einv @ A, Einv @ B, np.eye(n), np.zeros((n, m))), Ts, method="zoh"
    )
    if sparse:
        A, B, E = sp.csc_array(A), sp.csc_array(B), sp.csc_array(E)
    Ad, Bd = zoh(A, B, Ts, E=E)
    np.testing.assert_allclose(Ad, Ad_ref, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(Bd, Bd_ref, rtol=1e-9, atol=1e-11)


def test_zoh_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="positive"):
        zoh(np.eye(2), np.ones((2, 1)), 0.0)
    with pytest.raises(ValueError, match="shapes"):
        zoh(np.eye(2), np.ones((3, 1)), 0.1)
    with pytest.raises(ValueError, match="E has shape"):
        zoh(np.eye(2), np.ones((2, 1)), 0.1, E=np.eye(3))


def test_continuous_poles_round_trip_and_principal_branch() -> None:
    Ts = 0.1
    poles = np.array([-1.0, -0.5 + 3.0j, -0.5 - 3.0j, -20.0])
    # real block-diagonal A with those eigenvalues
    A = np.zeros((4, 4))
    A[0, 0], A[3, 3] = -1.0, -20.0
    A[1:3, 1:3] = [[-0.5, 3.0], [-3.0, -0.5]]
    Ad, _ = zoh(A, np.ones((4, 1)), Ts)
    s = continuous_eigenvalues(np.linalg.eigvals(Ad), Ts)
    np.testing.assert_allclose(np.sort_complex(s), np.sort_complex(poles), rtol=1e-10)
    # an oscillation above the Nyquist rate aliases: Im s = 40 -> 40 - 2π/Ts
    Ad_alias, _ = zoh(np.array([[-0.2, 40.0], [-40.0, -0.2]]), np.ones((2, 1)), Ts)
    s_alias = continuous_eigenvalues(np.linalg.eigvals(Ad_alias), Ts)
    expected = 40.0 - 2 * np.pi / Ts
    np.testing.assert_allclose(np.sort(np.abs(s_alias.imag)), [abs(expected)] * 2, rtol=1e-10)
    np.testing.assert_allclose(s_alias.real, -0.2, rtol=1e-10)
    assert np.all(np.abs(s_alias.imag) <= np.pi / Ts)


def test_zoh_inverse_round_trip_and_undefined_log():
    from aurora_flow.algorithms.discretization import zoh_inverse

    rng = np.random.default_rng(7)
    A = rng.standard_normal((6, 6)) - 3.0 * np.eye(6)
    B = rng.standard_normal((6, 2))
    Ad, Bd = zoh(A, B, 0.1)
    A2, B2 = zoh_inverse(Ad, Bd, 0.1)
    np.testing.assert_allclose(A2, A, atol=1e-10)
    np.testing.assert_allclose(B2, B, atol=1e-10)
    assert zoh_inverse(np.diag([0.5, -0.3]), np.ones((2, 1)), 0.1) is None  # negative real eigenvalue
    assert zoh_inverse(np.diag([0.5, 0.0]), np.ones((2, 1)), 0.1) is None  # deadbeat mode


def test_decoupled_zoh_equals_the_dense_exponential_of_a_permuted_block_diagonal_system() -> None:
    """Modal forms (ISS, CD player): 2×2 blocks in scrambled order beside real modes and a
    coupled 3×3 block, a block-diagonal E; the block-by-block ZOH (batched per block size) is
    the dense one, and a coupled system is left to the dense path."""
    rng = np.random.default_rng(4)
    nb, m = 12, 3
    blocks = [np.array([[0.0, 1.0], [-(w**2), -2 * 0.02 * w]]) for w in rng.uniform(0.5, 20.0, nb)]
    blocks += [np.array([[-a]]) for a in (0.3, 2.0)] + [-np.eye(3) + 0.5 * rng.standard_normal((3, 3))]
    A = sla.block_diag(*blocks)
    n = A.shape[0]
    E = sla.block_diag(*[np.eye(b.shape[0]) + 0.2 * rng.standard_normal(b.shape) for b in blocks])
    perm = rng.permutation(n)
    A, E = A[np.ix_(perm, perm)], E[np.ix_(perm, perm)]
    B = rng.standard_normal((n, m))
    found = decoupled_blocks(sp.csr_array(A), sp.csr_array(E))
    assert found is not None and sorted(b.size for b in found) == [1, 1] + [2] * nb + [3]
    Ad_s, Bd_s = zoh_decoupled(sp.csr_array(A), B, 0.01, found, E=E)
    Ad, Bd = zoh(A, B, 0.01, E=E)
    assert sp.issparse(Ad_s) and Ad_s.nnz == 4 * nb + 2 + 9
    np.testing.assert_allclose(Ad_s.toarray(), Ad, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(Bd_s, Bd, rtol=1e-12, atol=1e-13)
    coupled = A + 1e-3 * np.ones_like(A)
    assert decoupled_blocks(coupled) is None


def test_decoupled_zoh_skips_explicit_zeros_stored_between_blocks() -> None:
    """A linearization assembled from a sparse Jacobian (the quadrotor's) can store zeros
    between otherwise independent blocks; they are not couplings and must not be read as
    entries of the block they point into."""
    rng = np.random.default_rng(7)
    big, small = _random_stable(rng, 3, 1)[0], np.array([[-1.0]])
    A = sla.block_diag(big, small)
    B = rng.standard_normal((4, 1))
    dense = sp.coo_array(A)
    rows = np.concatenate([dense.row, [3, 0]])  # stored zeros from the small block into the big one and back
    cols = np.concatenate([dense.col, [2, 3]])
    stored = sp.csr_array((np.concatenate([dense.data, [0.0, 0.0]]), (rows, cols)), shape=A.shape)
    blocks = decoupled_blocks(stored, max_fraction=1.0)
    assert blocks is not None and sorted(b.size for b in blocks) == [1, 3]
    Ad_s, Bd_s = zoh_decoupled(stored, B, 0.05, blocks)
    Ad, Bd = zoh(A, B, 0.05)
    np.testing.assert_allclose(Ad_s.toarray(), Ad, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Bd_s, Bd, rtol=1e-12, atol=1e-14)
