"""How the stages step and measure a full-order model, whatever its structure.

:func:`stepper` returns a one-step map ``x_{k+1} = Φ(x_k, [u_k; w_k])`` at the sample time:
for a :class:`~aurora_flow.contracts.LinearSystem` the exact ZOH or implicit sparse schemes of
:mod:`aurora_flow.algorithms.simulation` on ``[B, G]``; for a
:class:`~aurora_flow.contracts.NonlinearSystem` its own stepper, with an input-channel
disturbance added to the held input (``w`` enters as ``u + w``). :func:`initial_state` is where
experiments and scenarios start: x = 0 for a linear model, the trim at u = 0 otherwise.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from aurora_flow.algorithms.simulation import make_stepper, stack_inputs
from aurora_flow.contracts import LinearSystem, NonlinearSystem, System

if TYPE_CHECKING:
    from aurora_flow.contracts import Matrix


class InputDisturbed:
    """A nonlinear stepper whose trailing m inputs are a disturbance added to the held input."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.n, self.Ts = inner.n, inner.Ts
        self.m = 2 * inner.m

    def reset(self) -> None:
        self.inner.reset()

    def step(self, x: np.ndarray, uw: np.ndarray) -> np.ndarray:
        m = self.inner.m
        return self.inner.step(x, uw[:m] + uw[m:])


class NominalInterface:
    """A perturbed plant driven through the nominal actuator interface: the controller's u is
    relative to the nominal trim, the model at θ takes inputs relative to its own, so it
    receives u − shift on the first ``shift.size`` channels (its ``trim_shift()``)."""

    def __init__(self, inner: Any, shift: np.ndarray) -> None:
        self.inner, self.shift = inner, np.asarray(shift, dtype=float)
        self.n, self.m, self.Ts = inner.n, inner.m, inner.Ts

    def reset(self) -> None:
        self.inner.reset()

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        v = np.array(u, dtype=float)
        v[:self.shift.size] -= self.shift
        return self.inner.step(x, v)


def scenario_stepper(system: System, sample_time: float, method: str = "auto",
                     disturbance: Matrix | str | None = None) -> Any:
    """:func:`stepper` of a scenario's plant, possibly perturbed: a model whose input is relative
    to its own trim (``trim_shift()``: arms, quadrotor) is driven through the nominal interface
    (:class:`NominalInterface`), so a parameter change also moves the trim the controller must
    supply. Experiments on the model at θ (identification) use :func:`stepper` and start from its
    own trim."""
    inner = stepper(system, sample_time, method, disturbance)
    shift = trim_shift(system)
    return inner if shift is None else NominalInterface(inner, shift)


def trim_shift(system: System) -> np.ndarray | None:
    """The input that holds ``system``'s trim in the nominal input coordinates, when its input is
    relative to its own trim and that differs from the nominal one (``trim_shift()`` of the arms
    and the quadrotor at θ ≠ θ₀); None otherwise."""
    shift = getattr(system, "trim_shift", None)
    if shift is None:
        return None
    s = np.asarray(shift(), dtype=float)
    return s if np.any(s) else None


def stepper(system: System, sample_time: float, method: str = "auto", disturbance: Matrix | str | None = None) -> Any:
    """The one-step map of ``system`` (see module docstring). ``disturbance``: a linear model's
    channel G (N×q), or ``"input"`` for a nonlinear model's input channel."""
    if isinstance(system, LinearSystem):
        if isinstance(disturbance, str):
            raise ValueError("a linear model takes its disturbance channel as a matrix")
        return make_stepper(system.A, stack_inputs(system.B, disturbance), sample_time, E=system.E, method=method)
    if isinstance(system, NonlinearSystem):
        inner = system.stepper(sample_time, method)
        if disturbance is None:
            return inner
        if not (isinstance(disturbance, str) and disturbance == "input"):
            raise ValueError(f"system {system.metadata.name!r} is nonlinear: only the input channel can carry a "
                             "disturbance (disturbance.channel: input)")
        return InputDisturbed(inner)
    raise TypeError(f"{type(system).__name__} is neither a LinearSystem nor a NonlinearSystem")


def initial_state(system: System) -> np.ndarray:
    """x₀ of experiments and scenarios: 0 for a linear model, the trim at u = 0 otherwise."""
    if isinstance(system, NonlinearSystem):
        return np.asarray(system.equilibrium(np.zeros(system.m)), dtype=float)
    return np.zeros(system.n)
