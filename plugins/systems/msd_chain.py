"""``msd_chain``: a chain of N equal masses (a shear building), generated, first-order form.

Mass i is tied to mass i−1 by a spring k and a damper c; mass 0 to the ground; the last
mass is free (a shear building with ground at the bottom):

    M q̈ + D q̇ + K q = F u,   M = m I,  K = k T,  D = c T,
    T = tridiag(−1, 2, −1) with T[N−1, N−1] = 1,

x = [q; q̇] (2N states), ẋ = [[0, I], [−K/m, −D/m]] x + [0; F/m] u, y = positions of the
chosen masses. D ∝ K (proportional damping), so the modes are those of T:
ω_j² = (k/m) μ_j, ζ_j = (c/2) √(μ_j / (k m)).

Physical parameters mass, damping, stiffness enter exactly through the terms of
``_structure.first_order_terms`` (1/s on the lower blocks and B for mass; s on one block for
damping and stiffness). Time scales (relevance rule of ``_structure``) are computed from the
dense eigendecomposition — N ≤ 1000 here.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pydantic import Field, model_validator

from aurora_flow.contracts import (LinearSystem, PhysicalParameter, PluginParams, SystemMetadata,
                                   SystemOutline, SystemPlugin)
from aurora_flow.hookspecs import hookimpl
from aurora_flow_plugins.systems._structure import default_sample_time, first_order_terms, input_limit, time_scales

if TYPE_CHECKING:
    import scipy.sparse as sp


class MSDChainParams(PluginParams):
    n_masses: int = Field(default=10, ge=1, le=500)
    mass: float = Field(default=1.0, gt=0.0, description="each mass m [kg]")
    stiffness: float = Field(default=100.0, gt=0.0, description="each spring k [N/m]")
    damping: float = Field(default=0.5, gt=0.0, description="each damper c [N s/m] (> 0: sets τ_dom)")
    inputs: list[int] | None = Field(default=None, description="masses driven by a force; default: the last")
    outputs: list[int] | None = Field(default=None, description="masses whose position is measured; default: inputs")
    input_limit: float | None = Field(default=None, gt=0.0,
                                      description="|u| ≤ limit [N]; default 3× the static force for unit outputs")
    sample_time: float | None = Field(default=None, gt=0.0)

    @model_validator(mode="after")
    def _indices(self) -> MSDChainParams:
        for label, idx in (("inputs", self.inputs), ("outputs", self.outputs)):
            if idx is not None and (not idx or any(not 0 <= i < self.n_masses for i in idx)):
                raise ValueError(f"{label} must be non-empty mass indices in 0..{self.n_masses - 1}")
        return self


def chain_matrix(n: int) -> sp.csr_matrix:
    """T (n×n): tridiag(−1, 2, −1), last diagonal entry 1 (free end)."""
    import scipy.sparse as sp

    main = np.full(n, 2.0)
    main[-1] = 1.0
    off = -np.ones(n - 1)
    return sp.diags([off, main, off], [-1, 0, 1], format="csr")


class MSDChain(SystemPlugin):
    name: ClassVar[str] = "msd_chain"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = MSDChainParams
    description: ClassVar[str] = "mass-spring-damper chain / shear building with N masses (generated)"

    def params_for(self, facts: Mapping[str, int | None]) -> dict[str, Any] | None:
        """N = 2·masses; the last m masses driven, the last p measured."""
        N, m, p = facts.get("n_states"), facts.get("n_inputs"), facts.get("n_outputs")
        masses = MSDChainParams().n_masses if N is None else N // 2
        if (N is not None and (N % 2 or not 1 <= masses <= 500)) or any(k is not None and not 1 <= k <= masses
                                                                         for k in (m, p)):
            return None
        out: dict[str, Any] = {} if N is None else {"n_masses": masses}
        if m is not None:
            out["inputs"] = list(range(masses - m, masses))
        if p is not None:
            out["outputs"] = list(range(masses - p, masses))
        return out or None

    def outline(self, params: PluginParams, data_dir: str | None = None) -> SystemOutline:
        assert isinstance(params, MSDChainParams)
        return SystemOutline(n_states=2 * params.n_masses, parameters=("mass", "damping", "stiffness"))

    def build(self, params: PluginParams, data_dir: str | None = None) -> LinearSystem:
        import scipy.sparse as sp

        assert isinstance(params, MSDChainParams)
        n, mass = params.n_masses, params.mass
        T = chain_matrix(n)
        inputs = params.inputs or [n - 1]
        outputs = params.outputs or inputs
        zero, eye = sp.csr_matrix((n, n)), sp.identity(n, format="csr")
        A = sp.bmat([[zero, eye], [-(params.stiffness / mass) * T, -(params.damping / mass) * T]], format="csr")
        B = np.zeros((2 * n, len(inputs)))
        B[[n + i for i in inputs], range(len(inputs))] = 1.0 / mass
        C = np.zeros((len(outputs), 2 * n))
        C[range(len(outputs)), outputs] = 1.0
        tau_dom, tau_fast = time_scales(A, B, C)
        limit = params.input_limit or input_limit(A, B, C, None, 0.0)
        m, p = B.shape[1], C.shape[0]
        meta = SystemMetadata(
            name=self.name, linear=True, origin="ODE", n_states=2 * n, n_inputs=m, n_outputs=p, descriptor=False,
            sample_time=params.sample_time or default_sample_time(tau_fast),
            dominant_time_constant=tau_dom, fastest_time_constant=tau_fast,
            input_limits=tuple((-limit, limit) for _ in range(m)), objective="position tracking",
            description=f"chain of {n} masses (m={mass} kg, k={params.stiffness} N/m, c={params.damping} N s/m)",
            input_names=tuple(f"F{i}" for i in inputs), output_names=tuple(f"q{i}" for i in outputs),
            input_units=("N",) * m, output_units=("m",) * p,
        )
        terms = first_order_terms(A, B)
        parameters = (
            PhysicalParameter("mass", mass, "kg", "every mass m", terms["mass"]),
            PhysicalParameter("damping", params.damping, "N s/m", "every damper c", terms["damping"]),
            PhysicalParameter("stiffness", params.stiffness, "N/m", "every spring k", terms["stiffness"]),
        )
        return LinearSystem(A=A, B=B, C=C, metadata=meta, parameters=parameters)


@hookimpl
def aurora_systems() -> list[SystemPlugin]:
    return [MSDChain()]
