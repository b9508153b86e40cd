"""Structure-preserving (Lagrangian) Galerkin reduction of a flexible arm: q = q̄ + T ξ.

The full model is M(q) q̈ + h(q, q̇) = S(τ̄ + u) − D q̇ − K q (:mod:`.arm`, h = Coriolis +
gravity). With a constant T (nv × k) and q̇ = T ξ̇, the reduced Lagrangian L(q̄ + Tξ, Tξ̇)
gives, Ṫ being zero,

    M_r(ξ) ξ̈ = Tᵀ[S(τ̄ + u) − D T ξ̇ − K (q̄ + T ξ) − h(q̄ + Tξ, Tξ̇)],   M_r = Tᵀ M(q̄ + Tξ) T,

a mechanical system again: M_r is symmetric positive definite, the reduced energy
½ξ̇ᵀM_rξ̇ + V(q̄ + Tξ) decays at the rate ξ̇ᵀTᵀDTξ̇ for u = 0, and at the trim its
linearization is exactly the Galerkin projection of the full one (see :func:`kinetic_left_inverse`).

T keeps every rigid coordinate (columns of the identity on ``rigid_v``) and the ``k_e``
lowest *clamped* elastic modes: eigenvectors of (K_ee + ∂g_e/∂q_e, M_ee) at q̄, the bending
DOF vibrating with the rigid DOF held (Craig–Bampton's fixed-interface modes); the other
bending modes are truncated. With k_e = 0 the bending angles stay at their static trim values
and the reduced model is the rigid robot with the trim deflection frozen in: T is a column
selection, M_r and Tᵀh are those of the full model with the bending joints locked at q̄, and
one articulated-body pass (ABA) on that locked model evaluates ξ̈ (3.3 µs against 8.8 µs for
the 21-DOF ABA of the Panda). With k_e > 0, ξ̈ is evaluated on the lifted configuration: one
CRBA and one RNEA pass of the full model, then a k × k solve.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.linalg as sla
from scipy.linalg.lapack import dposv

if TYPE_CHECKING:
    import pinocchio as pin


def clamped_elastic_modes(model: pin.Model, q_bar: np.ndarray, elastic_v: np.ndarray, stiffness: np.ndarray,
                          count: int) -> tuple[np.ndarray, np.ndarray]:
    """(V (n_e × count), frequencies [Hz]): the ``count`` lowest modes of
    (K_ee + ∂g_e/∂q_e) v = ω² M_ee v at q̄, each column scaled to unit 2-norm."""
    import pinocchio as pin

    data = model.createData()
    M = np.array(pin.crba(model, data, q_bar))
    G = np.array(pin.computeGeneralizedGravityDerivatives(model, data, q_bar))
    idx = np.asarray(elastic_v, dtype=int)
    K = np.diag(stiffness[idx]) + G[np.ix_(idx, idx)]
    w2, V = sla.eigh(0.5 * (K + K.T), M[np.ix_(idx, idx)])
    V = V[:, :count] / np.linalg.norm(V[:, :count], axis=0, keepdims=True)
    return V, np.sqrt(np.abs(w2[:count])) / (2.0 * np.pi)


def kinetic_left_inverse(M: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Ψ_v = M T (TᵀMT)⁻¹, so ξ̇ = Ψ_vᵀ q̇ is the kinetic-energy (M-orthogonal) projection and
    Ψ_vᵀ M⁻¹ = (TᵀMT)⁻¹Tᵀ: the reduced acceleration is Ψ_vᵀ of the full one whenever the full
    acceleration lies in range(T), e.g. at rest (the Jacobians then agree exactly at the trim)."""
    return M @ T @ np.linalg.inv(T.T @ M @ T)


def locked_model(model: pin.Model, q_bar: np.ndarray, locked_v: np.ndarray) -> pin.Model:
    """``model`` with the single-DOF joints at velocity indices ``locked_v`` fixed at q̄
    (``pinocchio.buildReducedModel``; joint frames are added first because it works on frames)."""
    import pinocchio as pin

    full = pin.Model(model)
    for j in range(1, full.njoints):
        full.addJointFrame(j, -1)
    locked = {int(v) for v in locked_v}
    joints = [j for j in range(1, full.njoints) if int(full.idx_vs[j]) in locked]
    return pin.buildReducedModel(full, joints, np.asarray(q_bar, dtype=float))


@dataclass(frozen=True, eq=False)
class RigidBody:
    """The rigid robot of a Lagrangian ROM, as a model-based controller reads it.

    M(q) q̈ + h(q, q̇) + D q̇ = τ on ``model`` (bending locked at the trim deflection), with
    τ[actuated[j]] = τ̄_j + u_j; the measured output y holds q at ``position_outputs`` and q̇ at
    ``velocity_outputs`` (one entry per rigid coordinate, in the model's order).
    """

    model: pin.Model
    q_bar: np.ndarray  # (n,) the trim configuration of the rigid coordinates
    actuated: np.ndarray  # (m,) coordinate driven by input j
    trim: np.ndarray  # (m,) τ̄
    damping: np.ndarray  # (n,) viscous joint damping D
    position_outputs: np.ndarray  # (n,)
    velocity_outputs: np.ndarray  # (n,)

    @property
    def n(self) -> int:
        return int(self.q_bar.size)


@dataclass(eq=False)
class LagrangianGalerkin:
    """ξ̈ = a_r(ξ, ξ̇, u) of q = q̄ + Tξ (module docstring); pickles (Pinocchio data rebuilt).

    Attributes:
        model: the full Pinocchio model (lifted evaluation).
        T: (nv, k) shape matrix.
        q_bar: (nv,) trim configuration.
        actuated: (m,) velocity indices driven by u.
        trim: (m,) τ̄.
        stiffness, damping: (nv,) K and D diagonals.
        locked: the model with the elastic joints locked at q̄ when T is the column selection of
            ``rigid_v`` (then ξ̈ is one ABA on it), else None.
        rigid_v: (n_rigid,) velocity indices of the rigid coordinates, the first columns of T.
    """

    model: pin.Model
    T: np.ndarray
    q_bar: np.ndarray
    actuated: np.ndarray
    trim: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    locked: pin.Model | None = None
    rigid_v: np.ndarray | None = None
    _data: Any = field(default=None, repr=False)
    _locked_data: Any = field(default=None, repr=False)
    _symbolic_aba: Any = field(default=None, repr=False)

    def __post_init__(self) -> None:
        T = self.T
        S_r = T[self.actuated].T  # Tᵀ S (k × m)
        # Tᵀ[S(τ̄ + u) − D T ξ̇ − K(q̄ + Tξ)] = c + G [u; ξ̇; ξ]
        self._c = S_r @ self.trim - T.T @ (self.stiffness * self.q_bar)
        self._G = np.hstack([S_r, -T.T @ (self.damping[:, None] * T), -T.T @ (self.stiffness[:, None] * T)])
        # the damping split of parameter_regression: actuated joints (scaled by s_d) and the rest
        self._D_a = np.where(np.isin(np.arange(self.damping.size), self.actuated), self.damping, 0.0)
        if self.locked is not None:
            self._q_lock = self.q_bar[self.rigid_v]

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_data"] = state["_locked_data"] = state["_symbolic_aba"] = None
        return state

    def rigid_model(self) -> pin.Model:
        """The rigid robot this ROM keeps: the full model with every joint outside ``rigid_v``
        locked at q̄ (the trim deflection frozen in), its coordinates ξ[:n_rigid] + q̄[rigid_v]
        in the full model's joint order. With k_e = 0 it is the model ξ̈ is evaluated on."""
        if self.rigid_v is None:
            raise ValueError("this Galerkin model does not record its rigid coordinates (rigid_v)")
        if self.locked is not None:
            return self.locked
        others = np.setdiff1d(np.arange(int(self.model.nv)), self.rigid_v)
        return locked_model(self.model, self.q_bar, others) if others.size else self.model

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)

    @property
    def k(self) -> int:
        return int(self.T.shape[1])

    def reduced_forces(self, xi: np.ndarray, dxi: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Tᵀ[S(τ̄ + u) − D T ξ̇ − K(q̄ + Tξ)] (k,), without h."""
        return self._c + self._G @ np.concatenate([u, dxi, xi])

    def acceleration(self, xi: np.ndarray, dxi: np.ndarray, u: np.ndarray) -> np.ndarray:
        """ξ̈ (k,): one ABA on the locked model, or CRBA + RNEA on the lifted configuration."""
        import pinocchio as pin

        F = self.reduced_forces(xi, dxi, u)
        if self.locked is not None:
            if self._locked_data is None:
                self._locked_data = self.locked.createData()
            return np.asarray(pin.aba(self.locked, self._locked_data, self._q_lock + xi, dxi, F))
        if self._data is None:
            self._data = self.model.createData()
        q = self.q_bar + self.T @ xi
        v = self.T @ dxi
        M = pin.crba(self.model, self._data, q)
        h = pin.nonLinearEffects(self.model, self._data, q, v)
        TtM = self.T.T @ M
        _, a, info = dposv(TtM @ self.T, F - self.T.T @ h)  # Cholesky: M_r is symmetric positive definite
        if info != 0:
            raise np.linalg.LinAlgError(f"reduced mass matrix not positive definite (LAPACK dposv info {info})")
        return a

    def rhs(self, z: Any, u: Any) -> Any:
        """d/dt [ξ; ξ̇] (2k,); on CasADi symbols (2k, 1), (m, 1) a CasADi expression
        (:meth:`symbolic_rhs`)."""
        from aurora_flow.algorithms.robots.symbolic import is_symbolic

        if is_symbolic(z):
            return self.symbolic_rhs(z, u)
        k = self.k
        return np.concatenate([z[k:], self.acceleration(z[:k], z[k:], u)])

    def symbolic_rhs(self, z: Any, u: Any) -> Any:
        """d/dt [ξ; ξ̇] as a CasADi expression: the reduced forces (affine in [u; ξ̇; ξ]) and one
        symbolic ABA on the locked model (:func:`~aurora_flow.algorithms.robots.symbolic.casadi_aba`),
        for an NMPC that needs the expression graph. Only with k_e = 0 (the locked model);
        ValueError otherwise."""
        import casadi as ca

        from aurora_flow.algorithms.robots.symbolic import casadi_aba

        if self.locked is None:
            raise ValueError("a symbolic right-hand side needs the locked rigid model (elastic_modes = 0)")
        if self._symbolic_aba is None:
            self._symbolic_aba = casadi_aba(self.locked)
        k = self.k
        xi, dxi = z[:k], z[k:]
        F = ca.DM(self._c) + ca.DM(self._G) @ ca.vertcat(u, dxi, xi)
        return ca.vertcat(dxi, self._symbolic_aba(ca.DM(self._q_lock) + xi, dxi, F))

    def parameter_regression(self, z0: np.ndarray, u: np.ndarray, z1: np.ndarray, dt: float
                             ) -> tuple[np.ndarray, np.ndarray]:
        """(Φ (k × 2), y (k,)) with Φ [s_m; s_d] = y for a sample z0 → z1 over dt under u.

        The reduced equation is linear in a mass scale s_m (every inertia: M and h scale by it)
        and a damping scale s_d (the actuated joints' viscous damping D_a):

            s_m Tᵀ[M(q) T ξ̈ + h(q, Tξ̇)] + s_d Tᵀ D_a T ξ̇ = Tᵀ[S(τ̄ + u) − D_o T ξ̇ − K q],

        D_o the other damping, evaluated at the midpoint z = (z0 + z1)/2 with ξ̈ = (ξ̇1 − ξ̇0)/dt
        (second order in dt). Scales are relative to this model (s = 1: the model as it is).
        Cost: one CRBA and one RNEA of the full model."""
        import pinocchio as pin

        k = self.k
        z0, z1 = np.asarray(z0, dtype=float), np.asarray(z1, dtype=float)
        z = 0.5 * (z0 + z1)
        if self._data is None:
            self._data = self.model.createData()
        q, v, a = self.q_bar + self.T @ z[:k], self.T @ z[k:], self.T @ ((z1[k:] - z0[k:]) / dt)
        M = pin.crba(self.model, self._data, q)  # the Python binding returns it symmetric
        inertial = self.T.T @ (M @ a + pin.nonLinearEffects(self.model, self._data, q, v))
        damping = self.T.T @ (self._D_a * v)
        # Tᵀ[S(τ̄ + u) − D_o T ξ̇ − K q] = reduced_forces (which subtracts all of D) + Tᵀ D_a T ξ̇
        y = self.reduced_forces(z[:k], z[k:], np.asarray(u, dtype=float)) + damping
        Phi = np.column_stack([inertial, damping])
        return Phi, y

    def scaled(self, mass: float, damping: float) -> LagrangianGalerkin:
        """This model with every inertia × ``mass`` and the actuated joints' damping × ``damping``
        (the parameters of :meth:`parameter_regression`); T, q̄, τ̄ and K unchanged."""
        from aurora_flow.algorithms.robots.arm import scaled_inertias

        d = self.damping.copy()
        d[self.actuated] *= damping
        model = scaled_inertias(self.model, mass)
        locked = None if self.locked is None else model if self.locked is self.model else \
            scaled_inertias(self.locked, mass)
        return LagrangianGalerkin(model, self.T, self.q_bar, self.actuated, self.trim, self.stiffness, d, locked,
                                  self.rigid_v)

    def jacobian(self, z: np.ndarray, u: np.ndarray, rel: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
        """(∂ż/∂z (2k × 2k), ∂ż/∂u (2k × m)) by central differences of :meth:`rhs` (error
        O(h²), h = rel·max(1, ‖z‖)); the kinematic block [0, I] is exact."""
        z, u = np.asarray(z, dtype=float), np.asarray(u, dtype=float)
        h = rel * max(1.0, float(np.linalg.norm(z)))
        k = self.k
        Jz = np.zeros((2 * k, 2 * k))
        Jz[:k, k:] = np.eye(k)
        for j in range(2 * k):
            e = np.zeros(2 * k)
            e[j] = h
            Jz[k:, j] = (self.acceleration((z + e)[:k], (z + e)[k:], u)
                         - self.acceleration((z - e)[:k], (z - e)[k:], u)) / (2 * h)
        Ju = np.zeros((2 * k, u.size))
        for j in range(u.size):
            e = np.zeros(u.size)
            e[j] = h
            Ju[k:, j] = (self.acceleration(z[:k], z[k:], u + e) - self.acceleration(z[:k], z[k:], u - e)) / (2 * h)
        return Jz, Ju


def build_galerkin(model: pin.Model, q_bar: np.ndarray, rigid_v: np.ndarray, elastic_v: np.ndarray,
                   actuated: np.ndarray, trim: np.ndarray, stiffness: np.ndarray, damping: np.ndarray,
                   elastic_modes: int) -> tuple[LagrangianGalerkin, np.ndarray]:
    """The reduced model keeping ``rigid_v`` and the ``elastic_modes`` lowest clamped modes,
    and the clamped frequencies [Hz] kept. Cost: one eigenproblem of size n_e (and
    ``buildReducedModel`` for ``elastic_modes = 0``)."""
    rigid_v, elastic_v = np.asarray(rigid_v, dtype=int), np.asarray(elastic_v, dtype=int)
    if np.any(np.diff(rigid_v) <= 0):
        raise ValueError("rigid_v must be increasing (the locked model keeps the full model's joint order)")
    nv = int(model.nv)
    count = min(int(elastic_modes), elastic_v.size)
    T = np.zeros((nv, rigid_v.size + count))
    T[rigid_v, np.arange(rigid_v.size)] = 1.0
    hz = np.zeros(0)
    if count:
        V, hz = clamped_elastic_modes(model, q_bar, elastic_v, stiffness, count)
        T[np.ix_(elastic_v, np.arange(rigid_v.size, rigid_v.size + count))] = V
    locked = locked_model(model, q_bar, elastic_v) if count == 0 and elastic_v.size else None
    if count == 0 and not elastic_v.size:
        locked = model
    galerkin = LagrangianGalerkin(model, T, np.asarray(q_bar, dtype=float), np.asarray(actuated, dtype=int),
                                  np.asarray(trim, dtype=float), np.asarray(stiffness, dtype=float),
                                  np.asarray(damping, dtype=float), locked, rigid_v)
    return galerkin, hz
