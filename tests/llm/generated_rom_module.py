from typing import ClassVar

import numpy as np
import scipy.sparse as sp
from pydantic import Field

from aurora_flow.algorithms.discretization import zoh
from aurora_flow.algorithms.pod import pod
from aurora_flow.contracts import LinearROM, PluginParams, ROMMethodPlugin
from aurora_flow.hookspecs import hookimpl


class Params(PluginParams):
    energy: float = Field(default=0.995, gt=0.0, le=1.0)


class SnapshotROM(ROMMethodPlugin):
    name: ClassVar[str] = "my_rom"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = Params
    description: ClassVar[str] = "snapshot POD with Galerkin projection (generated)"

    def reduce(self, system, data, params, sample_time):
        Phi = pod(data.train.X, energy=params.energy).basis
        B = system.B.toarray() if sp.issparse(system.B) else np.asarray(system.B, dtype=float)
        Ar = Phi.T @ np.asarray(system.A @ Phi)
        Br = Phi.T @ B
        Cr = np.asarray(system.C @ Phi)
        Er = None if system.E is None else Phi.T @ np.asarray(system.E @ Phi)
        Ad, Bd = zoh(Ar, Br, sample_time, Er)
        return LinearROM(method=self.name, basis=Phi, left_basis=Phi, Ar=Ar, Br=Br, Cr=Cr, Dr=system.dense_D(),
                         Ad=Ad, Bd=Bd, sample_time=sample_time, Er=Er)


@hookimpl
def aurora_rom_methods():
    return [SnapshotROM()]
