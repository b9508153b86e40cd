"""``prbs``: pseudo-random binary sequences (maximum-length LFSR sequences), one per input.

Each channel is ±amplitude following ``scipy.signal.max_len_seq`` (an m-sequence of
period 2^nbits − 1, with a channel-specific seeded initial register so channels are
decorrelated), each bit held for ``hold = ceil(1/band)`` samples: ``band`` is the fraction
of the Nyquist frequency the signal's power covers. The paper's Data Agent pairs PRBS with
POD-Galerkin.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from pydantic import Field

from aurora_flow.contracts import ExcitationPlugin, ExcitationSignal, PluginParams
from aurora_flow.hookspecs import hookimpl


class PRBSParams(PluginParams):
    band: float = Field(default=0.1, gt=0.0, le=1.0, description="fraction of the Nyquist band excited")
    nbits: int | None = Field(default=None, ge=3, le=24, description="LFSR length; default: just enough to not repeat")


class PRBS(ExcitationPlugin):
    name: ClassVar[str] = "prbs"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = PRBSParams
    description: ClassVar[str] = "maximum-length pseudo-random binary sequence per input"
    suits: ClassVar[tuple[str, ...]] = ("pod_galerkin", "sindy")

    def generate(self, params: PluginParams, n_inputs: int, n_steps: int, sample_time: float, seed: int,
                 amplitude: np.ndarray) -> ExcitationSignal:
        assert isinstance(params, PRBSParams)
        from scipy.signal import max_len_seq  # scipy.signal costs 0.6 s to import: not at plugin discovery

        hold = max(1, math.ceil(1.0 / params.band))
        n_bits_needed = math.ceil(n_steps / hold) + 1
        nbits = params.nbits or max(3, min(24, math.ceil(math.log2(n_bits_needed + 1))))
        rng = np.random.default_rng(seed)
        U = np.empty((n_steps, n_inputs))
        for j in range(n_inputs):
            state = rng.integers(0, 2, size=nbits)
            if not state.any():
                state[0] = 1
            seq, _ = max_len_seq(nbits, state=state, length=n_bits_needed)
            bits = np.repeat(2.0 * seq - 1.0, hold)[:n_steps]
            U[:, j] = amplitude[j] * bits
        return ExcitationSignal(U, sample_time, f"PRBS, {nbits}-bit LFSR, hold {hold} samples")


@hookimpl
def aurora_excitations() -> list[ExcitationPlugin]:
    return [PRBS()]
