"""A scenario's parameter change, from t = 0 or mid-run (paper Sec. 5, the online C2 event: "a
+20 % mass change at t = 15 s").

``perturbation: {mass: 1.2}`` perturbs the plant for the whole run. Two reserved keys make the
change arrive during the run: ``at`` (seconds) switches θ = s·θ₀ on at that time (a step), and
``ramp`` (seconds, with ``at``, default 0) moves it linearly, θ(t)/θ₀ = 1 + (s − 1)·min(1, (t − at)/T_r),
from ``at`` to ``at + ramp``. The ramp is applied in :data:`RAMP_UPDATES` equal operator updates
(a linear plant refactors its stepper at each one), the last of them exactly at s.

:class:`ScheduledChange` is a plant modifier of the scenario runner
(:class:`~aurora_flow.stages.runner.PlantModifier`); :class:`Combined` applies it together with a
fault trial's plan.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

#: keys of a scenario's ``perturbation`` that say when the change arrives, not which parameter
TIMING_KEYS = ("at", "ramp")
#: operator updates over a ramp
RAMP_UPDATES = 100


def parameter_scales(perturbation: Mapping[str, float] | None) -> dict[str, float]:
    """The parameter scales s of a scenario's ``perturbation``, without its timing keys."""
    return {k: float(v) for k, v in (perturbation or {}).items() if k not in TIMING_KEYS}


def is_mid_run(perturbation: Mapping[str, float] | None) -> bool:
    """Whether the change arrives during the run (``at`` given) rather than from t = 0."""
    return (perturbation or {}).get("at") is not None


@dataclass(frozen=True)
class ScheduledChange:
    """θ = s·θ₀ switched on at step ``onset`` (``ramp_steps`` 0) or ramped linearly over
    ``ramp_steps`` steps in updates every ``every`` steps (module docstring)."""

    scales: Mapping[str, float]
    onset: int
    ramp_steps: int = 0
    every: int = 1

    @classmethod
    def from_perturbation(cls, perturbation: Mapping[str, float], Ts: float) -> ScheduledChange:
        onset = int(round(float(perturbation["at"]) / Ts))
        ramp_steps = int(round(float(perturbation.get("ramp") or 0.0) / Ts))
        every = max(1, math.ceil(ramp_steps / RAMP_UPDATES)) if ramp_steps else 1
        return cls(parameter_scales(perturbation), onset, ramp_steps, every)

    @property
    def end(self) -> int:
        """The step from which θ = s·θ₀ holds."""
        return self.onset + self.ramp_steps

    def fraction(self, k: int) -> float:
        """How much of the change is in force at step k: 0 before the onset, 1 from :attr:`end`."""
        if k < self.onset:
            return 0.0
        if k >= self.end:
            return 1.0
        return ((k - self.onset) // self.every) * self.every / self.ramp_steps

    def scales_at(self, k: int) -> dict[str, float]:
        """θ/θ₀ per changed parameter in force at step k."""
        f = self.fraction(k)
        return {name: 1.0 + (s - 1.0) * f for name, s in self.scales.items()}

    def _updates_at(self, k: int) -> bool:
        if k < self.onset or k > self.end:
            return False
        return k == self.end or (k - self.onset) % self.every == 0

    # the runner's plant-modifier protocol
    def forcing(self) -> tuple[Any, np.ndarray] | None:
        return None

    def reference(self, Y_ref: np.ndarray) -> np.ndarray:
        return Y_ref

    def disturbance(self, W: np.ndarray) -> np.ndarray:
        return W

    def parameters_at(self, k: int, Ts: float) -> dict[str, float] | None:
        """{parameter: θ/θ₀} when step k moves the plant, else None."""
        return self.scales_at(k) if self._updates_at(k) else None


class Combined:
    """A scheduled change and a fault plan applied to one run: the fault's forcing, reference and
    disturbance factors, and the parameter moves of both (each names its own parameters)."""

    def __init__(self, change: ScheduledChange, fault: Any) -> None:
        self.change, self.fault = change, fault

    def forcing(self) -> tuple[Any, np.ndarray] | None:
        return self.fault.forcing()

    def reference(self, Y_ref: np.ndarray) -> np.ndarray:
        return self.fault.reference(Y_ref)

    def disturbance(self, W: np.ndarray) -> np.ndarray:
        return self.fault.disturbance(W)

    def parameters_at(self, k: int, Ts: float) -> dict[str, float] | None:
        moved = [s for s in (self.change.parameters_at(k, Ts), self.fault.parameters_at(k, Ts)) if s]
        return {name: v for scales in moved for name, v in scales.items()} if moved else None


def combine(change: ScheduledChange | None, modifier: Any) -> Any:
    """The modifier a run applies: the scenario's scheduled change, the given one, or both."""
    if change is None:
        return modifier
    return change if modifier is None else Combined(change, modifier)
