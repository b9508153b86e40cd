"""Exact zero-order-hold discretization of linear (descriptor) systems.

Hand-written rather than calling ``scipy.signal.cont2discrete`` because (i) the descriptor
case ``E x' = A x + B u`` must be reduced by solves (never by forming ``inv(E)``), (ii)
scipy.sparse inputs must be accepted, and (iii) the paper's closed form
``Bd = Ar^{-1}(e^{Ar Ts} - I) Br`` breaks down for singular ``Ar``; the block-exponential
(Van Loan) formulation used here is exact for any ``A``. ``scipy.linalg.expm`` does the
actual exponential (scaling and squaring with Padé approximants).

Dense numerics: this is the small-N path (ROMs and full models with N ≲ 1500). A state
that decouples into independent subsystems (the modal forms of the ISS and CD player models:
2×2 blocks, up to 706 of them on ISS 12A) is discretized block by block (:func:`zoh_decoupled`):
e^{A Ts} of a block-diagonal A is block diagonal, so the exact ZOH then costs Σ (bᵢ + m)³ instead
of (N + m)³ and gives a sparse Ad (O(nnz) per simulated step instead of O(N²)).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import scipy.sparse as sp


def _dense(M: np.ndarray | sp.sparray | sp.spmatrix) -> np.ndarray:
    """Float64 dense copy of a dense or scipy.sparse matrix."""
    import scipy.sparse as sp

    return M.toarray().astype(float) if sp.issparse(M) else np.asarray(M, dtype=float)


def zoh(
    A: np.ndarray,
    B: np.ndarray,
    Ts: float,
    E: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization ``x_{k+1} = Ad x_k + Bd u_k``.

    Equation (paper, Sec. "ROM Agent"): ``Ad = e^{A Ts}``,
    ``Bd = ∫_0^Ts e^{A s} ds B`` (``= A^{-1}(e^{A Ts} - I) B`` when ``A`` is invertible).
    Both come from one block exponential (Van Loan 1978, "Computing integrals involving
    the matrix exponential", IEEE TAC 23(3))::

        expm([[A, B], [0, 0]] * Ts) = [[Ad, Bd], [0, I]],

    valid for singular ``A`` (integrators, rigid-body modes). For a descriptor system
    ``E x' = A x + B u`` with invertible ``E``, ``A`` and ``B`` are replaced by
    ``E^{-1}A`` and ``E^{-1}B`` computed with one dense LU of ``E`` (no inverse formed).

    Args:
        A: (N, N) dense or scipy.sparse system matrix (densified).
        B: (N, m) dense or scipy.sparse input matrix (a 1-D array is taken as (N, 1)).
        Ts: sample time, > 0.
        E: optional (N, N) invertible descriptor matrix, dense or sparse.

    Returns:
        ``(Ad, Bd)``: dense float arrays of shapes (N, N) and (N, m).

    Cost: O((N + m)^3) for the exponential, plus O(N^3) for the LU of ``E``.
    """
    import scipy.linalg as sla

    if not Ts > 0:
        raise ValueError(f"sample time Ts must be positive, got {Ts!r}")
    A_ = _dense(A)
    B_ = _dense(B)
    if B_.ndim == 1:
        B_ = B_[:, None]
    n = A_.shape[0]
    if A_.shape != (n, n) or B_.shape[0] != n:
        raise ValueError(f"incompatible shapes A {A_.shape}, B {B_.shape}")
    if E is not None:
        E_ = _dense(E)
        if E_.shape != (n, n):
            raise ValueError(f"E has shape {E_.shape}, expected {(n, n)}")
        lu = sla.lu_factor(E_, check_finite=True)
        A_ = sla.lu_solve(lu, A_)
        B_ = sla.lu_solve(lu, B_)
    return _van_loan(A_, B_, Ts)


def _van_loan(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd) from expm([[A, B], [0, 0]]·Ts) = [[Ad, Bd], [0, I]]; A (..., n, n) and B (..., n, m)
    may be stacks (``scipy.linalg.expm`` works on the last two axes)."""
    import scipy.linalg as sla

    n, m = B.shape[-2], B.shape[-1]
    M = np.zeros(A.shape[:-2] + (n + m, n + m))
    M[..., :n, :n] = A * Ts
    M[..., :n, n:] = B * Ts
    F = sla.expm(M)
    return F[..., :n, :n].copy(), F[..., :n, n:].copy()


def zoh_inverse(
    Ad: np.ndarray, Bd: np.ndarray, Ts: float, *, rtol: float = 1e-8
) -> tuple[np.ndarray, np.ndarray] | None:
    """Continuous ``(A, B)`` whose exact ZOH discretization at Ts is ``(Ad, Bd)``, or None.

    Inverse of :func:`zoh` by the principal matrix logarithm of the augmented matrix::

        logm([[Ad, Bd], [0, I]]) / Ts = [[A, B], [0, 0]]

    (the logarithm of a block upper-triangular matrix is block upper triangular, and log I = 0).
    It is real and unique exactly when Ad has no eigenvalue on the closed negative real axis
    (including 0: a deadbeat mode has no continuous preimage); then None is never returned
    unless the computed logarithm fails the round trip ``expm(L) = M`` to ``rtol``. Complex
    eigenvalues of Ad are mapped to |Im s| < π/Ts (the principal branch; aliasing is not undone).

    Args: Ad (n, n), Bd (n, m), Ts > 0. Returns (A (n, n), B (n, m)) or None.
    Cost: O((n + m)^3) (Schur-based ``scipy.linalg.logm`` and one ``expm`` for the check).
    """
    import scipy.linalg as sla

    if not Ts > 0:
        raise ValueError(f"sample time Ts must be positive, got {Ts!r}")
    Ad_ = _dense(Ad)
    Bd_ = _dense(Bd).reshape(Ad_.shape[0], -1)
    n, m = Bd_.shape
    lam = np.linalg.eigvals(Ad_)
    scale = max(1.0, float(np.max(np.abs(lam)))) if n else 1.0
    on_negative_axis = (np.abs(lam.imag) <= 1e-12 * scale) & (lam.real <= 1e-12 * scale)
    if np.any(on_negative_axis):
        return None
    M = np.zeros((n + m, n + m))
    M[:n, :n] = Ad_
    M[:n, n:] = Bd_
    M[n:, n:] = np.eye(m)
    L = sla.logm(M)
    if np.iscomplexobj(L):
        if np.max(np.abs(L.imag)) > 1e-10 * max(1.0, float(np.max(np.abs(L.real)))):
            return None
        L = L.real
    if np.linalg.norm(sla.expm(L) - M) > rtol * np.linalg.norm(M):
        return None
    return L[:n, :n] / Ts, L[:n, n:] / Ts


def decoupled_blocks(A: np.ndarray | sp.sparray | sp.spmatrix, E: np.ndarray | sp.sparray | sp.spmatrix | None = None,
                     max_fraction: float = 0.5) -> list[np.ndarray] | None:
    """The index sets of the independent subsystems of ``E x' = A x + B u``: the connected
    components of the sparsity graph of |A| + |E| (symmetrized). None when there is a single one
    or the largest holds more than ``max_fraction`` of the states (nothing to gain).
    Cost O(nnz(A) + nnz(E) + N)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    n = A.shape[0]
    pattern = sp.csr_array(A, dtype=float) != 0
    if E is not None:
        pattern = pattern + (sp.csr_array(E, dtype=float) != 0)
    count, labels = connected_components(pattern, directed=True, connection="weak")
    if count < 2:
        return None
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(count + 1))
    blocks = [order[bounds[i] : bounds[i + 1]] for i in range(count)]
    if max(b.size for b in blocks) > max_fraction * n:
        return None
    return blocks


def zoh_decoupled(A: np.ndarray | sp.sparray | sp.spmatrix, B: np.ndarray | sp.sparray | sp.spmatrix, Ts: float,
                  blocks: list[np.ndarray], E: np.ndarray | sp.sparray | sp.spmatrix | None = None,
                  ) -> tuple[sp.csr_array, np.ndarray]:
    """:func:`zoh` block by block over decoupled index sets (:func:`decoupled_blocks`):
    Ad[I, I] = e^{A_II Ts}, Bd[I] = ∫₀^{Ts} e^{A_II s} ds B_I for each block I (exact, as A, E
    have no entries between blocks). Returns (Ad as CSR, Bd dense (N, m)).

    The blocks of one size are gathered from A's nonzeros into one stack and go through one
    batched Van Loan exponential (``scipy.linalg.expm`` on the last two axes; E⁻¹ by a batched
    solve), so a modal form with hundreds of oscillators costs a few array operations, not
    hundreds of sparse slicings (ISS 12A, 706 blocks: re-discretized at every step of a C2 ramp).
    Cost Σ O((bᵢ + m)³)."""
    import scipy.sparse as sp

    if not Ts > 0:
        raise ValueError(f"sample time Ts must be positive, got {Ts!r}")
    B_ = _dense(B)
    if B_.ndim == 1:
        B_ = B_[:, None]
    n, m = B_.shape
    label = np.empty(n, dtype=np.intp)
    pos = np.empty(n, dtype=np.intp)
    for i, idx in enumerate(blocks):
        label[idx] = i
        pos[idx] = np.arange(idx.size)
    sizes = np.array([idx.size for idx in blocks])
    A_coo = sp.coo_array(A, dtype=float)
    E_coo = None if E is None else sp.coo_array(E, dtype=float)

    def stacked(coo: sp.coo_array, members: np.ndarray, b: int) -> np.ndarray:
        """The diagonal blocks ``members`` (all of size b) of a COO matrix as a (len(members), b, b) stack.
        Stored entries between blocks are explicit zeros (the blocks are the components of the
        nonzero pattern) and are skipped."""
        slot = np.full(len(blocks), -1, dtype=np.intp)
        slot[members] = np.arange(members.size)
        keep = (slot[label[coo.row]] >= 0) & (label[coo.row] == label[coo.col])
        out = np.zeros((members.size, b, b))
        r, c = coo.row[keep], coo.col[keep]
        np.add.at(out, (slot[label[r]], pos[r], pos[c]), coo.data[keep])
        return out

    rows, cols, vals = [], [], []
    Bd = np.zeros((n, m))
    for b in np.unique(sizes):
        members = np.flatnonzero(sizes == b)
        idx = np.stack([blocks[i] for i in members])  # (k, b) state indices
        A_k, B_k = stacked(A_coo, members, b), B_[idx]
        if E_coo is not None:
            E_k = stacked(E_coo, members, b)
            A_k, B_k = np.linalg.solve(E_k, A_k), np.linalg.solve(E_k, B_k)
        Ad_k, Bd_k = _van_loan(A_k, B_k, Ts)
        rows.append(np.repeat(idx, b, axis=1).ravel())
        cols.append(np.tile(idx, (1, b)).ravel())
        vals.append(Ad_k.ravel())
        Bd[idx] = Bd_k
    Ad = sp.csr_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    Ad.eliminate_zeros()
    return Ad, Bd


def held_over(A: np.ndarray, B: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """(Aᴰ, Σ_{k<D} Aᵏ B): D steps of the discrete x⁺ = A x + B v with v held, the model of a
    loop that acts every D samples (a multi-rate cascade's outer loop). Shapes: A (n, n),
    B (n, m) → (n, n), (n, m). Cost: O(D n² (n + m))."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    A_D, B_D = np.eye(A.shape[0]), np.zeros_like(B)
    for _ in range(int(steps)):
        B_D = A @ B_D + B
        A_D = A @ A_D
    return A_D, B_D
