"""``pod_deim``: POD-Galerkin with the discrete empirical interpolation method (DEIM).

For a semilinear model f(x, u) = A x + B u + N g(x), g componentwise (the
:class:`~aurora_flow.contracts.Semilinear` capability), with the POD basis Φ (N×r) of the
state snapshots and the DEIM basis U (N×m) and points P of the snapshots g(X)
(Chaturantabut & Sorensen 2010, :mod:`aurora_flow.algorithms.deim`), the ROM is

    ṙ = A_r r + B_r u + M g(Φ_P r),   A_r = ΦᵀAΦ, B_r = ΦᵀB, M = ΦᵀN U (PᵀU)⁻¹, Φ_P = PᵀΦ (m×r),

so one evaluation costs O(r² + r·m) and never touches N: g is evaluated at the m sampled
entries only, which is all a componentwise g needs. It is stepped at the sample time h by

- ``integrator: rk4`` (default): RK4 with the fewest substeps that keep h·ρ(A_r)/s ≤ 2.5
  (inside RK4's real stability interval 2.78);
- ``integrator: exponential``: exponential Euler (Cox & Matthews 2002), exact on the linear
  part and first order in the nonlinear one,
  r_{k+1} = e^{hA_r} r_k + hφ₁(hA_r)(B_r u_k + M g(Φ_P r_k)), φ₁(z) = (e^z − 1)/z,
  with e^{hA_r} and hφ₁(hA_r) from one block exponential. One evaluation of g per step instead
  of 4 per RK4 substep: the cheap step a real-time loop wants, at an accuracy the validation
  NRMSE reports.

Either is the same code on arrays and on CasADi symbols, so a nonlinear MPC optimizes the model
that is validated. Its linearization (for the loop checks and the terminal cost) is the exact
Jacobian of that step, by central differences in r and u.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field

from aurora_flow.algorithms.deim import deim
from aurora_flow.algorithms.integrators import exponential_euler, rk4, rk4_substeps, step_jacobians
from aurora_flow.algorithms.pod import pod
from aurora_flow.algorithms.projection import petrov_galerkin
from aurora_flow.contracts import Dataset, LinearROM, PluginParams, ROMMethodPlugin, Semilinear, System
from aurora_flow.hookspecs import hookimpl



class PODDEIMParams(PluginParams):
    order: int | None = Field(default=None, ge=1, description="POD order r (default: from energy)")
    energy: float = Field(default=0.99999, gt=0.0, le=1.0, description="POD energy fraction when order is unset")
    deim_order: int | None = Field(default=None, ge=1, description="DEIM points m (default: from deim_energy)")
    deim_energy: float = Field(default=0.99999, gt=0.0, le=1.0, description="DEIM energy fraction when unset")
    max_order: int = Field(default=60, ge=1, description="cap on r and m")
    hyperreduction: bool = Field(default=True, description=(
        "DEIM; false: plain POD-Galerkin, which evaluates the full nonlinear term (cost O(N r), the reference)"))
    integrator: Literal["rk4", "exponential"] = Field(default="rk4", description=(
        "rk4 (substepped for stability) or exponential Euler (one g evaluation per step)"))


@dataclass(frozen=True, eq=False)
class PODDEIMROM:
    """A POD-DEIM ROM (see module docstring); implements :class:`~aurora_flow.contracts.ReducedModel`."""

    method: str
    basis: np.ndarray
    left_basis: np.ndarray
    Ar: np.ndarray
    Br: np.ndarray
    M: np.ndarray
    Phi_P: np.ndarray
    Cr: np.ndarray
    g: Callable[[Any], Any]
    sample_time: float
    substeps: int
    indices: np.ndarray
    info: Mapping[str, Any] = field(default_factory=dict)
    propagators: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # e^{hA_r}, hφ₁B_r, hφ₁M (exponential)

    @property
    def order(self) -> int:
        return int(self.Ar.shape[0])

    def rhs(self, r: Any, u: Any) -> Any:
        """ṙ = A_r r + B_r u + M g(Φ_P r)."""
        return self.Ar @ r + self.Br @ u + self.M @ self.g(self.Phi_P @ r)

    def step(self, r: Any, u: Any) -> Any:
        """r_{k+1} over the sample time (module docstring); arrays (r,), (m,) or CasADi symbols
        (r, 1), (m, 1)."""
        if self.propagators is not None:
            E, FB, FM = self.propagators
            return E @ r + FB @ u + FM @ self.g(self.Phi_P @ r)
        return rk4(self.rhs, r, u, self.sample_time, self.substeps)

    def output(self, r: np.ndarray) -> np.ndarray:
        return self.Cr @ r

    def project(self, x: np.ndarray) -> np.ndarray:
        return self.left_basis.T @ x

    def lift(self, r: np.ndarray) -> np.ndarray:
        return self.basis @ r

    def jacobian(self, r: np.ndarray) -> np.ndarray:
        """∂ṙ/∂r = A_r + M diag(g′(Φ_P r)) Φ_P (g′ by a central difference: g is componentwise)."""
        z = self.Phi_P @ r
        h = 1e-6 * max(1.0, float(np.max(np.abs(z))) if z.size else 1.0)
        dg = (self.g(z + h) - self.g(z - h)) / (2.0 * h)
        return self.Ar + self.M @ (dg[:, None] * self.Phi_P)

    def linearize(self, r0: np.ndarray, u0: np.ndarray) -> LinearROM:
        """A_d, B_d: the Jacobians of :meth:`step` at (r0, u0) (central differences); A_r the
        continuous Jacobian, B_r the input matrix; the same bases."""
        r0, u0 = np.asarray(r0, dtype=float), np.asarray(u0, dtype=float)
        Ad, Bd = step_jacobians(self.step, r0, u0)
        return LinearROM(method=f"{self.method} (linearized)", basis=self.basis, left_basis=self.left_basis,
                         Ar=self.jacobian(r0), Br=self.Br, Cr=self.Cr, Dr=np.zeros((self.Cr.shape[0], self.Br.shape[1])),
                         Ad=Ad, Bd=Bd, sample_time=self.sample_time,
                         info={"operating_point": {"r": r0.tolist(), "u": u0.tolist()}})


class PODDEIM(ROMMethodPlugin):
    name: ClassVar[str] = "pod_deim"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = PODDEIMParams
    description: ClassVar[str] = "POD-Galerkin + DEIM for semilinear nonlinear models (cost independent of N)"
    preferred_excitation: ClassVar[str] = "multisine"
    requires: ClassVar[str] = "semilinear"

    def reduce(self, system: System, data: Dataset, params: PluginParams, sample_time: float) -> PODDEIMROM:
        assert isinstance(params, PODDEIMParams)
        if not isinstance(system, Semilinear):
            raise TypeError(f"pod_deim needs a semilinear model f = A x + B u + N g(x) (system "
                            f"{system.metadata.name!r} does not offer the Semilinear capability)")
        X = data.train.X
        states = pod(X, energy=params.energy, order=params.order, method="svd", max_rank=min(params.max_order, *X.shape))
        Phi = states.basis
        g = system.nonlinearity()
        A, B, N = system.linear_operator(), system.input_operator(), system.nonlinear_operator()
        Ar, Br, _, _ = petrov_galerkin(A, B, system.C, Phi)
        if params.hyperreduction:
            interp = deim(g(X), order=params.deim_order, energy=params.deim_energy)
            if interp.order > params.max_order:
                interp = deim(g(X), order=params.max_order)
            M, indices, deim_energy = interp.projected(np.asarray(N.T @ Phi)), interp.indices, interp.energy_captured
        else:
            M, indices, deim_energy = np.asarray(N.T @ Phi).T, np.arange(system.n), 1.0
        Phi_P = Phi[indices]
        rho = float(np.max(np.abs(np.linalg.eigvals(Ar)))) if Ar.size else 0.0
        substeps = rk4_substeps(rho, sample_time) if params.integrator == "rk4" else 1
        propagators = None
        if params.integrator == "exponential":
            E, F = exponential_euler(Ar, sample_time)
            propagators = (E, F @ Br, F @ M)
        Cr = np.asarray(system.C @ Phi)
        return PODDEIMROM(self.name, Phi, Phi, Ar, Br, M, Phi_P, Cr, g, sample_time, substeps, indices,
                          info={"energy": states.energy_captured, "deim_points": int(indices.size),
                                "deim_energy": deim_energy, "integrator": params.integrator,
                                "rk4_substeps": substeps, "singular_values": states.singular_values[:50]},
                          propagators=propagators)


@hookimpl
def aurora_rom_methods() -> list[ROMMethodPlugin]:
    return [PODDEIM()]
