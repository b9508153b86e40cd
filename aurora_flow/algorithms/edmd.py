"""Extended DMD with control (EDMDc; Williams, Kevrekidis & Rowley 2015, Korda & Mezić 2018).

Rule: a dictionary ψ(s) = [s; g(s)] of the reduced coordinates s and observables g, and the
least-squares linear predictor on snapshot pairs,

    ψ(s_{k+1}) ≈ A ψ(s_k) + B u_k,   [A B] = argmin Σ_k ‖ψ(s_{k+1}) − A ψ(s_k) − B u_k‖²,

solved as one lstsq on the regressors scaled to unit RMS per row (units of positions, rates
and inputs differ by orders of magnitude), with an optional ridge λ·mean(diag(GGᵀ)). Cost
O(K (r_z + m)²) for K pairs.

Observables of a rigid body whose coordinates hold a rotation vector φ and body rates ω
(:func:`rigid_body_observables`): ``thrust_direction`` R(φ)e_z − e_z (the body z axis, along
which the rotors push: the translational dynamics are linear in it), ``rotation`` the entries
of R(φ) − I, ``gyroscopic`` the products ωᵢωⱼ (ω × Iω), ``attitude_rates`` φᵢωⱼ (the
kinematics φ̇ = J_r⁻¹(φ)ω to second order). :func:`quadratic_observables` gives the products of
leading coordinates for a model without that structure.

Coordinates of a rigid body carrying a cord of point masses (:func:`cable_coordinates`): the
12 rigid-body states exactly, and the cord in the frame moving with the body, c_k − p and
w_k − v, reduced by one POD basis V_c of the relative node positions in the mass-weighted
inner product (SVD of M^{1/2}(C − p)), used for positions and velocities alike. The relative
frame removes the vehicle's translation from the cord snapshots, and the same
mass-orthonormal basis for both halves keeps the cord's kinematics (ċ = w) and the symmetry of
its stiffness: with POD of absolute node coordinates, positions and velocities mixed, the
stiff axial springs between the vehicle and the first node act on small differences of
large, separately truncated coordinates, and both the Galerkin projection and the regression
become unstable.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from aurora_flow.algorithms.robots.rotations import exp_so3, exp_so3_symbolic
from aurora_flow.algorithms.robots.symbolic import is_symbolic

RIGID_BODY_OBSERVABLES = ("thrust_direction", "rotation", "gyroscopic", "attitude_rates")
_E_Z = np.array([0.0, 0.0, 1.0])
_IU = np.triu_indices(3)


def rigid_body_observables(s: Any, names: Sequence[str], attitude: slice = slice(3, 6),
                           rates: slice = slice(9, 12)) -> Any:
    """g(s) for the named observables (module docstring), φ = s[attitude], ω = s[rates]; ``s`` a
    numpy vector or a CasADi column (the graph an NMPC differentiates)."""
    symbolic = is_symbolic(s)
    phi, w = s[attitude], s[rates]
    R = None
    if "thrust_direction" in names or "rotation" in names:
        R = exp_so3_symbolic(phi) if symbolic else exp_so3(phi)
    out = []
    for name in names:
        if name == "thrust_direction":
            out += [R[i, 2] - _E_Z[i] for i in range(3)]
        elif name == "rotation":
            out += [R[i, j] - float(i == j) for i in range(3) for j in range(3)]
        elif name == "gyroscopic":
            out += [w[i] * w[j] for i, j in zip(*_IU)]
        elif name == "attitude_rates":
            out += [phi[i] * w[j] for i in range(3) for j in range(3)]
        else:
            raise ValueError(f"unknown rigid-body observable {name!r} (known: {', '.join(RIGID_BODY_OBSERVABLES)})")
    return _column(out, symbolic)


def quadratic_observables(s: Any, count: int) -> Any:
    """The products sᵢsⱼ, i ≤ j < ``count``, of the leading coordinates (numpy or CasADi)."""
    n = min(count, s.shape[0])
    return _column([s[i] * s[j] for i, j in zip(*np.triu_indices(n))], is_symbolic(s))


def _column(entries: list[Any], symbolic: bool) -> Any:
    if symbolic:
        import casadi as ca

        return ca.vertcat(*entries) if entries else ca.DM.zeros(0, 1)
    return np.array(entries, dtype=float)


def edmdc_fit(Z: Sequence[np.ndarray], U: Sequence[np.ndarray], ridge: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(A (r_z × r_z), B (r_z × m)) from runs Z_i (r_z × (K_i + 1)) under inputs U_i (K_i × m)."""
    G = np.hstack([np.vstack([Zi[:, :-1], np.asarray(Ui, dtype=float).T]) for Zi, Ui in zip(Z, U)])
    P = np.hstack([Zi[:, 1:] for Zi in Z])
    scale = np.sqrt(np.mean(G**2, axis=1))
    scale[scale == 0.0] = 1.0
    Gs = G / scale[:, None]
    if ridge > 0.0:
        H = Gs @ Gs.T
        H[np.diag_indices_from(H)] += ridge * float(np.trace(H)) / H.shape[0]
        W = np.linalg.solve(H, Gs @ P.T).T
    else:
        W = np.linalg.lstsq(Gs.T, P.T, rcond=None)[0].T
    W = W / scale[None, :]
    nz = Z[0].shape[0]
    return W[:, :nz], W[:, nz:]


def cable_coordinates(D: np.ndarray, nodes: int, node_mass: np.ndarray, order: int | None = None,
                      energy: float = 0.999999) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Φ, Ψ, σ) with s = Ψᵀ(x − x̄), x ≈ x̄ + Φ s, ΨᵀΦ = I (module docstring), for states
    x = [p, φ, v, ω, c₁…c_K, w₁…w_K] and deviation snapshots D (N × K_s); σ the singular values
    of the mass-weighted relative node positions, the cord order from ``order`` or ``energy``.
    s = [12 rigid-body states; V_cᵀM^{1/2}(c − p); V_cᵀM^{1/2}(w − v)]."""
    K = int(nodes)
    n = 12 + 6 * K
    if D.shape[0] != n:
        raise ValueError(f"expected N = 12 + 6·{K} = {n} states, got {D.shape[0]}")
    root_m = np.sqrt(np.repeat(np.asarray(node_mass, dtype=float), 3))
    rel = D[12:12 + 3 * K] - np.tile(D[0:3], (K, 1))
    Uc, sv, _ = np.linalg.svd(root_m[:, None] * rel, full_matrices=False)
    if order is None:
        cum = np.cumsum(sv**2) / max(float(np.sum(sv**2)), np.finfo(float).tiny)
        order = int(np.searchsorted(cum, energy) + 1)
    rc = max(1, min(int(order), Uc.shape[1]))
    lift_c, proj_c = Uc[:, :rc] / root_m[:, None], Uc[:, :rc] * root_m[:, None]
    tile = np.tile(np.eye(3), (K, 1))  # node offsets follow the body: c_k = p + (c_k − p)
    Phi = np.zeros((n, 12 + 2 * rc))
    Psi = np.zeros_like(Phi)
    Phi[:12, :12] = np.eye(12)
    Phi[12:12 + 3 * K, 0:3] = tile
    Phi[12 + 3 * K:, 6:9] = tile
    Phi[12:12 + 3 * K, 12:12 + rc] = lift_c
    Phi[12 + 3 * K:, 12 + rc:] = lift_c
    Psi[:12, :12] = np.eye(12)
    Psi[12:12 + 3 * K, 12:12 + rc] = proj_c
    Psi[12 + 3 * K:, 12 + rc:] = proj_c
    Psi[0:3, 12:12 + rc] = -tile.T @ proj_c  # a = V_cᵀM^{1/2}(c − p) = Ψ_cᵀ c − (Σ_k Ψ_c,k)ᵀ p
    Psi[6:9, 12 + rc:] = -tile.T @ proj_c
    return Phi, Psi, sv
