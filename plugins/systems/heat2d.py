"""``heat2d``: 2-D heat conduction on a unit plate, 5-point finite differences (sparse).

    ∂T/∂t = κ ΔT + Σⱼ bⱼ(ξ) uⱼ(t)   on (0, 1)², T = 0 on the boundary (ambient),

discretized on an n × n interior grid (h = 1/(n+1), N = n²): ẋ = κ L x + B u with L the
5-point Laplacian, O(N) nonzeros. Heaters are square patches (side ``patch``) at the given
centers; each heater's sensor averages the temperature over the same patch (collocated).
Each B column is scaled so one unit of input raises its own sensor by 1 K at steady state
(nominal κ): inputs are in "kelvin-equivalent power", which makes the default limits
meaningful for any grid size.

Physical parameter: conductivity κ (diffusivity), entering as A(κ) = (κ/κ₀) A₀.
Time scales: slowest mode λ₁₁ = −2π²κ (τ_dom = 1/(2π²κ)); the fastest mode the sensors
resolve is taken at wave numbers (5, 5), λ = −50π²κ.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pydantic import Field

from aurora_flow.contracts import (AffineTerm, LinearSystem, PhysicalParameter, PluginParams, SystemMetadata,
                                   SystemOutline, SystemPlugin)
from aurora_flow.hookspecs import hookimpl

if TYPE_CHECKING:
    import scipy.sparse as sp

QUADRANTS = ((0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75))


class Heat2DParams(PluginParams):
    n: int = Field(default=50, ge=3, le=400, description="interior grid points per side (N = n²)")
    conductivity: float = Field(default=0.01, gt=0.0, description="thermal diffusivity κ₀ [m²/s]")
    heaters: list[tuple[float, float]] = Field(default_factory=lambda: list(QUADRANTS), min_length=1)
    patch: float = Field(default=0.1, gt=0.0, lt=1.0, description="side of a heater/sensor patch [m]")
    input_limit: float = Field(default=3.0, gt=0.0, description="|u| ≤ limit (kelvin-equivalent power)")
    sample_time: float | None = Field(default=None, gt=0.0, description="default: τ_dom / 100")


def laplacian_2d(n: int) -> sp.csr_matrix:
    """5-point Laplacian on an n × n interior grid of the unit square, Dirichlet, (N × N)."""
    import scipy.sparse as sp

    h = 1.0 / (n + 1)
    main = -2.0 * np.ones(n)
    off = np.ones(n - 1)
    D = sp.diags([off, main, off], [-1, 0, 1], format="csr")
    eye = sp.identity(n, format="csr")
    return ((sp.kron(eye, D) + sp.kron(D, eye)) / h**2).tocsr()


def patch_indicator(n: int, center: tuple[float, float], side: float) -> np.ndarray:
    """Indicator of the grid points within the square patch, normalized to unit mean."""
    coords = np.arange(1, n + 1) / (n + 1)
    X, Y = np.meshgrid(coords, coords, indexing="xy")
    inside = (np.abs(X - center[0]) <= side / 2) & (np.abs(Y - center[1]) <= side / 2)
    if not inside.any():
        dist = (X - center[0]) ** 2 + (Y - center[1]) ** 2
        inside = dist == dist.min()
    w = inside.ravel().astype(float)
    return w / w.sum()


class Heat2D(SystemPlugin):
    name: ClassVar[str] = "heat2d"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = Heat2DParams
    description: ClassVar[str] = "2-D heat conduction on a plate (sparse FD), heaters and patch sensors"

    def params_for(self, facts: Mapping[str, int | None]) -> dict[str, Any] | None:
        """A grid of n² points and k collocated heater/sensor patches centred on a cols × rows
        lattice of the plate (patch side ≤ 0.8 of a lattice cell)."""
        m, p, N = facts.get("n_inputs"), facts.get("n_outputs"), facts.get("n_states")
        if m is not None and p is not None and m != p:
            return None  # every heater has its collocated sensor
        out: dict[str, Any] = {}
        if N is not None:
            n = math.isqrt(N)
            if n * n != N or not 3 <= n <= 400:
                return None
            out["n"] = n
        k = m if m is not None else p
        if k is not None:
            if k < 1:
                return None
            cols = math.ceil(math.sqrt(k))
            rows = math.ceil(k / cols)
            out["heaters"] = [(round((i % cols + 0.5) / cols, 4), round((i // cols + 0.5) / rows, 4)) for i in range(k)]
            out["patch"] = min(0.1, 0.8 / max(cols, rows))
        return out or None

    def outline(self, params: PluginParams, data_dir: str | None = None) -> SystemOutline:
        assert isinstance(params, Heat2DParams)
        return SystemOutline(n_states=params.n**2, parameters=("conductivity",))

    def build(self, params: PluginParams, data_dir: str | None = None) -> LinearSystem:
        import scipy.sparse.linalg as spla

        assert isinstance(params, Heat2DParams)
        n, kappa = params.n, params.conductivity
        A0 = (kappa * laplacian_2d(n)).tocsc()
        sensors = np.column_stack([patch_indicator(n, c, params.patch) for c in params.heaters])
        C = sensors.T  # averages over the patches
        B_raw = sensors * (n * n)  # power density over the patch
        lu = spla.splu(A0)
        dc_gain = -np.einsum("ij,ij->j", sensors, lu.solve(B_raw))
        B = B_raw / dc_gain
        m = B.shape[1]
        tau_dom = 1.0 / (2.0 * math.pi**2 * kappa)
        tau_fast = 1.0 / (50.0 * math.pi**2 * kappa)
        meta = SystemMetadata(
            name=self.name,
            linear=True,
            origin="PDE",
            n_states=n * n,
            n_inputs=m,
            n_outputs=m,
            descriptor=False,
            sample_time=params.sample_time or tau_dom / 100.0,
            dominant_time_constant=tau_dom,
            fastest_time_constant=tau_fast,
            input_limits=tuple((-params.input_limit, params.input_limit) for _ in range(m)),
            objective="thermal regulation",
            description=f"2-D heat plate, {n}×{n} grid, {m} heaters with collocated patch sensors",
            input_names=tuple(f"heater{j}" for j in range(m)),
            output_names=tuple(f"T{j}" for j in range(m)),
            input_units=("K-eq.",) * m, output_units=("K",) * m,
        )
        conductivity = PhysicalParameter(
            "conductivity", kappa, "m²/s", "thermal diffusivity κ; A(κ) = (κ/κ₀)·A₀",
            (AffineTerm("A", "linear", A0),),
        )
        return LinearSystem(A=A0, B=B, C=C, metadata=meta, parameters=(conductivity,))


@hookimpl
def aurora_systems() -> list[SystemPlugin]:
    return [Heat2D()]
