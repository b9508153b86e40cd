"""``dmdc``: dynamic mode decomposition with control (Proctor, Brunton & Kutz 2016) on the
training snapshots, for Koopman-linearizable dynamics.

Exact DMDc (:func:`aurora_flow.algorithms.dmd.dmdc`): ``Ω = [X; U]`` and ``X'`` truncated by the
energy criterion (or fixed ranks), reduced model ``r_{k+1} = Ã r_k + B̃ u_k`` in the
coordinates of Û (leading left singular vectors of X'), so

- ``Ad = Ã``, ``Bd = B̃`` directly (discrete time, the data's sample time), ``Cr = C Û``,
  ``Dr = D``; ``basis = left_basis = Û`` (orthonormal: r = Ûᵀ x, x ≈ Û r);
- the continuous ``Ar, Br`` are the ZOH preimage, the principal matrix logarithm of
  ``[[Ad, Bd], [0, I]]`` (:func:`aurora_flow.algorithms.discretization.zoh_inverse`), when it
  is real — no eigenvalue of Ad on the closed negative real axis; otherwise ``Ar`` is an empty
  0×0 array (``Br`` 0×m) and the ROM stage uses the discrete frequency response and maps
  the poles back by log(λ)/Ts (``info['continuous_equivalent']`` says which).

The data must be consecutive samples: a training set subsampled by the data stage
(``max_snapshots``) is refused with the reason, and so is a nonlinear model whose trim is not
x = 0 (the model has no offset term). ``info['energy']`` is the fraction of
‖X'‖²_F captured by Û (checked against ``energy_min`` by the ROM stage).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from pydantic import Field

from aurora_flow.algorithms.discretization import zoh_inverse
from aurora_flow.algorithms.dmd import dmdc
from aurora_flow.contracts import Dataset, LinearROM, LinearSystem, NonlinearSystem, PluginParams, ROMMethodPlugin
from aurora_flow.hookspecs import hookimpl


class DMDcParams(PluginParams):
    energy: float = Field(default=0.9999, gt=0.0, le=1.0, description="energy criterion of both truncations")
    order: int | None = Field(default=None, ge=1, description="fixed rank p of Ω = [X; U]")
    output_order: int | None = Field(default=None, ge=1, description="fixed rank r of X' (the ROM order)")


def training_pairs(data: Dataset) -> tuple[np.ndarray, np.ndarray]:
    """(X (N × (K+1)), U (m × K)) of the training experiment; ValueError when X was subsampled."""
    X, U = data.train.X, data.train.U
    if X.shape[1] != U.shape[0] + 1:
        raise ValueError(
            f"dmdc needs consecutive snapshots, but the training states were subsampled to {X.shape[1]} of "
            f"{U.shape[0] + 1} samples; raise data.max_snapshots to at least {U.shape[0] + 1}"
        )
    return X, U.T


class DMDc(ROMMethodPlugin):
    name: ClassVar[str] = "dmdc"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = DMDcParams
    description: ClassVar[str] = "DMD with control (exact DMDc, energy truncation), discrete-time ROM"
    preferred_excitation: ClassVar[str] = "multisine"
    consecutive_snapshots: ClassVar[bool] = True

    def reduce(self, system: LinearSystem, data: Dataset, params: PluginParams, sample_time: float) -> LinearROM:
        assert isinstance(params, DMDcParams)
        if not np.isclose(sample_time, data.sample_time):
            raise ValueError(f"dmdc identifies at the data's sample time {data.sample_time}, not {sample_time}")
        if isinstance(system, NonlinearSystem) and np.any(system.equilibrium(np.zeros(system.m))):
            raise ValueError(f"dmdc identifies x_{{k+1}} = A x_k + B u_k with no offset, but the trim of "
                             f"{system.metadata.name!r} is not x = 0; use edmdc (lifted, with its offset)")
        X, U = training_pairs(data)
        res = dmdc(X, U, energy=params.energy, order=params.order, output_order=params.output_order)
        basis = res.basis
        m = res.Br_d.shape[1]
        continuous = zoh_inverse(res.Ar_d, res.Br_d, sample_time)
        Ar, Br = continuous if continuous is not None else (np.zeros((0, 0)), np.zeros((0, m)))
        X1 = X[:, 1:]
        energy = float(np.sum((basis.T @ X1) ** 2) / np.sum(X1**2))
        return LinearROM(
            method=self.name, basis=basis, left_basis=basis, Ar=Ar, Br=Br, Cr=np.asarray(system.C @ basis),
            Dr=system.dense_D() if isinstance(system, LinearSystem) else np.zeros((system.p, m)), Ad=res.Ar_d, Bd=res.Br_d, sample_time=sample_time, Er=None,
            info={
                "energy": energy,
                "omega_rank": res.order,
                "output_order": res.output_order,
                "continuous_equivalent": continuous is not None,
                "eigenvalue_magnitudes": np.sort(np.abs(res.eigenvalues))[::-1],
            },
        )


@hookimpl
def aurora_rom_methods() -> list[ROMMethodPlugin]:
    return [DMDc()]
