"""``step`` and ``impulse`` excitations (for balanced truncation and response-based methods).

Both apply ``amplitude_j`` on input j from ``delay`` seconds on. ``mode: simultaneous``
drives all inputs at once; ``mode: sequential`` splits the experiment into m equal segments
and drives input j alone in segment j (so each column of the response is seen separately).
The seed only draws the signs (±1 per input) when ``random_sign`` is set; otherwise the
signal is deterministic.

- ``step``: u_j = ±amplitude_j for ``duration`` seconds (default: to the end of its segment).
- ``impulse``: a discrete pulse u_j = ±amplitude_j over ``width`` samples — with ZOH this is
  the impulse of area amplitude_j · width · Ts.
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from aurora_flow.contracts import ExcitationPlugin, ExcitationSignal, PluginParams
from aurora_flow.hookspecs import hookimpl


class StepParams(PluginParams):
    delay: float = Field(default=0.0, ge=0.0, description="seconds before the step (within each segment)")
    duration: float | None = Field(default=None, gt=0.0, description="seconds the step stays on; default: to the end")
    mode: Literal["simultaneous", "sequential"] = "simultaneous"
    random_sign: bool = False


class ImpulseParams(PluginParams):
    delay: float = Field(default=0.0, ge=0.0, description="seconds before the pulse (within each segment)")
    width: int = Field(default=1, ge=1, description="pulse length in samples")
    mode: Literal["simultaneous", "sequential"] = "simultaneous"
    random_sign: bool = False


def _segments(n_inputs: int, n_steps: int, mode: str) -> list[tuple[int, int]]:
    """(start, stop) sample range in which input j is driven."""
    if mode == "simultaneous":
        return [(0, n_steps)] * n_inputs
    edges = np.linspace(0, n_steps, n_inputs + 1).round().astype(int)
    return [(int(edges[j]), int(edges[j + 1])) for j in range(n_inputs)]


def _signs(n_inputs: int, seed: int, random_sign: bool) -> np.ndarray:
    if not random_sign:
        return np.ones(n_inputs)
    return np.random.default_rng(seed).choice([-1.0, 1.0], size=n_inputs)


def _pulses(n_inputs: int, n_steps: int, Ts: float, seed: int, amplitude: np.ndarray, delay: float,
            length: int | None, mode: str, random_sign: bool) -> np.ndarray:
    U = np.zeros((n_steps, n_inputs))
    signs = _signs(n_inputs, seed, random_sign)
    for j, (start, stop) in enumerate(_segments(n_inputs, n_steps, mode)):
        on = start + int(round(delay / Ts))
        off = stop if length is None else min(stop, on + length)
        U[on:off, j] = signs[j] * amplitude[j]
    return U


class Step(ExcitationPlugin):
    name: ClassVar[str] = "step"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = StepParams
    description: ClassVar[str] = "step input(s), simultaneous or one input per segment"
    suits: ClassVar[tuple[str, ...]] = ("balanced_truncation",)
    randomized: ClassVar[bool] = False  # the seed only draws signs, and only with random_sign

    def generate(self, params: PluginParams, n_inputs: int, n_steps: int, sample_time: float, seed: int,
                 amplitude: np.ndarray) -> ExcitationSignal:
        assert isinstance(params, StepParams)
        length = None if params.duration is None else max(1, math.ceil(params.duration / sample_time))
        U = _pulses(n_inputs, n_steps, sample_time, seed, amplitude, params.delay, length, params.mode,
                    params.random_sign)
        return ExcitationSignal(U, sample_time, f"{params.mode} step, delay {params.delay:g} s")


class Impulse(ExcitationPlugin):
    name: ClassVar[str] = "impulse"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = ImpulseParams
    description: ClassVar[str] = "discrete pulse(s) of a few samples, simultaneous or one input per segment"
    suits: ClassVar[tuple[str, ...]] = ("balanced_truncation",)
    randomized: ClassVar[bool] = False  # the seed only draws signs, and only with random_sign

    def generate(self, params: PluginParams, n_inputs: int, n_steps: int, sample_time: float, seed: int,
                 amplitude: np.ndarray) -> ExcitationSignal:
        assert isinstance(params, ImpulseParams)
        U = _pulses(n_inputs, n_steps, sample_time, seed, amplitude, params.delay, params.width, params.mode,
                    params.random_sign)
        return ExcitationSignal(U, sample_time, f"{params.mode} impulse, {params.width} sample(s)")


@hookimpl
def aurora_excitations() -> list[ExcitationPlugin]:
    return [Step(), Impulse()]
