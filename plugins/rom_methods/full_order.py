"""``full_order``: the full-order linear model itself as a "ROM" of order N.

It is the yardstick of Criterion 3: J* is "the optimum obtained by applying the same design
procedure to the full-order model", so the reference design runs the pipeline's own controller
plugin and weights on this ROM (``evaluation.reference_design: full_order``). Rule: Φ = Ψ = I_N
(the controller's snapshot state weight Q_r = ΦᵀQ_xΦ becomes Q_x itself), A_r = A, B_r = B,
C_r = C, D_r = D, E_r = E, and (A_d, B_d) the exact ZOH of (E, A, B) at Ts. Dense: for
N ≤ ``max_states``. Beyond that a dense Riccati, Kalman filter and ZOH of size N are impractical,
and a balanced truncation of order ``stand_in_order`` stands in for the full model (the
option the yardstick allows: a high-order ROM whose distance to the full model is shown). Its
distance is measured like any ROM's — the ROM stage's ``l2_error`` and ``hinf_relative`` of the
reference ROM, reported in run.json's ``reference_design`` — and ``info['stand_in']`` says which.
"""

from __future__ import annotations

from dataclasses import replace
from typing import ClassVar

import numpy as np
from pydantic import Field

from aurora_flow.algorithms.discretization import zoh
from aurora_flow.algorithms.projection import as_dense
from aurora_flow.contracts import Dataset, LinearROM, LinearSystem, PluginParams, ROMMethodPlugin, System
from aurora_flow.hookspecs import hookimpl


class FullOrderParams(PluginParams):
    max_states: int = Field(default=2000, ge=1, description="largest N for the dense full-order design")
    stand_in_order: int = Field(default=200, ge=1, description=(
        "beyond max_states: the order of the balanced truncation that stands in for the full model"))


class FullOrder(ROMMethodPlugin):
    name: ClassVar[str] = "full_order"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = FullOrderParams
    description: ClassVar[str] = "the full-order linear model as a ROM of order N (the reference design J*)"
    needs_data: ClassVar[bool] = False
    preferred_excitation: ClassVar[str] = "multisine"

    def reduce(self, system: System, data: Dataset, params: PluginParams, sample_time: float) -> LinearROM:
        assert isinstance(params, FullOrderParams)
        if not isinstance(system, LinearSystem):
            raise TypeError(f"full_order needs a linear full-order model; {system.metadata.name!r} is nonlinear")
        if system.n > params.max_states:
            return self._stand_in(system, data, params, sample_time)
        A, B, C = as_dense(system.A), as_dense(system.B), as_dense(system.C)
        E = None if system.E is None else as_dense(system.E)
        Ad, Bd = zoh(A, B, sample_time, E=E)
        identity = np.eye(system.n)
        return LinearROM(method=self.name, basis=identity, left_basis=identity, Ar=A, Br=B, Cr=C,
                         Dr=system.dense_D(), Ad=Ad, Bd=Bd, sample_time=sample_time, Er=E,
                         info={"full_order": True})


    def _stand_in(self, system: LinearSystem, data: Dataset, params: FullOrderParams, sample_time: float) -> LinearROM:
        """Balanced truncation of order ``stand_in_order`` (module docstring)."""
        from aurora_flow_plugins.rom_methods.balanced_truncation import BalancedTruncation, BTParams

        rom = BalancedTruncation().reduce(system, data, BTParams(order=min(params.stand_in_order, system.n)),
                                          sample_time)
        return replace(rom, method=self.name,
                       info=dict(rom.info) | {"full_order": False,
                                              "stand_in": f"balanced_truncation r = {rom.order} (N = {system.n} "
                                                          f"> max_states = {params.max_states})"})


@hookimpl
def aurora_rom_methods() -> list[ROMMethodPlugin]:
    return [FullOrder()]
