"""Discrete-time LQR design helpers on (reduced) linear models.

:func:`~aurora_flow.algorithms.riccati.solve_dare` does the Riccati solve (doubling, checked,
with scipy's QZ solver as the fallback); this module adds what a library
does not: a stabilizability check with a readable error before the solver fails obscurely,
the steady-state tracking feed-forward with the non-square case handled and documented,
integral augmentation, the paper's snapshot-variance state weight computed without ever
forming the N x N matrix, and the discrete Lyapunov matrix used by the dwell-time theorem.

Conventions: x_{k+1} = Ad x_k + Bd u_k, y_k = Cd x_k + Dd u_k, control u_k = -K x_k.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import scipy.sparse as sps

__all__ = [
    "LQRGain",
    "dc_gain_directions",
    "dlqr",
    "integral_augment",
    "internal_model",
    "internal_model_augment",
    "is_stabilizable",
    "lyapunov_matrix",
    "state_variance_weights",
    "state_weight_from_snapshots",
    "tracking_feedforward",
]


@dataclass(frozen=True)
class LQRGain:
    """Result of :func:`dlqr`.

    Attributes:
        K: (m, n) state-feedback gain, u = -K x.
        P: (n, n) stabilizing solution of the DARE.
        closed_loop_eigenvalues: (n,) complex eigenvalues of Ad - Bd K.
        input_cost_share: tr(KᵀRK) / tr(Q + KᵀRK), the input term's share of the stage cost at a
            state of unit covariance (the cross term left out of both). Near 0 the input weight
            is inactive: the gain is at its cheap-control limit, and a smaller R cannot change it.
    """

    K: np.ndarray
    P: np.ndarray
    closed_loop_eigenvalues: np.ndarray
    input_cost_share: float


def _as_2d(a: np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.ndim == 1:
        arr = arr.reshape(-1, 1)
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array, got shape {arr.shape}")
    return arr


def is_stabilizable(Ad: np.ndarray, Bd: np.ndarray, *, tol: float | None = None) -> bool:
    """Discrete-time stabilizability of (Ad, Bd) by the PBH test.

    (Ad, Bd) is stabilizable iff rank [Ad - λI, Bd] = n for every eigenvalue λ of Ad with
    |λ| >= 1 (Hautus test; Zhou, Doyle & Glover, *Robust and Optimal Control*, Thm. 3.2).
    The rank is decided by the smallest singular value relative to ‖[Ad, Bd]‖₂; ``tol``
    defaults to n·eps·1e3.

    Shapes: Ad (n, n), Bd (n, m). Cost: O(n³) per unstable eigenvalue.
    """
    A = _as_2d(Ad, "Ad")
    B = _as_2d(Bd, "Bd")
    n = A.shape[0]
    scale = max(np.linalg.norm(np.hstack([A, B]), 2), 1.0)
    tol = n * np.finfo(float).eps * 1e3 if tol is None else tol
    for lam in np.linalg.eigvals(A):
        if abs(lam) < 1.0 - 1e-12:
            continue
        M = np.hstack([A - lam * np.eye(n), B])
        smin = np.linalg.svd(M, compute_uv=False)[-1]
        if smin <= tol * scale:
            return False
    return True


def dlqr(
    Ad: np.ndarray,
    Bd: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    N: np.ndarray | None = None,
) -> LQRGain:
    """Infinite-horizon discrete LQR: minimise Σ_k xᵀQx + uᵀRu + 2xᵀNu, u = -K x.

    P solves the DARE  P = AᵀPA − (AᵀPB + N)(R + BᵀPB)⁻¹(BᵀPA + Nᵀ) + Q  and
    K = (R + BᵀPB)⁻¹(BᵀPA + Nᵀ)  (Anderson & Moore, *Optimal Control*, ch. 2).

    Shapes: Ad (n, n), Bd (n, m), Q (n, n) symmetric PSD, R (m, m) symmetric PD,
    N (n, m) or None. Cost: O(n³) (:func:`~aurora_flow.algorithms.riccati.solve_dare`).

    Raises:
        ValueError: if (Ad, Bd) is not stabilizable (PBH test) or the DARE has no
            stabilizing solution (e.g. a unit-circle mode of Ad invisible to Q).
    """
    from aurora_flow.algorithms.riccati import solve_dare

    A = _as_2d(Ad, "Ad")
    B = _as_2d(Bd, "Bd")
    Q = _as_2d(Q, "Q")
    R = _as_2d(R, "R")
    n, m = B.shape
    if A.shape != (n, n) or Q.shape != (n, n) or R.shape != (m, m):
        raise ValueError(
            f"shape mismatch: Ad {A.shape}, Bd {B.shape}, Q {Q.shape}, R {R.shape}"
        )
    if not is_stabilizable(A, B):
        rho = max(abs(np.linalg.eigvals(A)))
        raise ValueError(
            "(Ad, Bd) is not stabilizable: an eigenvalue of Ad with |λ| >= 1 is "
            f"uncontrollable (PBH test; spectral radius of Ad = {rho:.6g}); no LQR gain exists"
        )
    S = None if N is None else _as_2d(N, "N")
    try:
        P = solve_dare(A, B, Q, R, S)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(
            "the DARE has no stabilizing solution (check that R is positive definite and that "
            f"no mode of Ad on the unit circle is unobservable through Q): {exc}"
        ) from exc
    P = 0.5 * (P + P.T)
    BtP = B.T @ P
    rhs = BtP @ A if S is None else BtP @ A + S.T
    K = np.linalg.solve(R + BtP @ B, rhs)
    eig = np.linalg.eigvals(A - B @ K)
    if eig.size and max(abs(eig)) >= 1.0:
        raise ValueError(
            "the DARE solution is not stabilizing (closed-loop spectral radius "
            f"{max(abs(eig)):.6g} >= 1): a mode of Ad on the unit circle is unobservable through Q"
        )
    input_term = float(np.einsum("ij,ik,kj->", K, R, K))
    share = input_term / (float(np.trace(Q)) + input_term) if input_term > 0 else 0.0
    return LQRGain(K=K, P=P, closed_loop_eigenvalues=eig, input_cost_share=share)


def tracking_feedforward(
    Ad: np.ndarray,
    Bd: np.ndarray,
    Cd: np.ndarray,
    Dd: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Steady-state maps x_ss = Nx y_ref, u_ss = Nu y_ref for constant references.

    Solves  [[Ad − I, Bd], [Cd, Dd]] [Nx; Nu] = [0; I_p]  (Franklin, Powell & Workman,
    *Digital Control of Dynamic Systems*, §8.4). The tracking law is
    u = Nu y_ref − K (x − Nx y_ref).

    The system matrix M is (n+p) × (n+m). It is solved in the least-squares,
    minimum-norm sense (``numpy.linalg.lstsq``, i.e. the pseudo-inverse):
    - m = p and M invertible: the unique exact solution;
    - m > p (more inputs than outputs): the minimum-norm [Nx; Nu] among the exact ones;
    - m < p (fewer inputs than outputs): the least-squares fit; exact tracking of every
      reference is then impossible in general and the residual is non-zero.

    Shapes: Ad (n, n), Bd (n, m), Cd (p, n), Dd (p, m) or None → Nx (n, p), Nu (m, p).
    Cost: O((n+p)(n+m)²).
    """
    A = _as_2d(Ad, "Ad")
    B = _as_2d(Bd, "Bd")
    C = _as_2d(Cd, "Cd")
    n, m = B.shape
    p = C.shape[0]
    D = np.zeros((p, m)) if Dd is None else _as_2d(Dd, "Dd")
    M = np.block([[A - np.eye(n), B], [C, D]])
    rhs = np.vstack([np.zeros((n, p)), np.eye(p)])
    sol, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    return sol[:n], sol[n:]


def equilibrium_targets(
    Ad: np.ndarray,
    Bd: np.ndarray,
    Cd: np.ndarray,
    output_weight: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Steady-state maps x_ss = Nx y_ref, u_ss = Nu y_ref that are exact equilibria and fit the
    outputs in the weighted least-squares sense, for a system with fewer inputs than outputs.

    Every equilibrium of x⁺ = Ad x + Bd u is x = X u, X = (I − Ad)⁻¹ Bd; u minimises
    ‖W^{1/2}(Cd X u − y_ref)‖, so Nu = (W^{1/2} Cd X)⁺ W^{1/2} and Nx = X Nu. Unlike
    :func:`tracking_feedforward`'s least squares over [x; u], the residual falls on the outputs
    only: (Nx, Nu) stays an equilibrium, which is what makes a finite-horizon MPC with the LQR
    terminal cost equal the LQR law about it.

    Shapes: Ad (n, n) with no eigenvalue 1, Bd (n, m), Cd (p, n), output_weight W (p,) of
    positive weights → Nx (n, p), Nu (m, p). Cost: O(n³ + n² m).
    """
    A = _as_2d(Ad, "Ad")
    B = _as_2d(Bd, "Bd")
    C = _as_2d(Cd, "Cd")
    w = np.sqrt(np.asarray(output_weight, dtype=float).ravel())
    X = np.linalg.solve(np.eye(A.shape[0]) - A, B)
    Nu = np.linalg.pinv(w[:, None] * (C @ X)) * w[None, :]
    return X @ Nu, Nu


def without_frozen_modes(
    Ad: np.ndarray,
    Ts: float,
    rate: float,
) -> np.ndarray:
    """Orthonormal coordinates Z (n, k) of the quotient of x⁺ = Ad x by its frozen modes, those
    with continuous eigenvalue |Re ln λ|/Ts and |Im ln λ|/Ts below ``rate`` (1/s): stable or
    unstable, they neither decay nor grow nor turn within 1/``rate`` seconds.

    The ordered real Schur form Zᵀ Ad Z = [[T_ff, T_fk], [0, T_kk]] with the frozen eigenvalues
    first makes span(Z_f) invariant, so z = Z_kᵀ x obeys z⁺ = T_kk z + Z_kᵀ B u exactly; the
    frozen part only adds C Z_f x_f to the outputs, a constant over any run shorter than
    1/``rate``. Why: a mode on or next to the unit circle that the inputs and outputs barely
    reach (a free mobile base's position in a ROM, seen at 10⁻⁴ through its basis) makes the
    Riccati equations singular and a constant disturbance indistinguishable from it, while it
    changes nothing a controller can do within a run. Returns Z_k (all of I when none is frozen).

    Shapes: Ad (n, n) → Z (n, k), k = n − #frozen. Cost: O(n³).
    """
    import scipy.linalg as sla

    A = _as_2d(Ad, "Ad")
    threshold = math.exp(-rate * Ts)

    def frozen(re: float, im: float) -> bool:
        return threshold <= abs(complex(re, im)) <= 1.0 / threshold and abs(math.atan2(im, re)) < rate * Ts

    _, Z, k = sla.schur(A, output="real", sort=frozen)
    return Z[:, k:]


def integral_augment(
    Ad: np.ndarray, Bd: np.ndarray, Cd: np.ndarray, Ts: float
) -> tuple[np.ndarray, np.ndarray]:
    """Augment the plant with a discrete integrator of the tracking error.

    z_{k+1} = z_k + Ts (y_ref − Cd x_k), so the augmented state ξ = [x; z] obeys
    ξ_{k+1} = Aa ξ_k + Ba u_k + [0; Ts I] y_ref with
    Aa = [[Ad, 0], [−Ts Cd, I_p]],  Ba = [[Bd], [0]].
    A gain Ka = [Kx, Kz] from :func:`dlqr` on (Aa, Ba) gives u = −Kx x − Kz z; any
    stabilizing Ka drives y − y_ref to zero under constant references and disturbances
    (internal model principle). Cd must not have a feed-through (D = 0).

    Shapes: Ad (n, n), Bd (n, m), Cd (p, n) → Aa (n+p, n+p), Ba (n+p, m). Cost: O((n+p)²).
    """
    A = _as_2d(Ad, "Ad")
    B = _as_2d(Bd, "Bd")
    C = _as_2d(Cd, "Cd")
    n, m = B.shape
    p = C.shape[0]
    Aa = np.block([[A, np.zeros((n, p))], [-Ts * C, np.eye(p)]])
    Ba = np.vstack([B, np.zeros((p, m))])
    return Aa, Ba


def internal_model(p: int, Ts: float, *, integral: bool, omega: float | None,
                   directions: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Discrete internal model of the reference/disturbance exosystem for p error channels
    (internal model principle, Francis & Wonham 1976): w_{k+1} = A_w w_k + B_w e_k, e = y_ref − y.

    Integrator (constant signals): A_w = I_p, B_w = Ts I_p; with ``directions`` P (p, k),
    orthonormal columns, only the error components Pᵀe are integrated: A_w = I_k, B_w = Ts Pᵀ
    (see :func:`dc_gain_directions`). Resonator at ω (sinusoids of
    frequency ω): per channel A_w = [[cos θ, sin θ], [−sin θ, cos θ]], θ = ωTs, B_w = Ts [0; 1],
    poles e^{±jθ}, so any stabilizing loop has zero steady-state error at ω. With both, the
    integrator block comes first. Shapes: A_w (nw, nw), B_w (nw, p), nw = k·integral + 2p·resonator
    (k = p without ``directions``). Cost: O(nw²).
    """
    blocks_a, blocks_b = [], []
    if integral:
        P = np.eye(p) if directions is None else _as_2d(directions, "directions")
        if P.shape[0] != p:
            raise ValueError(f"directions must have {p} rows, got shape {P.shape}")
        blocks_a.append(np.eye(P.shape[1]))
        blocks_b.append(Ts * P.T)
    if omega is not None:
        c, s = np.cos(omega * Ts), np.sin(omega * Ts)
        rot = np.array([[c, s], [-s, c]])
        blocks_a.append(np.kron(np.eye(p), rot))
        blocks_b.append(Ts * np.kron(np.eye(p), np.array([[0.0], [1.0]])))
    if not blocks_a:
        return np.zeros((0, 0)), np.zeros((0, p))
    nw = sum(b.shape[0] for b in blocks_a)
    Aw = np.zeros((nw, nw))
    i = 0
    for b in blocks_a:
        Aw[i:i + b.shape[0], i:i + b.shape[0]] = b
        i += b.shape[0]
    return Aw, np.vstack(blocks_b)


def dc_gain_directions(
    Ad: np.ndarray, Bd: np.ndarray, Cd: np.ndarray, Dd: np.ndarray | None, rcond: float
) -> tuple[np.ndarray, np.ndarray]:
    """Output directions in which the model's DC gain is well conditioned.

    G(1) = Cd (I − Ad)⁻¹ Bd + Dd = U Σ Vᵀ (SVD); returns U_k, the left singular vectors with
    σᵢ ≥ rcond·σ₁, and all σ. Integral action is only sound in directions where the model's
    DC gain has the right sign on the true plant (integral controllability needs the
    eigenvalues of G_true(1) G(1)⁺ in the right half plane; Morari & Zafiriou, *Robust Process
    Control*, §6.5): a singular value below the model's error cannot be trusted in sign.

    Shapes: Ad (n, n), Bd (n, m), Cd (p, n), Dd (p, m) or None → U_k (p, k), σ (min(p, m),).
    Cost: O(n³ + p m min(p, m)).

    Raises:
        ValueError: if Ad has an eigenvalue at 1 (no DC gain) or rcond is not in (0, 1).
    """
    if not 0.0 < rcond < 1.0:
        raise ValueError(f"rcond must be in (0, 1), got {rcond}")
    A, B, C = _as_2d(Ad, "Ad"), _as_2d(Bd, "Bd"), _as_2d(Cd, "Cd")
    n = A.shape[0]
    try:
        G = C @ np.linalg.solve(np.eye(n) - A, B)
    except np.linalg.LinAlgError as exc:
        raise ValueError("Ad has an eigenvalue at 1: the DC gain is undefined") from exc
    if Dd is not None:
        G = G + _as_2d(Dd, "Dd")
    U, s, _ = np.linalg.svd(G)
    k = int(np.sum(s >= rcond * s[0])) if s.size and s[0] > 0 else 0
    return U[:, :k], s


def internal_model_augment(
    Ad: np.ndarray, Bd: np.ndarray, Cd: np.ndarray, Aw: np.ndarray, Bw: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Plant in series with the internal model w_{k+1} = A_w w_k + B_w (y_ref − Cd x_k):
    Aa = [[Ad, 0], [−B_w Cd, A_w]], Ba = [[Bd], [0]] (:func:`integral_augment` is A_w = I, B_w = Ts I).

    Shapes: Ad (n, n), Bd (n, m), Cd (p, n), Aw (nw, nw), Bw (nw, p) → Aa (n+nw, n+nw), Ba (n+nw, m).
    Cost: O((n+nw)²)."""
    A, B, C = _as_2d(Ad, "Ad"), _as_2d(Bd, "Bd"), _as_2d(Cd, "Cd")
    n, m = B.shape
    nw = Aw.shape[0]
    Aa = np.block([[A, np.zeros((n, nw))], [-Bw @ C, Aw]])
    Ba = np.vstack([B, np.zeros((nw, m))])
    return Aa, Ba


def state_variance_weights(
    snapshots: np.ndarray | sps.spmatrix, *, eps: float = 1e-6
) -> np.ndarray:
    """Diagonal of the paper's state weight, q_i = 1 / Var(x_i).

    Var(x_i) is the population variance (ddof = 0) of row i of the snapshot matrix over its
    K columns (time samples). A (near-)constant state would get an infinite weight, so the
    variance is floored at ``eps · mean_i Var(x_i)``: such states are weighted like the
    most penalised ones the data can resolve, but no more than 1/eps times the mean weight.

    Shapes: snapshots (N, K), dense or scipy.sparse → q (N,). Cost: O(nnz) memory-light.

    Raises:
        ValueError: if every state has zero variance (nothing to normalise by).
    """
    import scipy.sparse as sps

    if sps.issparse(snapshots):
        X = sps.csr_matrix(snapshots, dtype=float)
        K = X.shape[1]
        mean = np.asarray(X.mean(axis=1)).ravel()
        mean_sq = np.asarray(X.multiply(X).mean(axis=1)).ravel()
        var = np.maximum(mean_sq - mean**2, 0.0)
    else:
        X = np.asarray(snapshots, dtype=float)
        if X.ndim != 2:
            raise ValueError(f"snapshots must be (N, K), got shape {X.shape}")
        K = X.shape[1]
        var = X.var(axis=1)
    if K < 2:
        raise ValueError("need at least 2 snapshots (columns) to estimate a variance")
    mean_var = float(var.mean())
    if not mean_var > 0.0:
        raise ValueError("all states have zero variance over the snapshots; Qx is undefined")
    return 1.0 / np.maximum(var, eps * mean_var)


def state_weight_from_snapshots(
    snapshots: np.ndarray | sps.spmatrix,
    basis: np.ndarray | None,
    *,
    eps: float = 1e-6,
) -> np.ndarray | sps.dia_array:
    """Reduced LQR state weight Qr = Φᵀ Qx Φ with Qx = diag(1/Var(x_i)) (paper, Control Agent).

    Computed as Φᵀ (q ⊙ Φ) with q from :func:`state_variance_weights` (floor ``eps``
    relative to the mean variance), never forming the N × N matrix Qx.

    Shapes: snapshots (N, K); basis Φ (N, r) → Qr (r, r) dense symmetric. With
    ``basis=None`` (full-order design) the result is Qx itself as a sparse diagonal
    (N, N) ``scipy.sparse.dia_array``. Cost: O(N K + N r²).
    """
    import scipy.sparse as sps

    q = state_variance_weights(snapshots, eps=eps)
    if basis is None:
        return sps.dia_array((q[np.newaxis, :], [0]), shape=(q.size, q.size))
    Phi = _as_2d(basis, "basis")
    if Phi.shape[0] != q.size:
        raise ValueError(f"basis has {Phi.shape[0]} rows but snapshots have {q.size} states")
    Qr = Phi.T @ (q[:, np.newaxis] * Phi)
    return 0.5 * (Qr + Qr.T)


def lyapunov_matrix(Acl: np.ndarray) -> np.ndarray:
    """Discrete Lyapunov matrix P ≻ 0 with Aclᵀ P Acl − P = −I (Theorem 1, dwell time).

    V(r) = rᵀ P r then decreases along r_{k+1} = Acl r_k: V_{k+1} − V_k = −‖r_k‖².
    Solved with ``scipy.linalg.solve_discrete_lyapunov`` (Bartels–Stewart, O(n³)).

    Shapes: Acl (n, n) → P (n, n) symmetric positive definite.

    Raises:
        ValueError: if Acl is not Schur stable (no positive definite solution exists).
    """
    import scipy.linalg as sla

    A = _as_2d(Acl, "Acl")
    rho = float(max(abs(np.linalg.eigvals(A)))) if A.size else 0.0
    if rho >= 1.0:
        raise ValueError(
            f"Acl is not Schur stable (spectral radius {rho:.6g} >= 1); no Lyapunov matrix exists"
        )
    # solve_discrete_lyapunov(a, q) solves a X aᴴ − X + q = 0; take a = Aclᵀ.
    P = sla.solve_discrete_lyapunov(A.T, np.eye(A.shape[0]))
    return 0.5 * (P + P.T)
