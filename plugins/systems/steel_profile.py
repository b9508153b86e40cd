"""``steel_profile``: Oberwolfach "Optimal Cooling of Steel Profiles" (rail), E ẋ = A x + B u, y = C x.

A 2-D finite-element heat model of a rail cross-section (Benner & Saak 2005), N = 1357 or
5177 (``refinement``), 7 inputs (cooling-fluid nozzles on boundary segments), 6 outputs
(temperatures at reference points). E is the (SPD) heat-capacity matrix, A (SND) the
conductivity plus boundary-transfer operator. Read from the MatrixMarket ``_c60`` files.

Physical parameter: thermal conductivity λ, entering as A(λ) = (λ/λ₀) A₀ (E unchanged,
docs/readings.md §10; the boundary heat-transfer part is scaled with it — the files do not
separate the two). Generalized poles scale exactly with λ.

Time scales (relevance rule of ``_structure``, computed from the published files with the
dense generalized eigenproblem, 33 s for N = 1357, 43 s for 5177): τ_dom = 55 659 s and
τ_fast = 7.62 s → Ts = 2 s (N = 1357); τ_dom = 55 654 s, τ_fast = 2.48 s → Ts = 0.5 s
(N = 5177: the finer mesh resolves faster relevant modes). Inputs are limited to ±2e4,
3× the largest input a least-squares steady state needs for unit output temperatures
(``_structure.input_limit``: 2e4 for N = 1357, 1e4 for 5177) — the model is in scaled units.
"""

from __future__ import annotations

from typing import ClassVar, Literal

from pydantic import Field

from aurora_flow import datasets
from aurora_flow.contracts import (AffineTerm, LinearSystem, PhysicalParameter, PluginParams, SystemMetadata,
                                   SystemOutline, SystemPlugin)
from aurora_flow.hookspecs import hookimpl
from aurora_flow_plugins.systems._structure import default_sample_time
from aurora_flow_plugins.systems.slicot import DataBackedSystem

#: (τ_dom, τ_fast) per refinement, from _structure.time_scales on the published files.
TIME_SCALES = {1357: (55659.42, 7.617872), 5177: (55654.20, 2.478635)}
INPUT_LIMIT = 2.0e4


class SteelProfileParams(PluginParams):
    refinement: Literal[1357, 5177] = Field(default=1357, description="mesh: N = 1357 (quick) or 5177 (paper)")
    input_limit: float = Field(default=INPUT_LIMIT, gt=0.0, description="|u| ≤ limit per nozzle (scaled units)")
    sample_time: float | None = Field(default=None, gt=0.0, description="default: 1-2-5 value with f_s ≥ 20 f_max")


class SteelProfile(DataBackedSystem):
    name: ClassVar[str] = "steel_profile"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = SteelProfileParams
    description: ClassVar[str] = "Oberwolfach steel-profile cooling (rail), descriptor FEM heat model, m=7, p=6"

    def dataset_name(self, params: PluginParams) -> str:
        assert isinstance(params, SteelProfileParams)
        return f"rail_{params.refinement}"

    def outline(self, params: PluginParams, data_dir: str | None = None) -> SystemOutline:
        assert isinstance(params, SteelProfileParams)
        return SystemOutline(n_states=params.refinement, parameters=("conductivity",))

    def build(self, params: PluginParams, data_dir: str | None = None) -> LinearSystem:
        assert isinstance(params, SteelProfileParams)
        mats = datasets.load_matrices(self.dataset_name(params), data_dir)
        A, B, C, E = (mats[k].tocsr() for k in ("A", "B", "C", "E"))
        n, m, p = A.shape[0], B.shape[1], C.shape[0]
        tau_dom, tau_fast = TIME_SCALES[params.refinement]
        meta = SystemMetadata(
            name=self.name, linear=True, origin="PDE", n_states=n, n_inputs=m, n_outputs=p, descriptor=True,
            sample_time=params.sample_time or default_sample_time(tau_fast),
            dominant_time_constant=tau_dom, fastest_time_constant=tau_fast,
            input_limits=tuple((-params.input_limit, params.input_limit) for _ in range(m)),
            objective="thermal regulation",
            description=f"steel profile (rail) cooling, FEM N = {n}, {m} nozzles, {p} temperature sensors",
            input_names=tuple(f"nozzle{j}" for j in range(m)), output_names=tuple(f"T{i}" for i in range(p)),
        )
        conductivity = PhysicalParameter("conductivity", 1.0, "relative",
                                         "thermal conductivity λ; A(λ) = (λ/λ₀)·A₀, E fixed",
                                         (AffineTerm("A", "linear", A),))
        return LinearSystem(A=A, B=B.toarray(), C=C.toarray(), metadata=meta, E=E, parameters=(conductivity,))


@hookimpl
def aurora_systems() -> list[SystemPlugin]:
    return [SteelProfile()]
