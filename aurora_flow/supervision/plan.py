"""What a fault trial does to the plant during a run: the :class:`FaultPlan` the diagnostic
categories' injectors build (:mod:`aurora_flow.supervision.categories`) and the supervised loop
applies (:mod:`aurora_flow.supervision.runtime`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class FaultPlan:
    """What happens to the plant during a run (fault injection, :mod:`aurora_flow.supervision.faults`).

    From step ``onset``: forcing W (K×q) through G (N×q) on the disturbance channel;
    a ramp θ(t) = θ₀(1 + rate·(t − t_onset)) of ``ramp_parameter`` (operators updated every
    ``ramp_every`` steps, held after ``ramp_steps``); actuator limits × ``limit_factor``; reference × ``reference_factor``,
    plus ``reference_offset`` (K×p, zero before the onset); the scenario's disturbance × ``disturbance_factor``.
    """

    category: str
    onset: int
    G: Any = None
    W: np.ndarray | None = None
    ramp_parameter: str | None = None
    ramp_rate: float = 0.0
    ramp_every: int = 10
    ramp_steps: int | None = None
    limit_factor: float = 1.0
    reference_factor: float = 1.0
    reference_offset: np.ndarray | None = None
    disturbance_factor: float = 1.0

    def ramp_scale(self, k: int, Ts: float) -> float:
        """θ/θ₀ in force at step k: set by the last operator update at or before k (every
        ``ramp_every`` steps from ``onset``, none after ``ramp_steps``); 1 before the onset."""
        if not self.ramp_parameter or k < self.onset:
            return 1.0
        last = ((k - self.onset) // self.ramp_every) * self.ramp_every
        if self.ramp_steps is not None:
            last = min(last, (self.ramp_steps // self.ramp_every) * self.ramp_every)
        return max(1e-3, 1.0 + self.ramp_rate * last * Ts)

    def ramp_updates_at(self, k: int) -> bool:
        """Whether step k updates the ramped operators."""
        return (bool(self.ramp_parameter) and k >= self.onset and (k - self.onset) % self.ramp_every == 0
                and (self.ramp_steps is None or k - self.onset <= self.ramp_steps))

    # the scenario runner's plant-modifier protocol (aurora_flow.stages.runner.PlantModifier)
    def forcing(self) -> tuple[Any, np.ndarray] | None:
        """The unmeasured forcing channel (G, W), or None."""
        return None if self.G is None else (self.G, self.W)

    def reference(self, Y_ref: np.ndarray) -> np.ndarray:
        """y_ref × ``reference_factor`` from the onset, plus ``reference_offset``."""
        if self.reference_factor == 1.0 and self.reference_offset is None:
            return Y_ref
        Y = Y_ref.copy()
        Y[self.onset:] *= self.reference_factor
        if self.reference_offset is not None:
            Y += self.reference_offset[: Y.shape[0]]
        return Y

    def disturbance(self, W: np.ndarray) -> np.ndarray:
        """The scenario's disturbance × ``disturbance_factor`` from the onset."""
        if self.disturbance_factor == 1.0:
            return W
        W = W.copy()
        W[self.onset:] *= self.disturbance_factor
        return W

    def parameters_at(self, k: int, Ts: float) -> dict[str, float] | None:
        """{ramped parameter: θ/θ₀} when step k updates the ramp, else None."""
        return {self.ramp_parameter: self.ramp_scale(k, Ts)} if self.ramp_updates_at(k) else None
