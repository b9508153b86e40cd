"""Torque-driven (flexible) arm dynamics on Pinocchio's ABA, with the damping ABA leaves out.

State x = [q; v] (nq = nv: revolute, prismatic and PX∘PY∘RZ joints only), inputs u (m,) the
deviations of the actuated joints' efforts from the trim τ̄ (:func:`trim_torque`). The joint
forces are

    τ(q, v, u) = S (τ̄ + u) − D v − K q,     ẋ = f(x, u) = [v; ABA(q, v, τ)] = [v; M⁻¹(τ − c − g)],

S (nv×m) selecting the actuated DOF, D = diag(d) the viscous joint damping (actuated joints,
bending DOF and a planar base), K = diag(k) the bending stiffness (zero on rigid DOF).
``pinocchio.aba`` ignores the URDF's damping and friction, so D enters here, through τ.
The Jacobians are analytical, from ``computeABADerivatives`` (∂ABA/∂q, ∂ABA/∂v, M⁻¹ at τ):

    ∂f/∂x = [[0, I], [∂ABA/∂q − M⁻¹K, ∂ABA/∂v − M⁻¹D]],   ∂f/∂u = [0; M⁻¹ S].

Statics: f(x̄, u) = 0 ⇔ v̄ = 0 and r(q) = g(q) + K q − S(τ̄ + u) = 0 on every DOF but the
planar base (gravity does no work on x, y, ψ, so their rows vanish and the base stays put).
:meth:`ArmDynamics.static_pose` solves it by Newton on ∂r/∂q = ∂g/∂q + K with least-squares
steps: DOF that gravity cannot load (a vertical axis, the vertical torso lift) keep their
start values, and an input that loads them has no equilibrium (``ValueError``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pinocchio as pin


class NoEquilibriumError(ValueError):
    """The static equations g(q) + K q = S(τ̄ + u) have no solution near the start pose."""


@dataclass(eq=False)
class ArmDynamics:
    """f(x, u), its Jacobians, statics and energy of one arm model (see module docstring).

    Attributes:
        model: Pinocchio model (pickles natively; its ``Data`` is rebuilt after unpickling).
        stiffness: (nv,) k, zero on rigid DOF.
        damping: (nv,) d.
        actuated: (m,) velocity indices driven by u, in input order.
        trim: (m,) τ̄ added to u.
        static_free: velocity indices solved by the statics (all but the planar base).
    """

    model: pin.Model
    stiffness: np.ndarray
    damping: np.ndarray
    actuated: np.ndarray
    trim: np.ndarray
    static_free: np.ndarray
    _data: Any = field(default=None, repr=False)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_data"] = None
        return state

    @property
    def data(self) -> Any:
        if self._data is None:
            self._data = self.model.createData()
        return self._data

    @property
    def nv(self) -> int:
        return int(self.model.nv)

    @property
    def n(self) -> int:
        return 2 * self.nv

    @property
    def m(self) -> int:
        return int(self.actuated.size)

    def _split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n,):
            raise ValueError(f"state must have shape ({self.n},), got {x.shape}")
        return x[:self.nv], x[self.nv:]

    def _u(self, u: np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        if u.shape != (self.m,):
            raise ValueError(f"input must have shape ({self.m},), got {u.shape}")
        return u

    def joint_forces(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        """τ = S(τ̄ + u) − D v − K q (nv,)."""
        tau = -self.damping * v - self.stiffness * q
        tau[self.actuated] += self.trim + u
        return tau

    def rhs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """f(x, u) (2nv,). Cost: one ABA."""
        import pinocchio as pin

        q, v = self._split(x)
        a = pin.aba(self.model, self.data, q, v, self.joint_forces(q, v, self._u(u)))
        return np.concatenate([v, a])

    def jacobian(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """∂f/∂x (2nv × 2nv), dense. Cost: one computeABADerivatives + O(nv²)."""
        import pinocchio as pin

        q, v = self._split(x)
        nv = self.nv
        da_dq, da_dv, Minv = pin.computeABADerivatives(self.model, self.data, q, v, self.joint_forces(q, v, self._u(u)))
        J = np.zeros((2 * nv, 2 * nv))
        J[:nv, nv:] = np.eye(nv)
        J[nv:, :nv] = da_dq - Minv * self.stiffness[None, :]
        J[nv:, nv:] = da_dv - Minv * self.damping[None, :]
        return J

    def input_jacobian(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """∂f/∂u = [0; M⁻¹ S] (2nv × m)."""
        import pinocchio as pin

        q, _ = self._split(x)
        Minv = pin.computeMinverse(self.model, self.data, q)
        B = np.zeros((self.n, self.m))
        B[self.nv:] = Minv[:, self.actuated]
        return B

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        import pinocchio as pin

        return np.array(pin.crba(self.model, self.data, np.asarray(q, dtype=float)))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """g(q) = ∂V/∂q (nv,), the generalized gravity torques."""
        import pinocchio as pin

        return np.array(pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, dtype=float)))

    def static_residual(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """r(q) = g(q) + K q − S(τ̄ + u) (nv,)."""
        r = self.gravity(q) + self.stiffness * q
        r[self.actuated] -= self.trim + self._u(u)
        return r

    def static_pose(self, u: np.ndarray, q_start: np.ndarray, solve: np.ndarray | None = None,
                    tol: float = 1e-11, max_iter: int = 50) -> np.ndarray:
        """q with r(q) = 0 on ``solve`` (default :attr:`static_free`), only those DOF moving,
        by least-squares Newton from ``q_start``. Converged when max |r| ≤ tol·(1 + max |g|);
        ``NoEquilibriumError`` otherwise."""
        import pinocchio as pin

        idx = self.static_free if solve is None else np.asarray(solve, dtype=int)
        q = np.array(q_start, dtype=float)
        u = self._u(u)
        scale = 1.0
        for _ in range(max_iter):
            r = self.static_residual(q, u)[idx]
            scale = 1.0 + float(np.max(np.abs(self.gravity(q))))
            if float(np.max(np.abs(r), initial=0.0)) <= tol * scale:
                return q
            G = pin.computeGeneralizedGravityDerivatives(self.model, self.data, q)[np.ix_(idx, idx)]
            H = G + np.diag(self.stiffness[idx])
            step = np.linalg.lstsq(H, r, rcond=1e-12)[0]
            q[idx] -= step
            if not np.all(np.isfinite(q)):
                break
        raise NoEquilibriumError(
            f"no static equilibrium for u = {np.array2string(u, precision=3)}: residual "
            f"{float(np.max(np.abs(self.static_residual(q, u)[idx]))):.3e} after {max_iter} Newton steps; an input "
            "that loads a DOF gravity cannot (a vertical joint axis, the torso lift) accelerates it forever")

    def energy(self, x: np.ndarray) -> float:
        """E = ½vᵀM(q)v + V_g(q) + ½qᵀKq − (Sτ̄)ᵀq, the storage function for u = 0:
        dE/dt = −vᵀ D v along f(·, 0)."""
        import pinocchio as pin

        q, v = self._split(x)
        kinetic = float(pin.computeKineticEnergy(self.model, self.data, q, v))
        potential = float(pin.computePotentialEnergy(self.model, self.data, q))
        return kinetic + potential + 0.5 * float(q @ (self.stiffness * q)) - float(self.trim @ q[self.actuated])


def scaled_inertias(model: pin.Model, scale: float) -> pin.Model:
    """A copy of ``model`` with every body's mass and rotational inertia times ``scale``
    (mass centres unchanged): M(q) and g(q) scale by ``scale``."""
    import pinocchio as pin

    out = pin.Model(model)
    for i in range(out.njoints):
        Y = out.inertias[i]
        out.inertias[i] = pin.Inertia(scale * Y.mass, np.array(Y.lever), scale * np.array(Y.inertia))
    return out


def trim_torque(dyn: ArmDynamics, q_pose: np.ndarray, rigid_v: np.ndarray, elastic_v: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """(q̄, τ̄): the statically deflected nominal pose and the actuated efforts that hold it.

    With the rigid DOF at ``q_pose`` (split-model coordinates), the bending angles solve
    g_e(q) + K_e q_e = 0 (Newton, :meth:`ArmDynamics.static_pose` on ``elastic_v``), and
    τ̄ = g_a(q̄) on the actuated DOF. Then f([q̄; 0], 0) = 0 on every DOF."""
    zero = np.zeros(dyn.m)
    held = ArmDynamics(dyn.model, dyn.stiffness, dyn.damping, dyn.actuated, zero, dyn.static_free)
    q_bar = held.static_pose(zero, q_pose, solve=elastic_v) if elastic_v.size else np.array(q_pose, dtype=float)
    return q_bar, held.gravity(q_bar)[dyn.actuated]
