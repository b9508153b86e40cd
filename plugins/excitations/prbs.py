"""``prbs``: pseudo-random binary sequences (maximum-length LFSR sequences), one per input.

Each channel is ±amplitude following an m-sequence of period 2^nbits − 1 (a channel-specific
seeded initial register decorrelates the channels), each bit held for ``hold = ceil(1/band)``
samples: ``band`` is the fraction of the Nyquist frequency the signal's power covers. The
paper's Data Agent pairs PRBS with POD-Galerkin.

The m-sequence is the Fibonacci LFSR of ``scipy.signal.max_len_seq`` with its taps (primitive
polynomials from Xilinx XAPP052), written here because importing ``scipy.signal`` costs
0.6–2 s (it pulls in ``scipy.stats``), a tenth or more of a whole design's time budget; the
tests check that the sequences are scipy's bit for bit.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from pydantic import Field

from aurora_flow.contracts import ExcitationPlugin, ExcitationSignal, PluginParams
from aurora_flow.hookspecs import hookimpl

#: Feedback taps of a maximum-length LFSR per register length (those of scipy.signal.max_len_seq).
MLS_TAPS: dict[int, tuple[int, ...]] = {
    3: (2,), 4: (3,), 5: (3,), 6: (5,), 7: (6,), 8: (7, 6, 1), 9: (5,), 10: (7,), 11: (9,),
    12: (11, 10, 4), 13: (12, 11, 8), 14: (13, 12, 2), 15: (14,), 16: (15, 13, 4), 17: (14,),
    18: (11,), 19: (18, 17, 14), 20: (17,), 21: (19,), 22: (21,), 23: (18,), 24: (23, 22, 17),
}


def max_length_sequence(nbits: int, state: np.ndarray, length: int) -> np.ndarray:
    """``length`` bits (0/1, int8) of the m-sequence of an ``nbits``-bit Fibonacci LFSR from the
    initial register ``state`` (nbits bits, not all zero): bit k is the register cell at k mod
    nbits, then replaced by its XOR with the cells ``tap`` places further on. Period
    2^nbits − 1. Cost: O(length · taps) Python steps."""
    taps = MLS_TAPS[nbits]
    reg = [int(b) & 1 for b in np.asarray(state).ravel()]
    if len(reg) != nbits or not any(reg):
        raise ValueError(f"state must hold {nbits} bits, not all zero")
    seq = np.empty(length, dtype=np.int8)
    idx = 0
    for k in range(length):
        bit = reg[idx]
        seq[k] = bit
        for tap in taps:
            bit ^= reg[(idx + tap) % nbits]
        reg[idx] = bit
        idx = (idx + 1) % nbits
    return seq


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
        hold = max(1, math.ceil(1.0 / params.band))
        n_bits_needed = math.ceil(n_steps / hold) + 1
        nbits = params.nbits or max(3, min(24, math.ceil(math.log2(n_bits_needed + 1))))
        rng = np.random.default_rng(seed)
        U = np.empty((n_steps, n_inputs))
        for j in range(n_inputs):
            state = rng.integers(0, 2, size=nbits)
            if not state.any():
                state[0] = 1
            seq = max_length_sequence(nbits, state, n_bits_needed)
            bits = np.repeat(2.0 * seq - 1.0, hold)[:n_steps]
            U[:, j] = amplitude[j] * bits
        return ExcitationSignal(U, sample_time, f"PRBS, {nbits}-bit LFSR, hold {hold} samples")


@hookimpl
def aurora_excitations() -> list[ExcitationPlugin]:
    return [PRBS()]
