"""``smooth_multisine``: random-phase multisine in a band given in hertz, faded in from zero.

For robots whose trim is held by the input convention (u = 0 holds the nominal pose), an
excitation must start at u = 0 and stay below the structural modes, or it rings the modes a
reduced model deliberately truncates. Rule: on the frequency grid f_k = k/(K Ts) of the
experiment, every bin with ``f_low ≤ f_k ≤ f_high`` (at least the bin nearest the band) is
excited on every channel with unit amplitude and an independent uniform random phase
(Pintelon & Schoukens, *System Identification*, 2012, §2.5: a random-phase multisine), so
channels are uncorrelated in expectation and different seeds give different realizations of
the same spectrum. The sum of cosines is multiplied by a raised-cosine fade-in
w(t) = ½(1 − cos(π t / t_f)) over ``fade_in`` seconds (at most half the experiment), so
u(0) = 0 and u̇ is continuous: no torque or thrust step at the start. Each channel is then
scaled to peak |u_j| = amplitude_j. Zero-mean in every full period of the grid; the signal is
smooth (band-limited to ``f_high``) and open-loop.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from pydantic import Field, model_validator

from aurora_flow.contracts import ExcitationPlugin, ExcitationSignal, PluginParams
from aurora_flow.hookspecs import hookimpl


class SmoothMultisineParams(PluginParams):
    f_low: float = Field(default=0.5, ge=0.0, description="lowest excited frequency [Hz]")
    f_high: float = Field(default=5.0, gt=0.0, description="highest excited frequency [Hz] (below the modes to be truncated)")
    fade_in: float = Field(default=0.2, ge=0.0, description="raised-cosine fade-in from u = 0 [s] (capped at half the run)")

    @model_validator(mode="after")
    def _ordered(self) -> SmoothMultisineParams:
        if self.f_low >= self.f_high:
            raise ValueError("f_low must be below f_high")
        return self


def band_bins(n_steps: int, sample_time: float, f_low: float, f_high: float) -> np.ndarray:
    """Grid bins k (1 ≤ k ≤ K/2) with f_low ≤ k/(K Ts) ≤ f_high; the bin nearest the band if none."""
    half = max(n_steps // 2, 1)
    freqs = np.arange(1, half + 1) / (n_steps * sample_time)
    inside = np.flatnonzero((freqs >= f_low) & (freqs <= f_high)) + 1
    if inside.size:
        return inside
    centre = 0.5 * (f_low + f_high)
    return np.array([np.argmin(np.abs(freqs - centre)) + 1])


def fade_window(n_steps: int, sample_time: float, fade_in: float) -> np.ndarray:
    """w_k = ½(1 − cos(π k / n_f)) for k < n_f = round(fade_in / Ts) (≤ K/2), then 1."""
    n_fade = min(round(fade_in / sample_time), n_steps // 2)
    w = np.ones(n_steps)
    if n_fade > 0:
        w[:n_fade] = 0.5 - 0.5 * np.cos(math.pi * np.arange(n_fade) / n_fade)
    return w


class SmoothMultisine(ExcitationPlugin):
    name: ClassVar[str] = "smooth_multisine"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = SmoothMultisineParams
    description: ClassVar[str] = "random-phase multisine in a band in Hz, faded in from u = 0 (robots)"
    suits: ClassVar[tuple[str, ...]] = ("second_order_galerkin", "nonlinear_pod", "edmdc")

    def generate(self, params: PluginParams, n_inputs: int, n_steps: int, sample_time: float, seed: int,
                 amplitude: np.ndarray) -> ExcitationSignal:
        assert isinstance(params, SmoothMultisineParams)
        bins = band_bins(n_steps, sample_time, params.f_low, params.f_high)
        rng = np.random.default_rng(seed)
        t = np.arange(n_steps) * sample_time
        omega = 2.0 * math.pi * bins / (n_steps * sample_time)
        window = fade_window(n_steps, sample_time, params.fade_in)
        U = np.empty((n_steps, n_inputs))
        for j in range(n_inputs):
            phases = rng.uniform(0.0, 2.0 * math.pi, bins.size)
            x = np.cos(np.outer(t, omega) + phases[None, :]).sum(axis=1) * window
            peak = float(np.abs(x).max())
            U[:, j] = amplitude[j] * x / peak if peak > 0 else 0.0
        f_lo, f_hi = bins[0] / (n_steps * sample_time), bins[-1] / (n_steps * sample_time)
        return ExcitationSignal(U, sample_time, f"random-phase multisine, {bins.size} bins, {f_lo:.4g}–{f_hi:.4g} Hz, "
                                                f"faded in over {min(params.fade_in, 0.5 * n_steps * sample_time):g} s")


@hookimpl
def aurora_excitations() -> list[ExcitationPlugin]:
    return [SmoothMultisine()]
