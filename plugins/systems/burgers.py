"""``burgers``: the controlled 1-D viscous Burgers equation, a nonlinear PDE benchmark.

    ∂v/∂t + ∂(v²/2)/∂ξ = ν ∂²v/∂ξ² + Σⱼ bⱼ(ξ) uⱼ(t)   on (0, 1),  v(0) = v(1) = 0,

central finite differences on N interior points (:mod:`aurora_flow.algorithms.burgers`):
ẋ = ν L x − D (x ⊙ x)/2 + B u, y = C x, with m localized actuators and p window-averaged
sensors. The Jacobian ν L − D diag(x) is tridiagonal; the stepper is BDF2 (or Crank–Nicolson)
with simplified Newton on its sparse LU. Physical parameter: viscosity ν (any scale: the
model is rebuilt, not an affine term). Time scales: the slowest linear mode at rest decays at
ν π² (τ_dom = 1/(ν π²)); the advection over one actuator width at unit speed sets τ_fast.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np
from pydantic import Field

from aurora_flow.algorithms import burgers
from aurora_flow.contracts import (NonlinearSystem, PhysicalParameter, PluginParams, SystemMetadata,
                                   SystemOutline, SystemPlugin)
from aurora_flow.hookspecs import hookimpl


class BurgersParams(PluginParams):
    n: int = Field(default=1000, ge=16, le=20000, description="interior grid points N")
    viscosity: float = Field(default=0.05, gt=0.0, description="ν₀ [m²/s]")
    actuators: int = Field(default=4, ge=1, le=32, description="evenly spaced actuator bumps")
    actuator_width: float = Field(default=0.1, gt=0.0, lt=0.5, description="support radius of a bump")
    sensors: int = Field(default=4, ge=1, le=32, description="evenly spaced averaging windows")
    sensor_width: float = Field(default=0.05, gt=0.0, lt=0.5, description="half-width of a sensor window")
    input_limit: float = Field(default=1.0, gt=0.0, description="|u| ≤ limit")
    sample_time: float = Field(default=0.025, gt=0.0, description="seconds")
    scheme: str = Field(default="bdf2", pattern="^(bdf2|crank_nicolson)$", description="implicit time scheme")


def half_square(z: Any) -> Any:
    """g(z) = z ⊙ z / 2 with arithmetic operators only (arrays and CasADi symbols alike)."""
    return 0.5 * z * z


def _evenly(k: int) -> tuple[float, ...]:
    return tuple((i + 0.5) / k for i in range(k))


@dataclass(frozen=True, eq=False)
class BurgersSystem(NonlinearSystem):
    """The semi-discrete Burgers model at viscosity ``ops.nu`` (= scale · ν₀)."""

    ops: burgers.BurgersOperators
    metadata: SystemMetadata
    nominal_viscosity: float
    scheme: str = "bdf2"
    parameters: tuple[PhysicalParameter, ...] = ()
    scales: tuple[tuple[str, float], ...] = ()
    G: Any = field(default=None)

    @property
    def n(self) -> int:
        return self.ops.n

    @property
    def m(self) -> int:
        return self.ops.m

    @property
    def C(self) -> Any:  # type: ignore[override]
        return self.ops.C

    @property
    def B(self) -> Any:
        return self.ops.B

    def rhs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return burgers.rhs(self.ops, x, u)

    def jacobian(self, x: np.ndarray, u: np.ndarray) -> Any:
        return burgers.jacobian(self.ops, x)

    def input_jacobian(self, x: np.ndarray, u: np.ndarray) -> Any:
        return self.ops.B

    # the Semilinear capability: f(x, u) = ν L x + B u + (−D) g(x), g(x) = x ⊙ x / 2
    def linear_operator(self) -> Any:
        return self.ops.nu * self.ops.L

    def input_operator(self) -> Any:
        return self.ops.B

    def nonlinear_operator(self) -> Any:
        return -self.ops.D

    def nonlinearity(self) -> Any:
        return half_square

    def equilibrium(self, u: np.ndarray) -> np.ndarray:
        return burgers.equilibrium(self.ops, np.asarray(u, dtype=float))

    def stepper(self, sample_time: float, method: str = "auto") -> burgers.BurgersStepper:
        scheme = self.scheme if method in ("auto", "zoh") else method
        if scheme == "bdf2" or scheme == "crank_nicolson":
            return burgers.BurgersStepper(self.ops, sample_time, scheme=scheme)
        raise ValueError(f"burgers steps with 'bdf2' or 'crank_nicolson', not {method!r}")

    def at(self, scales: Any) -> BurgersSystem:
        current = dict(self.scales)
        for name, scale in scales.items():
            if name != "viscosity":
                raise KeyError(f"system 'burgers' has no parameter {name!r} (known: viscosity)")
            if scale <= 0:
                raise ValueError(f"parameter scale for {name!r} must be > 0, got {scale}")
            current[name] = float(scale)
        nu = self.nominal_viscosity * current.get("viscosity", 1.0)
        return replace(self, ops=replace(self.ops, nu=nu), scales=tuple(sorted(current.items())))


class Burgers(SystemPlugin):
    name: ClassVar[str] = "burgers"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = BurgersParams
    description: ClassVar[str] = "controlled 1-D viscous Burgers equation (nonlinear PDE, finite differences)"

    def outline(self, params: PluginParams, data_dir: str | None = None) -> SystemOutline:
        assert isinstance(params, BurgersParams)
        return SystemOutline(n_states=params.n, parameters=("viscosity",))

    def build(self, params: PluginParams, data_dir: str | None = None) -> BurgersSystem:
        assert isinstance(params, BurgersParams)
        ops = burgers.burgers_operators(params.n, params.viscosity, _evenly(params.actuators), params.actuator_width,
                                        _evenly(params.sensors), params.sensor_width)
        tau_dom = 1.0 / (params.viscosity * math.pi**2)
        meta = SystemMetadata(
            name="burgers", linear=False, origin="PDE", n_states=ops.n, n_inputs=ops.m, n_outputs=ops.p,
            descriptor=False, sample_time=params.sample_time, dominant_time_constant=tau_dom,
            fastest_time_constant=min(params.actuator_width, tau_dom),  # advection over one bump at unit speed
            input_limits=tuple((-params.input_limit, params.input_limit) for _ in range(ops.m)),
            objective="tracking",
            description=f"1-D viscous Burgers, N = {ops.n}, ν = {params.viscosity:g}, m = {ops.m}, p = {ops.p}",
            input_names=tuple(f"actuator {j + 1}" for j in range(ops.m)),
            output_names=tuple(f"sensor {k + 1}" for k in range(ops.p)))
        viscosity = PhysicalParameter("viscosity", params.viscosity, "m^2/s", "kinematic viscosity ν", ())
        return BurgersSystem(ops, meta, params.viscosity, params.scheme, (viscosity,))


@hookimpl
def aurora_systems() -> list[SystemPlugin]:
    return [Burgers()]
