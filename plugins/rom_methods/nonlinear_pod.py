"""``nonlinear_pod``: POD-Galerkin of the full nonlinear right-hand side, optionally with DEIM.

Rule: with the trim x̄ (``equilibrium(0)``; 0 for a linear model) and a POD basis Φ (N × r) of
the training deviations X − x̄, the ROM is

    ṙ = Φᵀ f(x̄ + Φ r, u),   x ≈ x̄ + Φ r,   r = Φᵀ(x − x̄),

for *any* f the model offers (its ``rhs``; A x + B u for a linear model): no semilinear
structure is assumed, so it applies to a Pinocchio arm whose ABA couples every DOF. Bases
(``structure``):

- ``first_order``: Φ from the SVD of the deviation snapshots [Q; V] as they are;
- ``second_order`` (for x = [q; v] with q̇ = v): one configuration basis V_q (n_q × k) for both
  halves, Φ = diag(V_q, V_q), from the SVD of [Q − q̄, V / ‖V‖·‖Q − q̄‖] (positions and
  rates balanced), so the ROM keeps the kinematics exactly: d/dt r_q = r_v.

``test_basis`` (second_order): ``galerkin`` projects the accelerations with Ψ = Φ; ``kinetic``
with Ψ_v = M̄ V_q (V_qᵀ M̄ V_q)⁻¹, M̄ the mass matrix at the trim (a model exposing
``dynamics.mass_matrix``), a Petrov–Galerkin ROM f_r = Ψᵀ f(x̄ + Φr, u). The Euclidean projection
of a = M⁻¹(τ − h) makes V_qᵀ M⁻¹ K̃ V_q unsymmetric, which can create unstable spurious
modes; the kinetic test basis gives (V_qᵀM̄V_q)⁻¹V_qᵀ(τ − h) near the trim, the reduced
mechanical system of :mod:`aurora_flow_plugins.rom_methods.second_order_galerkin` with a POD
shape matrix, except that M(q) is not re-projected away from the trim.

``hyperreduction: deim`` replaces Φᵀf by Φᵀ U (PᵀU)⁻¹ Pᵀ f (Chaturantabut & Sorensen 2010;
:mod:`aurora_flow.algorithms.deim`), U the POD basis of the rhs snapshots f(X, U) (of the
acceleration half with ``second_order``, the kinematic half being exact). DEIM pays off when
the sampled entries Pᵀf cost less than f, i.e. when f is local. Here f is evaluated in full
and sampled: an articulated-body pass yields every joint acceleration at once and no single
one is cheaper, so this measures what the interpolation does to accuracy, not a speed-up.

Snapshots: the training run, plus ``training_runs`` runs of the model under sign-flipped copies
of the training input (:mod:`aurora_flow.algorithms.training_runs`): one run excites only its
own combination of the channels, and a basis from it misses directions another realization
excites (the validation runs are never used).

Stepping: RK4 with the fewest substeps keeping h·ρ(Φᵀ(∂f/∂x)Φ at the trim) ≤ 2.5.
Linearization: A_r = Φᵀ (∂f/∂x)(x̄ + Φr) Φ (with DEIM, Φᵀ U (PᵀU)⁻¹ Pᵀ (∂f/∂x) Φ), exact from the
model's Jacobian; A_d, B_d by central differences of the step.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field

from aurora_flow.algorithms.deim import deim
from aurora_flow.algorithms.integrators import rk4, rk4_substeps, step_jacobians
from aurora_flow.algorithms.projection import affine_lift, affine_project
from aurora_flow.algorithms.pod import pod
from aurora_flow.contracts import (
    Dataset,
    LinearROM,
    LinearSystem,
    NonlinearSystem,
    PluginParams,
    ROMMethodPlugin,
    System,
)
from aurora_flow.hookspecs import hookimpl


class NonlinearPODParams(PluginParams):
    energy: float = Field(default=0.999999, gt=0.0, le=1.0, description="POD energy of the deviation snapshots")
    order: int | None = Field(default=None, ge=1, description="fixed POD order (overrides energy; k per half for second_order)")
    max_order: int = Field(default=60, ge=1, description="cap on the POD order")
    training_runs: int = Field(default=0, ge=0, le=64, description=(
        "extra training runs of the model under sign-flipped copies of the training input"))
    training_seed: int = Field(default=0, description="seed of the sign flips")
    structure: Literal["first_order", "second_order"] = Field(default="first_order", description=(
        "first_order: POD of [q; v] as is; second_order: one configuration basis for q and v (x = [q; v], q̇ = v)"))
    test_basis: Literal["galerkin", "kinetic"] = Field(default="galerkin", description=(
        "second_order: Ψ = Φ, or the kinetic-energy test basis M̄V(VᵀM̄V)⁻¹ on the accelerations"))
    hyperreduction: Literal["none", "deim"] = Field(default="none", description="DEIM of the rhs (see docstring)")
    deim_order: int | None = Field(default=None, ge=1, description="DEIM points (default: from deim_energy)")
    deim_energy: float = Field(default=0.999999, gt=0.0, le=1.0, description="DEIM energy when deim_order is unset")


def _dense(M: Any) -> np.ndarray:
    import scipy.sparse as sp

    return M.toarray() if sp.issparse(M) else np.asarray(M, dtype=float)


class _FullOrder:
    """f, ∂f/∂x, ∂f/∂u and x̄ of a model, linear or not (picklable)."""

    def __init__(self, system: System) -> None:
        self.system = system
        self.linear = isinstance(system, LinearSystem)
        if self.linear and system.E is not None:
            raise TypeError("nonlinear_pod reduces ẋ = f(x, u); a descriptor model E ẋ = … is not supported")
        if not (self.linear or isinstance(system, NonlinearSystem)):
            raise TypeError(f"{type(system).__name__} is neither a LinearSystem nor a NonlinearSystem")

    def trim(self) -> np.ndarray:
        s = self.system
        return np.zeros(s.n) if self.linear else np.asarray(s.equilibrium(np.zeros(s.m)), dtype=float)

    def rhs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        s = self.system
        if self.linear:
            return np.asarray(s.A @ x).ravel() + np.asarray(s.B @ u).ravel()
        return np.asarray(s.rhs(x, u), dtype=float)

    def jacobian(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return _dense(self.system.A if self.linear else self.system.jacobian(x, u))

    def input_jacobian(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return _dense(self.system.B if self.linear else self.system.input_jacobian(x, u))


@dataclass(frozen=True, eq=False)
class NonlinearPODROM:
    """ṙ = W f_S(x̄ + Φr, u) (module docstring): W = Φᵀ on all rows S, or Φᵀ U (PᵀU)⁻¹ on the
    DEIM points; with ``kinematic`` (second_order) the first half of ṙ is r_v, exactly."""

    method: str
    full: _FullOrder
    basis: np.ndarray
    left_basis: np.ndarray
    x_bar: np.ndarray
    W: np.ndarray
    rows: np.ndarray
    kinematic: bool
    C: np.ndarray
    sample_time: float
    substeps: int
    info: Mapping[str, Any] = field(default_factory=dict)

    @property
    def order(self) -> int:
        return int(self.basis.shape[1])

    def rhs(self, r: np.ndarray, u: np.ndarray) -> np.ndarray:
        f = self.full.rhs(self.x_bar + self.basis @ r, u)[self.rows]
        if self.kinematic:
            k = self.order // 2
            return np.concatenate([r[k:], self.W @ f])
        return self.W @ f

    def step(self, r: np.ndarray, u: np.ndarray) -> np.ndarray:
        return rk4(self.rhs, np.asarray(r, dtype=float), np.asarray(u, dtype=float), self.sample_time, self.substeps)

    def output(self, r: np.ndarray) -> np.ndarray:
        return self.C @ self.lift(r)

    def project(self, x: np.ndarray) -> np.ndarray:
        return affine_project(self.left_basis, self.x_bar, x)

    def lift(self, r: np.ndarray) -> np.ndarray:
        return affine_lift(self.basis, self.x_bar, r)

    def jacobians(self, r: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(∂ṙ/∂r, ∂ṙ/∂u) from the model's Jacobians at the lifted state."""
        x = self.lift(r)
        J, Bu = self.full.jacobian(x, u)[self.rows], self.full.input_jacobian(x, u)[self.rows]
        Ar, Br = self.W @ J @ self.basis, self.W @ Bu
        if self.kinematic:
            k = self.order // 2
            top = np.zeros((k, 2 * k))
            top[:, k:] = np.eye(k)
            Ar, Br = np.vstack([top, Ar]), np.vstack([np.zeros((k, u.size)), Br])
        return Ar, Br

    def linearize(self, r0: np.ndarray, u0: np.ndarray) -> LinearROM:
        r0, u0 = np.asarray(r0, dtype=float), np.asarray(u0, dtype=float)
        Ar, Br = self.jacobians(r0, u0)
        Ad, Bd = step_jacobians(self.step, r0, u0)
        Cr = self.C @ self.basis
        return LinearROM(method=f"{self.method} (linearized)", basis=self.basis, left_basis=self.left_basis,
                         Ar=Ar, Br=Br, Cr=Cr, Dr=np.zeros((Cr.shape[0], u0.size)), Ad=Ad, Bd=Bd,
                         sample_time=self.sample_time, info={"operating_point": {"r": r0.tolist(), "u": u0.tolist()}})


def system_step(system: System, sample_time: float) -> Any:
    """x_{k+1} = step(x_k, u_k) of the model at ``sample_time``: its own stepper (nonlinear) or
    the exact ZOH / implicit scheme of :mod:`aurora_flow.algorithms.simulation` (linear)."""
    if isinstance(system, LinearSystem):
        from aurora_flow.algorithms.simulation import make_stepper

        stepper = make_stepper(system.A, system.B, sample_time, E=system.E)
    else:
        stepper = system.stepper(sample_time)
    stepper.reset()
    return stepper.step


def extra_training_runs(system: System, data: Dataset, sample_time: float, count: int, seed: int,
                        permute: bool = False) -> list[tuple[np.ndarray, np.ndarray]]:
    """(U, X) of ``count`` runs of ``system`` from the training run's x₀ under sign-flipped (and,
    with ``permute``, channel-permuted) copies of the training input — of its reference R, in
    the same loop, for a stabilized experiment; [] for ``count = 0``."""
    if count == 0:
        return []
    from aurora_flow.algorithms.training_runs import flipped_inputs, simulate_runs

    U = data.train.U if data.feedback is None else data.train.R
    if data.train.X.shape[1] != U.shape[0] + 1:
        raise ValueError(f"training runs replay the training input, but the training states were subsampled to "
                         f"{data.train.X.shape[1]} of {U.shape[0] + 1} samples; raise data.max_snapshots")
    inputs = flipped_inputs(U, count, seed, permute)
    return simulate_runs(system_step(system, sample_time), data.train.X[:, 0], inputs, data.feedback)


class NonlinearPOD(ROMMethodPlugin):
    name: ClassVar[str] = "nonlinear_pod"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = NonlinearPODParams
    description: ClassVar[str] = "POD-Galerkin of the full nonlinear rhs f_r = Φᵀ f(x̄ + Φr, u), optional DEIM"
    preferred_excitation: ClassVar[str] = "smooth_multisine"
    requires: ClassVar[str] = "rhs"

    def reduce(self, system: System, data: Dataset, params: PluginParams, sample_time: float) -> NonlinearPODROM:
        assert isinstance(params, NonlinearPODParams)
        full = _FullOrder(system)
        x_bar = full.trim()
        X = data.train.X
        runs = extra_training_runs(system, data, sample_time, params.training_runs, params.training_seed)
        D = np.hstack([X, *(Xi for _, Xi in runs)]) - x_bar[:, None]
        n = system.n
        kinematic = params.structure == "second_order"
        if kinematic:
            if n % 2:
                raise ValueError(f"second_order needs x = [q; v] (even N), got N = {n}")
            nq = n // 2
            Q, V = D[:nq], D[nq:]
            scale = float(np.linalg.norm(Q)) / max(float(np.linalg.norm(V)), np.finfo(float).tiny)
            res = pod(np.hstack([Q, scale * V]), energy=params.energy, order=params.order, method="svd",
                      max_rank=min(params.max_order, nq))
            Vq = res.basis
            k = Vq.shape[1]
            Phi = np.zeros((n, 2 * k))
            Phi[:nq, :k], Phi[nq:, k:] = Vq, Vq
        else:
            res = pod(D, energy=params.energy, order=params.order, method="svd", max_rank=min(params.max_order, *D.shape))
            Phi = res.basis
        rows = np.arange(n // 2, n) if kinematic else np.arange(n)
        Psi = Phi.copy()
        if kinematic and params.test_basis == "kinetic":
            mass_matrix = getattr(getattr(system, "dynamics", None), "mass_matrix", None)
            if mass_matrix is None:
                raise TypeError("test_basis: kinetic needs a model exposing dynamics.mass_matrix(q)")
            M_bar = np.asarray(mass_matrix(x_bar[:nq]), dtype=float)
            Psi[nq:, k:] = M_bar @ Vq @ np.linalg.inv(Vq.T @ M_bar @ Vq)
        elif params.test_basis == "kinetic":
            raise ValueError("test_basis: kinetic needs structure: second_order")
        Phi_rows = Psi[rows][:, Phi.shape[1] // 2:] if kinematic else Phi
        info: dict[str, Any] = {"energy": res.energy_captured, "structure": params.structure,
                                "singular_values": res.singular_values[:50], "hyperreduction": params.hyperreduction,
                                "test_basis": params.test_basis, "training_runs": len(runs) + 1}
        if params.hyperreduction == "deim":
            if X.shape[1] != data.train.U.shape[0] + 1:
                raise ValueError("deim needs the rhs at the training states and inputs, but the snapshots were "
                                 f"subsampled ({X.shape[1]} of {data.train.U.shape[0] + 1}); raise data.max_snapshots")
            F = np.column_stack([full.rhs(x, u)[rows] for Ui, Xi in [(data.train.U, X), *runs]
                                 for x, u in zip(Xi.T, np.vstack([Ui, Ui[-1:]]))])
            interp = deim(F, order=params.deim_order, energy=None if params.deim_order else params.deim_energy)
            W = interp.projected(Phi_rows)
            sel = rows[interp.indices]
            info.update({"deim_points": int(interp.order), "deim_energy": interp.energy_captured,
                         "deim_rows": sel.tolist()})
        else:
            W, sel = Phi_rows.T, rows
        rom = NonlinearPODROM(self.name, full, Phi, Psi, x_bar, W, sel, kinematic, _dense(system.C), sample_time, 1,
                              info)
        Ar, _ = rom.jacobians(np.zeros(rom.order), np.zeros(system.m))
        rho = float(np.max(np.abs(np.linalg.eigvals(Ar))))
        substeps = rk4_substeps(rho, sample_time)
        info.update({"rk4_substeps": substeps, "jacobian_spectral_radius": rho})
        return NonlinearPODROM(self.name, full, Phi, Psi, x_bar, W, sel, kinematic, _dense(system.C), sample_time,
                               substeps, info)


@hookimpl
def aurora_rom_methods() -> list[ROMMethodPlugin]:
    return [NonlinearPOD()]
