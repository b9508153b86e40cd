"""``pod_galerkin``: snapshot POD and Galerkin projection (paper Sec. 2.2).

Φ from the SVD of the training snapshots (energy criterion, default ≥ 99.5 %, or a fixed
order; randomized SVD for large snapshot sets), then

    A_r = ΦᵀAΦ,  B_r = ΦᵀB,  C_r = CΦ,  E_r = ΦᵀEΦ (descriptor systems),

and the ZOH discretization A_d = e^{A_r Ts}, B_d = ∫₀^{Ts} e^{A_r s} ds B_r by the block
matrix exponential (no inverse of A_r; :func:`aurora_flow.algorithms.discretization.zoh`).
Cost: O(N K r) for the SVD part used, O(nnz(A) r) for the projection.
"""

from __future__ import annotations

from typing import ClassVar, Literal

from pydantic import Field

from aurora_flow.algorithms.discretization import zoh
from aurora_flow.algorithms.pod import pod
from aurora_flow.algorithms.projection import petrov_galerkin
from aurora_flow.contracts import Dataset, LinearROM, LinearSystem, PluginParams, ROMMethodPlugin
from aurora_flow.hookspecs import hookimpl


class PODParams(PluginParams):
    energy: float = Field(default=0.995, gt=0.0, le=1.0, description="captured snapshot energy")
    order: int | None = Field(default=None, ge=1, description="fixed order (overrides energy)")
    max_order: int | None = Field(default=None, ge=1)
    svd: Literal["auto", "svd", "randomized"] = "auto"


class PODGalerkin(ROMMethodPlugin):
    name: ClassVar[str] = "pod_galerkin"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = PODParams
    description: ClassVar[str] = "snapshot POD (energy criterion) + Galerkin projection"
    preferred_excitation: ClassVar[str] = "prbs"

    def reduce(self, system: LinearSystem, data: Dataset, params: PluginParams, sample_time: float) -> LinearROM:
        assert isinstance(params, PODParams)
        result = pod(data.train.X, energy=params.energy, order=params.order, method=params.svd,
                     max_rank=params.max_order)
        Phi = result.basis
        Ar, Br, Cr, Er = petrov_galerkin(system.A, system.B, system.C, Phi, E=system.E)
        Ad, Bd = zoh(Ar, Br, sample_time, Er)
        return LinearROM(
            method=self.name, basis=Phi, left_basis=Phi, Ar=Ar, Br=Br, Cr=Cr, Dr=system.dense_D(),
            Ad=Ad, Bd=Bd, sample_time=sample_time, Er=Er,
            info={"energy": result.energy_captured, "singular_values": result.singular_values[:50]},
        )


@hookimpl
def aurora_rom_methods() -> list[ROMMethodPlugin]:
    return [PODGalerkin()]
