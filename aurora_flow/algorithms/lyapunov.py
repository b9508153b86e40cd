"""Gramian factors from continuous-time (generalized) Lyapunov equations.

Two solvers for the descriptor system ``E x' = A x + B u, y = C x`` (``E`` invertible):

* :func:`dense_gramian_factor` -- Bartels--Stewart (``scipy.linalg.solve_continuous_lyapunov``)
  on the ``E^{-1}``-transformed equation, then a symmetric eigen-factorization. O(N^3), dense.
* :func:`lradi` -- the low-rank ADI iteration in residual-factor form with real arithmetic for
  complex-conjugate shift pairs (Benner, Kürschner, Saak, "Efficient handling of complex shift
  parameters in the low-rank ADI method", Numer. Algorithms 62, 2013; "Self-generating and
  efficient shift parameters in ADI methods for large Lyapunov and Sylvester equations",
  ETNA 43, 2014). Cost O(nnz) per step plus one sparse LU per distinct shift.

Why hand-written: SciPy has no generalized (``E``) or low-rank Lyapunov solver, and the
libraries that do (pyMOR, M-M.E.S.S.) are whole frameworks; the iteration itself is ~100 lines.

Convention ``trans``: with ``trans=False`` the equation is the controllability one,
``A X E^T + E X A^T + B B^T = 0``, and the right-hand-side argument ``B`` is N x m. With
``trans=True`` it is the observability one, ``A^T X E + E^T X A + C^T C = 0``, and the
right-hand-side argument (still named ``B``) is the output matrix ``C`` of shape p x N. The
observability equation is the controllability equation of ``(A^T, C^T, E^T)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import numpy as np

if TYPE_CHECKING:
    import scipy.sparse as sp

    Matrix = np.ndarray | sp.spmatrix | sp.sparray


def _rhs_dense(B: Matrix, n: int, trans: bool) -> np.ndarray:
    """Right-hand-side factor as a dense float N x m array (C is given p x N when trans)."""
    import scipy.sparse as sp

    Bd = B.toarray() if sp.issparse(B) else np.asarray(B)
    Bd = np.asarray(Bd, dtype=float)
    if Bd.ndim == 1:
        Bd = Bd[:, None] if not trans else Bd[None, :]
    Bd = Bd.T if trans else Bd
    if Bd.shape[0] != n:
        raise ValueError(f"right-hand side has {Bd.shape[0]} rows along the state, expected {n}")
    return np.ascontiguousarray(Bd)


def dense_gramian_factor(
    A: Matrix, B: Matrix, E: Matrix | None = None, *, trans: bool = False
) -> np.ndarray:
    """Factor L (N x k, k <= N) with X = L L^T solving a dense generalized Lyapunov equation.

    ``trans=False``: ``A X E^T + E X A^T + B B^T = 0`` (controllability Gramian), B is N x m.
    ``trans=True``:  ``A^T X E + E^T X A + C^T C = 0`` (observability Gramian); pass C (p x N)
    as ``B``.

    Method: with ``F = E^{-1} A`` and ``G = E^{-1} B`` the controllability equation is the
    standard ``F X + X F^T + G G^T = 0`` (multiply by E on the left, E^T on the right), solved
    by Bartels--Stewart; the observability one is the controllability one of (A^T, C^T, E^T).
    X is symmetrized, X = U diag(lam) U^T by ``eigh``, tiny negative eigenvalues (rounding) are
    clipped to 0 and their columns dropped: L = U_+ diag(sqrt(lam_+)).

    Cost: O(N^3) time, O(N^2) memory (dense; sparse input is densified -- meant for N <~ 2000).
    """
    import scipy.linalg as sla
    import scipy.sparse as sp

    Ad = A.toarray() if sp.issparse(A) else np.asarray(A, dtype=float)
    n = Ad.shape[0]
    G = _rhs_dense(B, n, trans)
    if trans:
        Ad = Ad.T
    if E is not None:
        Ed = E.toarray() if sp.issparse(E) else np.asarray(E, dtype=float)
        if trans:
            Ed = Ed.T
        lu = sla.lu_factor(Ed)
        Ad = sla.lu_solve(lu, Ad)
        G = sla.lu_solve(lu, G)
    X = sla.solve_continuous_lyapunov(Ad, -(G @ G.T))
    X = 0.5 * (X + X.T)
    lam, U = np.linalg.eigh(X)
    keep = lam > 0.0
    return U[:, keep] * np.sqrt(lam[keep])


@dataclass(frozen=True)
class LRADIResult:
    """Outcome of :func:`lradi`.

    Z: N x k real factor, X ~ Z Z^T. residual_norms[j]: ||W_j||_2^2 / ||B||_2^2 after step j
    (= ||A X_j E^T + E X_j A^T + B B^T||_2 / ||B B^T||_2, exact for the residual-factor form).
    shifts[j]: the shift of step j; a complex step (Im > 0) stands for the pair (p, conj p) and
    adds 2m columns to Z, a real step m. iterations = len(shifts). factorizations: number of
    sparse/dense LU decompositions performed (one per distinct shift).
    """

    Z: np.ndarray
    residual_norms: np.ndarray
    iterations: int
    shifts: np.ndarray
    converged: bool
    factorizations: int


# ---------------------------------------------------------------------------------------------
# Shift parameters
# ---------------------------------------------------------------------------------------------


def _rational_abs(shifts: np.ndarray, points: np.ndarray) -> np.ndarray:
    """|prod_j (p_j - x)/(p_j + x)| for every x in ``points``. O(len(shifts) len(points))."""
    vals = np.ones(points.shape)
    for p in shifts:
        vals *= np.abs((p - points) / (p + points))
    return vals


def penzl_select(candidates: np.ndarray, num_shifts: int) -> np.ndarray:
    """Penzl's greedy min-max choice of ADI shifts from a candidate (Ritz value) set.

    Approximately solves ``min_{p_1..p_l} max_{x in S} prod_j |(p_j - x)/(p_j + x)|``
    (Penzl, SIAM J. Sci. Comput. 21, 2000, Alg. "lp_mnmx"): start with the candidate that
    minimizes the single-shift maximum, then repeatedly add the candidate where the current
    rational function is largest. Complex candidates enter with their conjugate.

    candidates: stable complex numbers (closed under conjugation); returns <= ~num_shifts+1
    values, conjugate pairs adjacent. Cost O(|S|^2 + num_shifts |S|).
    """
    S = np.asarray(candidates, dtype=complex)
    if S.size <= num_shifts:
        return S
    single = np.abs((S[:, None] - S[None, :]) / (S[:, None] + S[None, :])).max(axis=1)
    chosen = [S[int(np.argmin(single))]]
    if chosen[0].imag != 0:
        chosen.append(np.conj(chosen[0]))
    while len(chosen) < num_shifts:
        nxt = S[int(np.argmax(_rational_abs(np.array(chosen), S)))]
        chosen.append(nxt)
        if nxt.imag != 0:
            chosen.append(np.conj(nxt))
    return np.array(chosen)


def _half_pairs(values: np.ndarray) -> np.ndarray:
    """Stable, conjugate-closed shifts -> one representative per pair (Im >= 0), sorted by |p|.

    Values with Re >= 0 (unstable Ritz values) are mirrored to -|Re|; values with Re == 0 are
    dropped; imaginary parts below 1e-12 |p| are set to 0 (real shift).
    """
    v = np.asarray(values, dtype=complex).ravel()
    v = -np.abs(v.real) + 1j * v.imag
    v = v[v.real < 0]
    v = np.where(np.abs(v.imag) <= 1e-12 * np.abs(v), v.real + 0j, v)
    v = v[v.imag >= 0]
    v = np.unique(np.round(v, 14))  # duplicates from conjugate bookkeeping
    return v[np.argsort(np.abs(v))]


def _projected_eigs(Aop: Matrix, Eop: Matrix | None, V: np.ndarray) -> np.ndarray:
    """Eigenvalues of the Galerkin-projected pencil (Q^T A Q, Q^T E Q), Q = orth(V). O(N q^2 + nnz q)."""
    import scipy.linalg as sla

    Q = sla.orth(V)
    if Q.shape[1] == 0:
        return np.empty(0, dtype=complex)
    Ap = Q.T @ (Aop @ Q)
    if Eop is None:
        return sla.eigvals(Ap)
    return sla.eigvals(Ap, Q.T @ (Eop @ Q))


def _arnoldi_ritz(apply: Callable[[np.ndarray], np.ndarray], v0: np.ndarray, k: int) -> np.ndarray:
    """Ritz values of k Arnoldi steps (modified Gram--Schmidt, one re-orthogonalization)."""
    import scipy.linalg as sla

    n = v0.shape[0]
    k = min(k, n)
    Vb = np.zeros((n, k + 1))
    H = np.zeros((k + 1, k))
    Vb[:, 0] = v0 / np.linalg.norm(v0)
    for j in range(k):
        w = apply(Vb[:, j])
        for _ in range(2):
            h = Vb[:, : j + 1].T @ w
            w = w - Vb[:, : j + 1] @ h
            H[: j + 1, j] += h
        H[j + 1, j] = np.linalg.norm(w)
        if H[j + 1, j] <= 1e-14 * np.abs(H[: j + 1, j]).max():
            return sla.eigvals(H[: j + 1, : j + 1])
        Vb[:, j + 1] = w / H[j + 1, j]
    return sla.eigvals(H[:k, :k])


def penzl_shifts(
    A: Matrix, B: np.ndarray, E: Matrix | None, num_shifts: int, real_spectrum: bool = False
) -> np.ndarray:
    """Penzl's heuristic shifts: Ritz values of E^{-1}A (2l Arnoldi steps) and of (E^{-1}A)^{-1}
    (l steps), then :func:`penzl_select` of l = num_shifts; ``real_spectrum`` (symmetric
    pencil) drops the imaginary parts of the Ritz values. Needs LUs of A and E.
    Cost: one LU each of A and E, O(l (nnz + N l)) for the Arnoldi processes."""
    v0 = B @ np.ones(B.shape[1])
    if not np.any(v0):
        v0 = np.ones(B.shape[0])
    solveA = _factorize(A)
    if E is None:
        large = _arnoldi_ritz(lambda x: A @ x, v0, 2 * num_shifts)
        small = _arnoldi_ritz(solveA, v0, num_shifts)
    else:
        solveE = _factorize(E)
        large = _arnoldi_ritz(lambda x: solveE(A @ x), v0, 2 * num_shifts)
        small = _arnoldi_ritz(lambda x: solveA(E @ x), v0, num_shifts)
    ritz = np.concatenate([large, 1.0 / small[small != 0]])
    if real_spectrum:  # symmetric pencil: complex Ritz values are Arnoldi rounding artefacts
        ritz = ritz.real + 0j
    ritz = -np.abs(ritz.real) + 1j * ritz.imag
    ritz = ritz[ritz.real < 0]
    return penzl_select(ritz, num_shifts)


# ---------------------------------------------------------------------------------------------
# Shifted solves
# ---------------------------------------------------------------------------------------------


def _factorize(M: Matrix) -> Callable[[np.ndarray], np.ndarray]:
    """LU of a square matrix (SuperLU for sparse, LAPACK getrf for dense); returns x -> M^{-1} x."""
    import scipy.linalg as sla
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    if sp.issparse(M):
        lu = spla.splu(sp.csc_matrix(M))
        return lu.solve
    lu = sla.lu_factor(M)
    return lambda b: sla.lu_solve(lu, b)


def _shifted(A: Matrix, E: Matrix | None, p: complex) -> Matrix:
    """A + p E (E = I if None), sparse stays sparse; complex only when Im p != 0."""
    import scipy.sparse as sp

    p = complex(p)
    s = p.real if p.imag == 0 else p
    if sp.issparse(A):
        Es = sp.identity(A.shape[0], format="csc") if E is None else E
        return sp.csc_matrix(A + s * Es)
    Ed = np.eye(A.shape[0]) if E is None else E
    return A + s * Ed


# ---------------------------------------------------------------------------------------------
# LR-ADI
# ---------------------------------------------------------------------------------------------


def _prepare(A: Matrix, E: Matrix | None, trans: bool) -> tuple[Matrix, Matrix | None]:
    import scipy.sparse as sp

    if sp.issparse(A):
        A = sp.csr_matrix(A, dtype=float)
        E = None if E is None else sp.csr_matrix(E, dtype=float)
    else:
        A = np.asarray(A, dtype=float)
        E = None if E is None else (E.toarray() if sp.issparse(E) else np.asarray(E, dtype=float))
    if trans:
        A = A.T
        E = None if E is None else E.T
    return A, E


def _is_symmetric(M: Matrix) -> bool:
    """M == M^T up to 1e-14 max|M| (O(nnz) for sparse)."""
    import scipy.sparse as sp

    D = M - M.T
    dmax = abs(D).max() if sp.issparse(M) else np.abs(D).max()
    mmax = abs(M).max() if sp.issparse(M) else np.abs(M).max()
    return bool(dmax <= 1e-14 * mmax)


def _user_shifts(shifts: np.ndarray) -> np.ndarray:
    s = np.asarray(shifts, dtype=complex).ravel()
    if s.size == 0 or np.any(s.real >= 0):
        raise ValueError("ADI shifts must be non-empty with negative real parts")
    cplx = s[s.imag != 0]
    if not np.allclose(np.sort_complex(cplx), np.sort_complex(np.conj(cplx))):
        raise ValueError("complex ADI shifts must come in complex-conjugate pairs")
    return s[s.imag >= 0]


def lradi(
    A: Matrix,
    B: Matrix,
    E: Matrix | None = None,
    *,
    trans: bool = False,
    tol: float = 1e-10,
    maxiter: int = 500,
    shifts: str | np.ndarray = "auto",
    num_shifts: int = 10,
    projection_blocks: int = 6,
) -> LRADIResult:
    """Low-rank ADI for ``A X E^T + E X A^T = -B B^T`` with X ~ Z Z^T (Z real N x k).

    ``trans=True`` solves ``A^T X E + E^T X A = -C^T C`` instead; pass C (p x N) as ``B``.
    A, E: N x N (scipy.sparse or dense), the pencil asymptotically stable; B: N x m.

    Residual-factor iteration (Benner, Kürschner, Saak 2013, Alg. 4), W_0 = B:

    * real p:   V = (A + p E)^{-1} W,  W <- W - 2 p E V,  Z <- [Z, sqrt(-2p) V]
    * complex p (double step for p, conj p, one complex solve):
      V = (A + p E)^{-1} W, g = 2 sqrt(-Re p), d = Re p / Im p,
      W <- W + g^2 E (Re V + d Im V),  Z <- [Z, g (Re V + d Im V), g sqrt(d^2+1) Im V]

    after which A Z Z^T E^T + E Z Z^T A^T + B B^T = W W^T exactly, so the stopping test
    ``||W||_2^2 <= tol ||B||_2^2`` is the true relative residual norm, at O(N m^2) per step.

    shifts: ``"auto"`` -- ``"penzl"`` for a symmetric pencil (real spectrum, where the
    min-max heuristic is near-optimal and a fixed cycled set needs only ``num_shifts`` LUs),
    ``"projection"`` otherwise; ``"projection"`` -- self-generating shifts (BKS 2014): the
    initial set from the eigenvalues of the pencil projected onto span(B), each further set
    from the pencil projected onto the last ``projection_blocks`` ADI blocks of Z, reduced to
    ``num_shifts`` by :func:`penzl_select` when larger; ``"penzl"`` -- Penzl's heuristic from
    Arnoldi Ritz values, used cyclically; or an array of stable shifts closed under
    conjugation, used cyclically. One LU of (A + p E) per distinct shift (cached while cycling).

    maxiter counts ADI steps, a complex pair as two; tol is on the relative residual above.

    Cost per step O(cost of one sparse LU solve with m right-hand sides + nnz(E) m + N m^2);
    memory O(N k) for Z plus one LU. No N x N dense matrix is formed for sparse input.
    """
    Aop, Eop = _prepare(A, E, trans)
    n = Aop.shape[0]
    W = _rhs_dense(B, n, trans)
    mult_E = (lambda X: X) if Eop is None else (lambda X: Eop @ X)

    mode = shifts if isinstance(shifts, str) else "given"
    symmetric = _is_symmetric(Aop) and (Eop is None or _is_symmetric(Eop))
    if mode == "auto":
        mode = "penzl" if symmetric else "projection"
    if mode == "given":
        batch = _user_shifts(np.asarray(shifts))
    elif mode == "penzl":
        batch = _half_pairs(penzl_shifts(Aop, W, Eop, num_shifts, symmetric))
    elif mode == "projection":
        batch = _half_pairs(_projected_eigs(Aop, Eop, W))
        if batch.size == 0:  # span(B) gives no stable Ritz value: fall back to Penzl
            batch = _half_pairs(penzl_shifts(Aop, W, Eop, num_shifts))
        batch = _half_pairs(penzl_select(_conj_closed(batch), num_shifts))
    else:
        raise ValueError(f"unknown shift strategy {shifts!r}")
    if batch.size == 0:
        raise RuntimeError("could not generate stable ADI shifts")
    cache_lus = mode != "projection"

    norm_b2 = float(np.linalg.norm(W.T @ W, 2))
    if norm_b2 == 0.0:
        return LRADIResult(np.zeros((n, 0)), np.zeros(0), 0, np.zeros(0, complex), True, 0)
    blocks: list[np.ndarray] = []
    residuals: list[float] = []
    used: list[complex] = []
    lus: dict[complex, Callable[[np.ndarray], np.ndarray]] = {}
    factorizations = 0
    steps = 0  # ADI steps counted as in the literature (a complex pair = 2)
    j = 0
    res = 1.0
    while res > tol and steps < maxiter:
        p = complex(batch[j])
        solve = lus.get(p)
        if solve is None:
            solve = _factorize(_shifted(Aop, Eop, p))
            factorizations += 1
            if cache_lus:
                lus[p] = solve
        if p.imag == 0:
            V = solve(W)
            W = W - (2.0 * p.real) * mult_E(V)
            new = np.sqrt(-2.0 * p.real) * V
            steps += 1
        else:
            V = solve(W.astype(complex))
            g = 2.0 * np.sqrt(-p.real)
            d = p.real / p.imag
            Vr = V.real + d * V.imag
            W = W + g * g * mult_E(Vr)
            new = np.hstack([g * Vr, (g * np.sqrt(d * d + 1.0)) * V.imag])
            steps += 2
        blocks.append(new)
        used.append(p)
        res = float(np.linalg.norm(W.T @ W, 2)) / norm_b2
        residuals.append(res)
        j += 1
        if j == batch.size:
            j = 0
            if not cache_lus:
                recent = np.hstack(blocks[-projection_blocks:])
                fresh = _half_pairs(_projected_eigs(Aop, Eop, recent))
                if fresh.size:
                    batch = _half_pairs(penzl_select(_conj_closed(fresh), num_shifts))
    Z = np.hstack(blocks) if blocks else np.zeros((n, 0))
    return LRADIResult(
        Z=Z,
        residual_norms=np.array(residuals),
        iterations=len(used),
        shifts=np.array(used, dtype=complex),
        converged=res <= tol,
        factorizations=factorizations,
    )


def _conj_closed(half: np.ndarray) -> np.ndarray:
    """Inverse of :func:`_half_pairs`: add the conjugate of every complex representative."""
    cplx = half[half.imag != 0]
    return np.concatenate([half, np.conj(cplx)])


# ---------------------------------------------------------------------------------------------
# Block-diagonal (modal) Lyapunov equations
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BlockDiagonalStructure:
    """A symmetric permutation making (A, E) block diagonal with blocks of size <= 2.

    perm: (N,) state indices; ``A[perm][:, perm]`` is block diagonal with consecutive blocks of
    the sizes ``sizes`` (each 1 or 2, in the order of ``perm``). Modal / first-order mechanical
    models with diagonal mass, damping and stiffness (x = [q; q']) have this structure.
    """

    perm: np.ndarray
    sizes: np.ndarray


def block_diagonal_structure(
    A: Matrix, E: Matrix | None = None, max_block: int = 2
) -> BlockDiagonalStructure | None:
    """Detect decoupled blocks: connected components of the pattern of |A| + |A|^T (+ |E| + |E|^T).

    Returns the structure when every component has at most ``max_block`` (<= 2) states, else
    None. States are grouped by component (stable sort), so a matrix already block diagonal
    gets the identity permutation. Shapes: A, E N x N (dense or sparse). Cost O(nnz + N) for
    sparse input (O(N^2) to scan a dense one).
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    if not 1 <= max_block <= 2:
        raise ValueError("max_block must be 1 or 2")
    pattern = abs(sp.csr_matrix(A))
    if E is not None:
        pattern = pattern + abs(sp.csr_matrix(E))
    n_comp, labels = connected_components(pattern, directed=True, connection="weak")
    sizes = np.bincount(labels, minlength=n_comp)
    if sizes.max() > max_block:
        return None
    # labels are numbered in order of discovery, so after the stable sort block k is component k
    return BlockDiagonalStructure(perm=np.argsort(labels, kind="stable"), sizes=sizes)


def _padded_blocks(M: Matrix, structure: BlockDiagonalStructure, pad: np.ndarray | None) -> np.ndarray:
    """(nb, 2, 2) diagonal blocks of M in ``structure``; a 1 x 1 block a becomes diag(a, pad)."""
    import scipy.sparse as sp

    Ms = sp.csr_matrix(M)
    starts = np.r_[0, np.cumsum(structure.sizes)[:-1]]
    first = structure.perm[starts]
    second = structure.perm[np.minimum(starts + 1, structure.perm.size - 1)]
    two = structure.sizes == 2
    out = np.zeros((structure.sizes.size, 2, 2))
    out[:, 0, 0] = np.asarray(Ms[first, first]).ravel()
    out[two, 0, 1] = np.asarray(Ms[first[two], second[two]]).ravel()
    out[two, 1, 0] = np.asarray(Ms[second[two], first[two]]).ravel()
    out[two, 1, 1] = np.asarray(Ms[second[two], second[two]]).ravel()
    out[~two, 1, 1] = out[~two, 0, 0] if pad is None else pad[~two]
    return out


def block_diagonal_lyapunov(
    A: Matrix,
    B: Matrix,
    E: Matrix | None = None,
    *,
    trans: bool = False,
    structure: BlockDiagonalStructure | None = None,
    max_pairs: int = 200_000,
) -> np.ndarray:
    """Dense X of ``A X E^T + E X A^T + B B^T = 0`` for block-diagonal (A, E), blocks <= 2.

    ``trans=True``: ``A^T X E + E^T X A + C^T C = 0`` with C (p x N) passed as ``B``.
    With F = E^{-1} A = diag(F_i), G = E^{-1} B = [G_i] (per block) the equation decouples into
    one Sylvester equation per block pair (Antoulas 2005, Sec. 6.1; the modal Gramian)::

        F_i X_ij + X_ij F_j^T = -G_i G_j^T,   i.e. (F_i (x) I + I (x) F_j) vec_r(X_ij) = -vec_r(G_i G_j^T),

    a 4 x 4 solve per pair, batched over pairs with numpy (1 x 1 blocks are padded with a
    decoupled dummy state of zero input, whose solution is exactly 0). ``structure`` from
    :func:`block_diagonal_structure` (computed when None; ValueError if A is not such).
    The pencil must be asymptotically stable (F_i, F_j without eigenvalue pairs summing to 0).

    Returns X (N x N, symmetric, in the original state order). Cost: O(nb^2) 4 x 4 solves, i.e.
    O(N^2) time, O(N^2) memory for X plus O(max_pairs) workspace; nb = number of blocks.
    """
    structure = structure or block_diagonal_structure(A, E)
    if structure is None:
        raise ValueError("(A, E) is not block diagonal with blocks of size <= 2 under any permutation")
    n = structure.perm.size
    G = _rhs_dense(B, n, trans)
    nb = structure.sizes.size
    starts = np.r_[0, np.cumsum(structure.sizes)[:-1]]
    two = structure.sizes == 2
    Fb = _padded_blocks(A, structure, None)
    Gb = np.zeros((nb, 2, G.shape[1]))
    Gb[:, 0] = G[structure.perm[starts]]
    Gb[two, 1] = G[structure.perm[starts[two] + 1]]
    if trans:  # the observability equation is the controllability one of (A^T, C^T, E^T)
        Fb = np.swapaxes(Fb, 1, 2)
    if E is not None:
        Eb = _padded_blocks(E, structure, np.ones(nb))
        if trans:
            Eb = np.swapaxes(Eb, 1, 2)
        Fb = np.linalg.solve(Eb, Fb)
        Gb = np.linalg.solve(Eb, Gb)
    eye = np.eye(2)
    left = np.einsum("iac,bd->iabcd", Fb, eye).reshape(nb, 4, 4)   # F_i (x) I
    right = np.einsum("ac,jbd->jabcd", eye, Fb).reshape(nb, 4, 4)  # I (x) F_j
    Xb = np.empty((nb, nb, 2, 2))
    rows = max(1, max_pairs // nb)
    for i0 in range(0, nb, rows):
        i1 = min(nb, i0 + rows)
        K = left[i0:i1, None] + right[None, :]
        rhs = -np.einsum("iam,jbm->ijab", Gb[i0:i1], Gb).reshape(i1 - i0, nb, 4, 1)
        Xb[i0:i1] = np.linalg.solve(K, rhs).reshape(i1 - i0, nb, 2, 2)
    Xp = Xb.transpose(0, 2, 1, 3).reshape(2 * nb, 2 * nb)
    valid = np.ones((nb, 2), dtype=bool)
    valid[~two, 1] = False
    valid = valid.ravel()
    X = np.empty((n, n))
    order = structure.perm
    X[np.ix_(order, order)] = Xp[np.ix_(valid, valid)]
    return 0.5 * (X + X.T)


def modal_gramian_factor(
    A: Matrix,
    B: Matrix,
    E: Matrix | None = None,
    *,
    trans: bool = False,
    structure: BlockDiagonalStructure | None = None,
) -> np.ndarray:
    """Factor L (N x k) with X = L L^T from :func:`block_diagonal_lyapunov` (same arguments).

    Pivoted Cholesky (LAPACK ``dpstrf``, Higham 2009 "Cholesky factorization", WIREs Comp. Stat.
    1(2)): Pi^T X Pi = R^T R stopped at the numerical rank k (pivot <= N eps max diag X), and
    L = Pi R^T[:, :k]. Rank-revealing, so numerically null directions (many for lightly damped
    structures) are dropped -- which also keeps the Hankel SVD of Lo^T Lc fast; an ``eigh``
    factor with its ~1e-30 columns made LAPACK's gesvd 8x slower on ISS 12A.
    Cost: O(N^2) for X plus O(N^2 k) for the factorization.
    """
    from scipy.linalg import lapack

    X = block_diagonal_lyapunov(A, B, E, trans=trans, structure=structure)
    if not np.any(X):
        return np.zeros((X.shape[0], 0))
    R, piv, rank, info = lapack.dpstrf(X, lower=1)
    if info < 0:
        raise RuntimeError(f"dpstrf failed with info {info}")
    L = np.empty((X.shape[0], rank))
    L[piv - 1] = np.tril(R)[:, :rank]
    return L
