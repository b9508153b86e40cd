"""Quadrotor carrying a payload on an elastic cord of lumped masses, written by hand.

Rigid body (12 states): position p and velocity v in the world frame (z up), attitude as a
rotation vector φ (:mod:`.rotations`, valid for |φ| < 2π, i.e. through flips short of a full
turn about one axis) and body angular velocity ω. Rotor i at rᵢ = (xᵢ, yᵢ) from the mass
centre, spin sᵢ = +1 (ccw seen from above) or −1, squared speed Ωᵢ² = Ω_max² (ūᵢ + uᵢ):
thrust k_F Ωᵢ² along body z and reaction torque −sᵢ k_M Ωᵢ² about it. Inputs u are the
squared rotor speeds normalized by Ω_max², minus the hover trim ū (so 0 ≤ ū + u ≤ 1 is the
motor range); motor lag and blade flapping are not modelled.

Cord (6 states per node): K point masses at positions c_k with velocities w_k, node K the
payload; segment j joins node j to j+1, node 0 being the attachment point a = p + R r_a
below the mass centre (velocity v + R(ω × r_a)). Each segment is a Kelvin–Voigt spring of
rest length l₀ = L/K: tension T = k_s(ℓ − l₀) + c_s ℓ̇ along e = d/ℓ, k_s = EA/l₀,
c_s = ηA/l₀ (ηA the cord's axial damping), and T = 0 when that is negative or ℓ ≤ l₀: a cord
pulls and never pushes. (A two-sided spring would make a compressed chain of point masses
buckle at rates √(|T|/(m ℓ)) ~ 10² s⁻¹ whenever the payload falls freely, e.g. in a flip.)
f is continuous but its Jacobian jumps where a segment goes slack; the hanging cord is taut.
Equations::

    ṗ = v,  φ̇ = J_r⁻¹(φ) ω,  m_q v̇ = R e_z Σ k_F Ωᵢ² + F₀ + m_q g,
    I ω̇ = Σ (yᵢ k_F Ωᵢ², −xᵢ k_F Ωᵢ², −sᵢ k_M Ωᵢ²) + r_a × (Rᵀ F₀) − ω × I ω,
    ċ_k = w_k,  m_k ẇ_k = F_k − F_{k−1} + m_k g,   F_j = T_j e_j (F_K = 0),

N = 12 + 6K. The Jacobian is analytical and sparse (block tridiagonal along the cord, the
body coupled to node 1 only); :meth:`QuadrotorCable.hover` is the trim: level, at rest, cord
hanging straight with each segment stretched by the weight below it.
"""

from __future__ import annotations

import itertools
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from aurora_flow.algorithms.robots.rotations import (
    d_right_jacobian_inv_times,
    exp_so3,
    hat,
    right_jacobian,
    right_jacobian_inv,
)

GRAVITY = 9.81
E_Z = np.array([0.0, 0.0, 1.0])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b for 3-vectors (np.cross costs ~20 µs of argument handling)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@dataclass(frozen=True)
class Airframe:
    """Rigid-body data of the vehicle: composite mass, inertia about the mass centre, rotor
    positions (mass-centre frame) and spin directions."""

    mass: float
    inertia: np.ndarray
    rotors: np.ndarray  # (4, 3)
    spin: np.ndarray  # (4,)
    com_in_base: np.ndarray


def iris_airframe(urdf: str | Path, spin: tuple[float, ...] = (1.0, 1.0, -1.0, -1.0)) -> Airframe:
    """Composite rigid body of example-robot-data's ``iris.urdf``: base link, IMU and the four
    rotor links (their joint origins give the rotor positions), by the parallel-axis theorem.
    ``spin``: rotors 0 and 1 ccw, 2 and 3 cw, as in the upstream motor models."""
    root = ET.parse(urdf).getroot()
    origins = {j.find("child").get("link"): np.array([float(s) for s in j.find("origin").get("xyz").split()])
               for j in root.findall("joint")}
    masses, centres, inertias, rotor_pos = [], [], [], []
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        name = str(link.get("name"))
        at = origins.get(name, np.zeros(3)) + np.array([float(s) for s in inertial.find("origin").get("xyz").split()])
        g = {k: float(inertial.find("inertia").get(k)) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        masses.append(float(inertial.find("mass").get("value")))
        centres.append(at)
        inertias.append(np.array([[g["ixx"], g["ixy"], g["ixz"]], [g["ixy"], g["iyy"], g["iyz"]],
                                  [g["ixz"], g["iyz"], g["izz"]]]))
        if "rotor" in name:
            rotor_pos.append((int(name.rsplit("_", 1)[-1]), origins[name]))
    if len(rotor_pos) != 4:
        raise ValueError(f"{urdf}: expected 4 rotor links, found {len(rotor_pos)}")
    m = np.array(masses)
    com = (m[:, None] * np.array(centres)).sum(axis=0) / m.sum()
    J = np.zeros((3, 3))
    for mi, ci, Ii in zip(m, centres, inertias):
        r = ci - com
        J += Ii + mi * (float(r @ r) * np.eye(3) - np.outer(r, r))
    rotors = np.array([pos for _, pos in sorted(rotor_pos, key=lambda t: t[0])]) - com
    return Airframe(float(m.sum()), J, rotors, np.array(spin, dtype=float), com)


class _BlockPattern:
    """CSR structure of a matrix made of 3×3 blocks at fixed places plus a unit diagonal band
    (ċ = w): the values of each call are scattered by a precomputed permutation, not sorted."""

    def __init__(self, starts: np.ndarray, band_row: int, band_col: int, band: int, n: int) -> None:
        r3, c3 = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
        rows = (starts[:, 0, None] + r3.ravel()[None, :]).ravel()
        cols = (starts[:, 1, None] + c3.ravel()[None, :]).ravel()
        rows = np.concatenate([rows, band_row + np.arange(band)])
        cols = np.concatenate([cols, band_col + np.arange(band)])
        order = np.lexsort((cols, rows))
        key = rows[order] * n + cols[order]
        if np.any(np.diff(key) == 0):
            raise AssertionError("overlapping Jacobian blocks")
        self.order, self.n, self.band = order, n, band
        self.indices = cols[order]
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=n))])

    def assemble(self, blocks: np.ndarray) -> sp.csr_array:
        values = np.concatenate([blocks.reshape(-1), np.ones(self.band)])
        return sp.csr_array((values[self.order], self.indices, self.indptr), shape=(self.n, self.n))


@dataclass(frozen=True, eq=False)
class QuadrotorCable:
    """Physical constants of the model (module docstring) and its f, ∂f/∂x, ∂f/∂u."""

    airframe: Airframe
    k_thrust: float  # k_F [N/(rad/s)²]
    k_drag: float  # k_M [N·m/(rad/s)²]
    omega_max: float  # Ω_max [rad/s]
    nodes: int  # K
    cable_length: float  # L [m]
    cable_mass: float  # kg, lumped on nodes 1..K−1
    payload_mass: float  # kg, node K
    axial_stiffness: float  # EA [N]
    axial_damping: float  # ηA [N·s]
    attachment: np.ndarray  # r_a in the mass-centre frame [m]

    def __post_init__(self) -> None:
        if self.nodes < 1:
            raise ValueError(f"the cord needs at least one node, got {self.nodes}")
        object.__setattr__(self, "_Iinv", np.linalg.inv(self.airframe.inertia))
        K = self.nodes
        masses = np.full(K, self.cable_mass / max(K - 1, 1))
        masses[-1] = self.payload_mass
        if K == 1:
            masses[0] = self.payload_mass + self.cable_mass
        if np.any(masses <= 0):
            raise ValueError("cord node and payload masses must be positive")
        object.__setattr__(self, "node_mass", masses)
        object.__setattr__(self, "_G", self._allocation())
        object.__setattr__(self, "trim", self._hover_input())

    # ---------------------------------------------------------------- sizes and layout
    @property
    def n(self) -> int:
        return 12 + 6 * self.nodes

    m = 4

    @property
    def rest_length(self) -> float:
        return self.cable_length / self.nodes

    @property
    def k_s(self) -> float:
        return self.axial_stiffness / self.rest_length

    @property
    def c_s(self) -> float:
        return self.axial_damping / self.rest_length

    @property
    def total_mass(self) -> float:
        return self.airframe.mass + float(self.node_mass.sum())

    def with_(self, **changes: float) -> QuadrotorCable:
        return replace(self, **changes)

    # ---------------------------------------------------------------- rotors
    def allocation(self) -> np.ndarray:
        """G (4×4): [total thrust; body torque] = G · (normalized squared speeds)."""
        return self._G.copy()  # type: ignore[attr-defined]

    def _allocation(self) -> np.ndarray:
        x, y, s = self.airframe.rotors[:, 0], self.airframe.rotors[:, 1], self.airframe.spin
        w2 = self.omega_max**2
        return w2 * np.vstack([np.full(4, self.k_thrust), self.k_thrust * y, -self.k_thrust * x, -self.k_drag * s])

    def _hover_input(self) -> np.ndarray:
        ubar = np.linalg.solve(self._G,  # type: ignore[attr-defined]
                                np.array([self.total_mass * GRAVITY, 0.0, 0.0, 0.0]))
        if np.any(ubar <= 0) or np.any(ubar >= 1):
            raise ValueError(f"hover needs rotor commands {ubar} outside (0, 1): the vehicle cannot lift "
                             f"{self.total_mass:.3f} kg")
        return ubar

    # ---------------------------------------------------------------- state pieces
    def _unpack(self, x: np.ndarray) -> tuple[np.ndarray, ...]:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n,):
            raise ValueError(f"state must have shape ({self.n},), got {x.shape}")
        K = self.nodes
        return (x[0:3], x[3:6], x[6:9], x[9:12], x[12:12 + 3 * K].reshape(K, 3), x[12 + 3 * K:].reshape(K, 3))

    def _segments(self, p: np.ndarray, R: np.ndarray, v: np.ndarray, w: np.ndarray, c: np.ndarray,
                  cw: np.ndarray) -> tuple[np.ndarray, ...]:
        a = p + R @ self.attachment
        s = _cross(w, self.attachment)
        va = v + R @ s
        X = np.vstack([a, c])
        W = np.vstack([va, cw])
        d = X[1:] - X[:-1]
        dw = W[1:] - W[:-1]
        ell = np.sqrt(np.einsum("ij,ij->i", d, d))
        if np.any(ell <= 0):
            raise FloatingPointError("two cord nodes coincide: the segment direction is undefined")
        e = d / ell[:, None]
        ell_dot = np.einsum("ij,ij->i", e, dw)
        T = self.k_s * (ell - self.rest_length) + self.c_s * ell_dot
        T = np.where((ell > self.rest_length) & (T > 0.0), T, 0.0)  # a cord pulls, never pushes
        return e, ell, dw, T, s

    def _thrust_torque(self, u: np.ndarray) -> tuple[float, np.ndarray]:
        u = np.asarray(u, dtype=float)
        if u.shape != (4,):
            raise ValueError(f"input must have shape (4,), got {u.shape}")
        wrench = self._G @ (self.trim + u)  # type: ignore[attr-defined]
        return float(wrench[0]), wrench[1:]

    # ---------------------------------------------------------------- f
    def rhs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """f(x, u) (N,). Cost O(K)."""
        p, phi, v, w, c, cw = self._unpack(x)
        R = exp_so3(phi)
        e, _, _, T, _ = self._segments(p, R, v, w, c, cw)
        F = T[:, None] * e  # force of segment j on its upper node
        thrust, torque = self._thrust_torque(u)
        g = np.array([0.0, 0.0, -GRAVITY])
        af = self.airframe
        vdot = g + (R @ E_Z * thrust + F[0]) / af.mass
        tau = torque + _cross(self.attachment, R.T @ F[0]) - _cross(w, af.inertia @ w)
        wdot = self._Iinv @ tau  # type: ignore[attr-defined]
        below = np.vstack([F[1:], np.zeros((1, 3))])
        node_acc = (below - F) / self.node_mass[:, None] + g
        return np.concatenate([v, right_jacobian_inv(phi) @ w, vdot, wdot, cw.ravel(), node_acc.ravel()])

    # ---------------------------------------------------------------- ∂f/∂x, ∂f/∂u
    def _pattern(self) -> _BlockPattern:
        pattern = getattr(self, "_cached_pattern", None)
        if pattern is None:
            K = self.nodes
            pos = 12 + 3 * np.arange(K)
            vel = 12 + 3 * K + 3 * np.arange(K)
            body_cols = (0, 3, 6, 9, int(pos[0]), int(vel[0]))  # p, φ, v, ω, c₁, w₁
            starts = [(0, 6), (3, 3), (3, 9)]
            starts += [(6, c) for c in body_cols] + [(9, c) for c in body_cols]
            starts += [(int(vel[0]), c) for c in body_cols[:4]]
            starts += list(zip(vel, pos)) + list(zip(vel, vel))
            starts += list(zip(vel[:-1], pos[1:])) + list(itertools.pairwise(vel))
            starts += list(zip(vel[1:], pos[:-1])) + list(zip(vel[1:], vel[:-1]))
            pattern = _BlockPattern(np.array(starts, dtype=int), 12, 12 + 3 * K, 3 * K, self.n)
            object.__setattr__(self, "_cached_pattern", pattern)
        return pattern

    def __getstate__(self) -> dict[str, object]:
        state = dict(self.__dict__)
        state.pop("_cached_pattern", None)
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)

    def jacobian(self, x: np.ndarray, u: np.ndarray) -> sp.csr_array:
        """∂f/∂x (N×N) CSR, analytical (module docstring), on a sparsity pattern fixed per
        model. Cost O(K)."""
        p, phi, v, w, c, cw = self._unpack(x)
        af = self.airframe
        R, Jr = exp_so3(phi), right_jacobian(phi)
        e, ell, dw, T, s = self._segments(p, R, v, w, c, cw)
        thrust, _ = self._thrust_torque(u)
        eye = np.eye(3)
        ee = e[:, :, None] * e[:, None, :]
        P = eye[None] - ee  # I − e eᵀ per segment
        A = (self.k_s * ee + self.c_s * e[:, :, None] * np.einsum("ki,kij->kj", dw, P)[:, None, :] / ell[:, None, None]
             + T[:, None, None] * P / ell[:, None, None])  # ∂F_j/∂d_j
        B = self.c_s * ee  # ∂F_j/∂Δw_j
        slack = T == 0.0
        A[slack] = 0.0
        B[slack] = 0.0
        ra = self.attachment
        Iinv = self._Iinv  # type: ignore[attr-defined]
        # ∂F₀ with respect to p, φ, v, ω, c₁, w₁ (d₀ = c₁ − a, Δw₀ = w₁ − v_a)
        dF0 = [-A[0], A[0] @ R @ hat(ra) @ Jr + B[0] @ R @ hat(s) @ Jr, -B[0], B[0] @ R @ hat(ra), A[0], B[0]]
        lever = Iinv @ hat(ra) @ R.T
        vdot = [D / af.mass for D in dF0]
        wdot = [lever @ D for D in dF0]
        vdot[1] = vdot[1] - R @ hat(E_Z) @ Jr * (thrust / af.mass)
        wdot[1] = wdot[1] + Iinv @ hat(ra) @ hat(R.T @ (T[0] * e[0])) @ Jr
        wdot[3] = wdot[3] + Iinv @ (hat(af.inertia @ w) - hat(w) @ af.inertia)
        m = self.node_mass[:, None, None]
        A_next = np.concatenate([A[1:], np.zeros((1, 3, 3))])
        B_next = np.concatenate([B[1:], np.zeros((1, 3, 3))])
        blocks = [np.stack([eye, d_right_jacobian_inv_times(phi, w), right_jacobian_inv(phi)]),
                  np.stack(vdot), np.stack(wdot), -np.stack(dF0[:4]) / self.node_mass[0],
                  -(A_next + A) / m, -(B_next + B) / m,
                  A[1:] / m[:-1], B[1:] / m[:-1], A[1:] / m[1:], B[1:] / m[1:]]
        return self._pattern().assemble(np.concatenate(blocks))

    def input_jacobian(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """∂f/∂u (N×4): thrust along body z on v̇, rotor torques on ω̇; independent of u."""
        _, phi, _, _, _, _ = self._unpack(x)
        G = self._G  # type: ignore[attr-defined]
        out = np.zeros((self.n, 4))
        out[6:9] = np.outer(exp_so3(phi) @ E_Z, G[0]) / self.airframe.mass
        out[9:12] = self._Iinv @ G[1:]  # type: ignore[attr-defined]
        return out

    # ---------------------------------------------------------------- trim
    def hover(self) -> np.ndarray:
        """x̄ at u = 0: at the origin, level, at rest, the cord hanging straight below r_a."""
        K = self.nodes
        below = np.cumsum(self.node_mass[::-1])[::-1]  # mass below segment j = Σ_{i ≥ j} m_i
        stretched = self.rest_length + GRAVITY * below / self.k_s
        depth = np.cumsum(stretched)
        c = self.attachment[None, :] - depth[:, None] * E_Z[None, :]
        x = np.zeros(self.n)
        x[12:12 + 3 * K] = c.ravel()
        return x
