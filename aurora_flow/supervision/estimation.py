"""Online estimation of what RLS adapts in a ROM (RLS-A, and AURORA's C2 response).

A ROM offers one of two capabilities (:mod:`aurora_flow.contracts`):

- :class:`~aurora_flow.contracts.LinearInOperators`: r_{k+1} = A φ(r_k) + B u_k (a linear ROM,
  φ(r) = r; EDMDc, φ the dictionary). [A B] is estimated by
  :class:`~aurora_flow.algorithms.rls.RLSOperatorEstimator` (Eq. (RLS), one covariance shared
  by the rows);
- :class:`~aurora_flow.contracts.LinearInParameters`: Φ(r_k, u_k, r_{k+1}) θ = y (a Lagrangian
  ROM's inverse dynamics in its mass and damping scales), estimated by
  :class:`~aurora_flow.algorithms.rls.RLSParameterEstimator`.

Both need projected states r = project(x), so a ROM without a projection basis has no
estimator. :func:`estimator_for` picks the one that fits; both answer the same calls, so the
supervised loop never asks which it holds.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from aurora_flow.algorithms.rls import RLSOperatorEstimator, RLSParameterEstimator
from aurora_flow.contracts import LinearInOperators, LinearInParameters, ReducedModel
from aurora_flow.stages.adaptation import encode_array


class OnlineEstimator(Protocol):
    """What the supervised loop asks of an estimator."""

    n_updates: int

    def observe(self, r0: np.ndarray, u0: np.ndarray, r1: np.ndarray) -> None:
        """One sample: the projected state r0, the input u0 applied over the step, the next r1."""

    def estimate(self, rcond: float) -> np.ndarray:
        """The estimate, moved from the design only in excited directions ([A B] or θ)."""

    def payload(self, rcond: float) -> dict[str, Any]:
        """The estimate as the adaptation node's ``rls_update`` config."""

    def summary(self, rcond: float) -> dict[str, float]:
        """The estimate for a run record: named parameters, or nothing for operator matrices."""


class OperatorEstimator:
    """[A B] of a ROM linear in its operators."""

    def __init__(self, rom: Any, forgetting: float, p0: float) -> None:
        self._rom = rom
        self._rls = RLSOperatorEstimator(*rom.operators, forgetting=forgetting, p0=p0)

    @property
    def n_updates(self) -> int:
        return self._rls.n_updates

    def observe(self, r0: np.ndarray, u0: np.ndarray, r1: np.ndarray) -> None:
        self._rls.update(self._rom.regressor(r0), u0, r1)

    def estimate(self, rcond: float) -> np.ndarray:
        return np.hstack(self._rls.excited_estimate(rcond))

    def payload(self, rcond: float) -> dict[str, Any]:
        A, B = self._rls.excited_estimate(rcond)
        return {"Ad": encode_array(A), "Bd": encode_array(B)}

    def summary(self, rcond: float) -> dict[str, float]:
        return {}


class ParameterEstimator:
    """The physical parameters θ of a ROM linear in them."""

    def __init__(self, rom: Any, forgetting: float, p0: float) -> None:
        self._rom = rom
        self._rls = RLSParameterEstimator(rom.parameters, forgetting=forgetting, p0=p0)

    @property
    def n_updates(self) -> int:
        return self._rls.n_updates

    def observe(self, r0: np.ndarray, u0: np.ndarray, r1: np.ndarray) -> None:
        self._rls.update(*self._rom.parameter_regression(r0, u0, r1))

    def estimate(self, rcond: float) -> np.ndarray:
        return self._rls.excited_estimate(rcond)[0]

    def payload(self, rcond: float) -> dict[str, Any]:
        return {"parameters": [float(t) for t in self.estimate(rcond)]}

    def summary(self, rcond: float) -> dict[str, float]:
        return {name: float(t) for name, t in zip(self._rom.parameter_names, self.estimate(rcond))}


def adaptable(rom: ReducedModel) -> bool:
    """Whether RLS can adapt ``rom``: a projection basis and one of the two capabilities."""
    return rom.left_basis is not None and design_value(rom) is not None


def estimator_for(rom: ReducedModel, *, forgetting: float, p0: float) -> OnlineEstimator | None:
    """The estimator of ``rom``'s adaptable quantities, or None when it has none (module docstring)."""
    if not adaptable(rom):
        return None
    if isinstance(rom, LinearInOperators):
        return OperatorEstimator(rom, forgetting, p0)
    return ParameterEstimator(rom, forgetting, p0)


def design_value(rom: ReducedModel) -> np.ndarray | None:
    """What the estimate is compared with: the ROM's [A B] or θ; None without either."""
    if isinstance(rom, LinearInOperators):
        return np.hstack(rom.operators)
    if isinstance(rom, LinearInParameters):
        return np.asarray(rom.parameters, dtype=float)
    return None
