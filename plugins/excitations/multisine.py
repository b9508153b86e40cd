"""``multisine``: periodic multisines with Schroeder phases, one band per input (for DMD).

One period spans the whole experiment (K samples, frequency grid f_k = k / (K Ts)). The
excited bins are ``band_low · K/2 ≤ k ≤ band · K/2`` (``band`` as a fraction of the Nyquist
frequency, as for ``prbs``); with m inputs the bins are *zippered* — channel j takes every
m-th bin starting at the j-th — so the channels are orthogonal over a period. Phases are
Schroeder's, φ_k = −π k (k − 1) / F for the F bins of a channel (low crest factor,
Schroeder 1970), each channel circularly shifted by a seeded random number of samples (so
training and validation seeds give different but equally good signals). The signal is
synthesized by one inverse real FFT and scaled to peak |u_j| = amplitude_j.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from pydantic import Field, model_validator

from aurora_flow.contracts import ExcitationPlugin, ExcitationSignal, PluginParams
from aurora_flow.hookspecs import hookimpl


class MultisineParams(PluginParams):
    band: float = Field(default=0.1, gt=0.0, le=1.0, description="upper edge, fraction of the Nyquist frequency")
    band_low: float = Field(default=0.0, ge=0.0, lt=1.0, description="lower edge, fraction of the Nyquist frequency")

    @model_validator(mode="after")
    def _ordered(self) -> MultisineParams:
        if self.band_low >= self.band:
            raise ValueError("band_low must be below band")
        return self


def excited_bins(n_steps: int, band_low: float, band: float) -> np.ndarray:
    """FFT bins k, 1 ≤ k ≤ K/2, with band_low·K/2 ≤ k ≤ band·K/2 (at least one bin)."""
    half = n_steps // 2
    lo = max(1, math.ceil(band_low * half))
    hi = max(lo, min(half, math.floor(band * half)))
    return np.arange(lo, hi + 1)


class Multisine(ExcitationPlugin):
    name: ClassVar[str] = "multisine"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = MultisineParams
    description: ClassVar[str] = "Schroeder-phased periodic multisine, zippered bins per input"
    suits: ClassVar[tuple[str, ...]] = ("dmd",)

    def generate(self, params: PluginParams, n_inputs: int, n_steps: int, sample_time: float, seed: int,
                 amplitude: np.ndarray) -> ExcitationSignal:
        assert isinstance(params, MultisineParams)
        bins = excited_bins(n_steps, params.band_low, params.band)
        rng = np.random.default_rng(seed)
        U = np.empty((n_steps, n_inputs))
        for j in range(n_inputs):
            own = bins[j::n_inputs] if bins.size >= n_inputs else bins
            F = own.size
            idx = np.arange(1, F + 1)
            spectrum = np.zeros(n_steps // 2 + 1, dtype=complex)
            spectrum[own] = np.exp(-1j * math.pi * idx * (idx - 1) / F)
            x = np.fft.irfft(spectrum, n=n_steps)
            x = np.roll(x, int(rng.integers(0, n_steps)))
            U[:, j] = amplitude[j] * x / np.abs(x).max()
        f_lo, f_hi = bins[0] / (n_steps * sample_time), bins[-1] / (n_steps * sample_time)
        return ExcitationSignal(U, sample_time, f"Schroeder multisine, {bins.size} bins, {f_lo:.4g}–{f_hi:.4g} Hz")


@hookimpl
def aurora_excitations() -> list[ExcitationPlugin]:
    return [Multisine()]
