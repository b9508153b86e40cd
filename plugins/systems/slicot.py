"""SLICOT model-reduction benchmarks (Chahlaoui & Van Dooren 2005): ``cdplayer``, ``building``,
``iss1r``, ``iss12a``, read from the published files (:mod:`aurora_flow.datasets`).

All four are mechanical, ẋ = A x + B u, y = C x (D = 0), in one of two forms, checked on
load (a file of another structure is refused):

- *first-order* (``building``, ``iss1r``): x = [q; q̇], A = [[0, I], [−M⁻¹K, −M⁻¹D]],
  B = [0; M⁻¹F]. A uniform mass scaling M → sM scales both lower blocks and B by 1/s,
  damping D → sD the lower-right block by s — exact.
- *modal* (2×2 blocks): ``iss12a`` has [[0, ω], [−ω, −c]] on (ω q, q̇) with B, C on q̇: mass
  scales ω by 1/√s (``inv_sqrt``), c = 2ζω_n and B by 1/s — exact. ``cdplayer`` has
  complex-mode blocks [[σ, −ω_d], [ω_d, σ]], σ = −ζω_n: mass scales σ by 1/s and ω_d by
  1/√s, B by 1/√s (the modal residue ∝ 1/(m ω_d)); damping scales σ by s. Re λ moves
  exactly; ω_d = ω_n√(1−ζ²) scaling like ω_n is the light-damping approximation, error
  O(ζ²): ζ = 0.01–0.1 for 54 of the 60 pairs (ω_d error ≤ 0.1 % at s = 1.2), but 6 pairs
  have ζ = 0.55 (error 3.5 % at s = 1.2).

All four also declare ``actuator_gain``: the actuators' effectiveness F → sF, B → sB exactly
(a motor constant or amplifier gain drifting; the structure, hence the poles, untouched).

Parameters are relative (nominal 1): the files carry no physical units. Changing two
parameters at once adds their terms (first order in the changes; exact for one).

Time scales, sample time and input limits follow the rules of ``_structure``; the stored
constants were computed with ``_structure.time_scales`` from the published files (the
tests recompute them). Objectives per the paper's table: CD player radial tracking (step
reference on both outputs); building vibration suppression and ISS attitude(-rate)
tracking — their outputs are velocities (C acts on q̇), whose DC gain is zero, so the
reference is a sine at ω_ref below the first resonance and limits are sized for it.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar

from pydantic import Field

from aurora_flow import datasets
from aurora_flow.contracts import (AffineTerm, LinearSystem, PhysicalParameter, PluginParams, SystemMetadata,
                                   SystemOutline, SystemPlugin)
from aurora_flow.hookspecs import hookimpl
from aurora_flow_plugins.systems._structure import (DOMINANT_FRACTION, default_sample_time, dense, first_order_modal_terms,
                                                    first_order_terms, input_limit, modal_form_terms, modal_split)

if TYPE_CHECKING:
    import scipy.sparse as sp


class BenchmarkParams(PluginParams):
    input_limit: float | None = Field(default=None, gt=0.0,
                                      description="|u| ≤ limit per input; default: 3× the input holding unit outputs at ω_ref")
    sample_time: float | None = Field(default=None, gt=0.0, description="default: 1-2-5 value with f_s ≥ 20 f_max")


class DataBackedSystem(SystemPlugin):
    """A system read from a registered dataset; :meth:`preflight` checks the data is there."""

    dataset: ClassVar[str] = ""

    def dataset_name(self, params: PluginParams) -> str:
        """Registry name of the data this system reads (may depend on params, e.g. a mesh)."""
        return self.dataset

    def preflight(self, params: PluginParams, data_dir: str | None = None) -> None:
        """Raise :class:`~aurora_flow.datasets.DataNotFoundError` now if the data cannot be had."""
        datasets.locate(self.dataset_name(params), data_dir)


class SlicotSystem(DataBackedSystem):
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = BenchmarkParams
    form: ClassVar[str]  # "first_order" | "modal_complex" | "modal_scaled"
    tau_dom: ClassVar[float]
    tau_fast: ClassVar[float]
    omega_ref: ClassVar[float]  # rad/s; 0 for a step reference
    objective: ClassVar[str]
    title: ClassVar[str]
    n_states: ClassVar[int]

    def outline(self, params: PluginParams, data_dir: str | None = None) -> SystemOutline:
        return SystemOutline(n_states=self.n_states, parameters=("mass", "damping", "actuator_gain", "modal_stiffness", "modal_damping"))

    def build(self, params: PluginParams, data_dir: str | None = None) -> LinearSystem:
        assert isinstance(params, BenchmarkParams)
        mats = datasets.load_matrices(self.dataset, data_dir)
        A, B, C = mats["A"], mats["B"], mats["C"]
        n, m, p = A.shape[0], B.shape[1], C.shape[0]
        limit = params.input_limit or input_limit(A, B, C, None, self.omega_ref)
        meta = SystemMetadata(
            name=self.name, linear=True, origin="ODE", n_states=n, n_inputs=m, n_outputs=p, descriptor=False,
            sample_time=params.sample_time or default_sample_time(self.tau_fast),
            dominant_time_constant=self.tau_dom, fastest_time_constant=self.tau_fast,
            input_limits=tuple((-limit, limit) for _ in range(m)), objective=self.objective,
            description=f"{self.title} (SLICOT benchmark, N = {n}, {m} inputs, {p} outputs)",
            input_names=tuple(f"u{j}" for j in range(m)), output_names=tuple(f"y{i}" for i in range(p)),
        )
        D = dense(mats["D"]) if "D" in mats else None  # all zeros in the published files; kept if present
        return LinearSystem(A=A, B=B, C=C, metadata=meta, D=D, parameters=self.parameters(A, B, C))

    def parameters(self, A: sp.spmatrix, B: object, C: object) -> tuple[PhysicalParameter, ...]:
        if self.form == "first_order":
            terms = first_order_terms(A, B)
            mass, damping = terms["mass"], terms["damping"]
            modal = first_order_modal_terms(A, B, C)
        else:
            modal = modal_form_terms(A, B, C, self.form)
            diag, off = modal_split(A)
            b_function = "inv_sqrt" if self.form == "modal_complex" else "inverse"
            mass = (AffineTerm("A", "inverse", diag), AffineTerm("A", "inv_sqrt", off), AffineTerm("B", b_function, B))
            damping = (AffineTerm("A", "linear", diag),)
        dominant_modes = f"modes whose own Hankel singular value is ≥ {DOMINANT_FRACTION:g} of the largest"
        return (
            PhysicalParameter("mass", 1.0, "relative", "uniform mass scaling M → s·M (K, D fixed)", mass),
            PhysicalParameter("damping", 1.0, "relative", "uniform damping scaling D → s·D", damping),
            PhysicalParameter("actuator_gain", 1.0, "relative", "actuator effectiveness F → s·F (B → s·B)",
                              (AffineTerm("B", "linear", B),)),
            PhysicalParameter("modal_stiffness", 1.0, "relative",
                              f"stiffness of the dominant structural modes k_i → s·k_i ({dominant_modes})", modal["modal_stiffness"]),
            PhysicalParameter("modal_damping", 1.0, "relative",
                              f"damping of the dominant structural modes d_i → s·d_i ({dominant_modes})", modal["modal_damping"]),
        )


class CDPlayer(SlicotSystem):
    name: ClassVar[str] = "cdplayer"
    dataset: ClassVar[str] = "cdplayer"
    description: ClassVar[str] = "CD player swing arm and lens actuator (SLICOT, N=120, m=p=2)"
    n_states: ClassVar[int] = 120
    form: ClassVar[str] = "modal_complex"
    tau_dom: ClassVar[float] = 4.430542   # 1/0.22571 (pole −0.2257 ± 22.57j)
    tau_fast: ClassVar[float] = 3.259608e-3  # 1/306.79
    omega_ref: ClassVar[float] = 0.0
    objective: ClassVar[str] = "radial tracking"
    title: ClassVar[str] = "CD player radial servo"


class Building(SlicotSystem):
    name: ClassVar[str] = "building"
    dataset: ClassVar[str] = "building"
    description: ClassVar[str] = "Los Angeles University Hospital building, 8 floors × 3 DOF (SLICOT, N=48, m=p=1)"
    n_states: ClassVar[int] = 48
    form: ClassVar[str] = "first_order"
    tau_dom: ClassVar[float] = 3.819676   # 1/0.26180
    tau_fast: ClassVar[float] = 1.543217e-2  # 1/64.80
    omega_ref: ClassVar[float] = 2.0 * math.pi / 10.0
    objective: ClassVar[str] = "vibration suppression"
    title: ClassVar[str] = "Building (LA hospital) vibration"


class ISS1R(SlicotSystem):
    name: ClassVar[str] = "iss1r"
    dataset: ClassVar[str] = "iss1r"
    description: ClassVar[str] = "ISS component 1R structural model (SLICOT, N=270, m=p=3)"
    n_states: ClassVar[int] = 270
    form: ClassVar[str] = "first_order"
    tau_dom: ClassVar[float] = 320.7922   # 1/0.0031173
    tau_fast: ClassVar[float] = 2.084182e-2  # 1/47.98
    omega_ref: ClassVar[float] = 2.0 * math.pi / 50.0
    objective: ClassVar[str] = "attitude tracking"
    title: ClassVar[str] = "International Space Station 1R"


class ISS12A(SlicotSystem):
    name: ClassVar[str] = "iss12a"
    dataset: ClassVar[str] = "iss12a"
    description: ClassVar[str] = "ISS component 12A structural model (SLICOT, N=1412, m=p=3)"
    n_states: ClassVar[int] = 1412
    form: ClassVar[str] = "modal_scaled"
    tau_dom: ClassVar[float] = 484.9391   # 1/0.0020621
    tau_fast: ClassVar[float] = 3.191297e-2  # 1/31.336
    omega_ref: ClassVar[float] = 2.0 * math.pi / 50.0
    objective: ClassVar[str] = "robust attitude tracking"
    title: ClassVar[str] = "International Space Station 12A"


@hookimpl
def aurora_systems() -> list[SystemPlugin]:
    return [CDPlayer(), Building(), ISS1R(), ISS12A()]
