"""``sindy``: sparse identification (STLSQ with control inputs; Brunton, Proctor & Kutz 2016) of
the reduced dynamics on POD coordinates.

1. POD basis Φ of the training snapshots at the energy criterion (default ≥ 99.5 %) or a fixed
   order (:func:`aurora_flow.algorithms.pod.pod`), coordinates r_k = Φᵀ x_k.
2. :func:`aurora_flow.algorithms.sindy.sindy_fit` on (r_k, u_k) with a polynomial library of
   ``degree`` in [r; u]: continuous time on centred finite differences (``finite_difference``,
   default; paired with the interval-mean ZOH input (u_{k−1} + u_k)/2, see
   :func:`zoh_midpoint_inputs`) or discrete time ``r_{k+1} = Θ(r_k, u_k) Ξ`` (``discrete``,
   exact for ZOH data).
3. The linear model is the Jacobian at (r, u) = (0, 0) (``SINDyModel.linearize``):
   continuous (Ar, Br) → Ad, Bd by the block-exponential ZOH; discrete (Ad, Bd) → (Ar, Br) by
   the principal matrix logarithm when real (else Ar is 0×0 and the ROM stage works in
   discrete time). For ``degree = 1`` (and no bias) this *is* the identified model.

Degree ≥ 2 identifies a nonlinear ROM. Controllers need a linear model for now, so the ROM's
matrices are the linearization at 0 and the nonlinear model travels in ``info`` as plain data —
``sindy_coefficients`` Ξ (p × r), ``sindy_features`` (names), ``sindy_degree``,
``sindy_time``, ``sindy_include_bias`` — rebuilt by :func:`nonlinear_model` (the hook the
nonlinear work, POD-DEIM / NMPC, will use). ``info['nonlinear']`` says whether any term of
degree ≥ 2 (or a bias) survived the thresholding.

Threshold: ``threshold`` is relative by default — λ = threshold · max|Ξ_LS| of the plain
least-squares fit on the same library (coordinates and inputs have arbitrary scales, so an
absolute λ would not transfer between systems); ``threshold_scale="absolute"`` uses it as is
(pysindy's meaning).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field

from aurora_flow.algorithms.discretization import zoh, zoh_inverse
from aurora_flow.algorithms.pod import pod
from aurora_flow.algorithms.sindy import SINDyModel, sindy_fit
from aurora_flow.contracts import Dataset, LinearROM, LinearSystem, PluginParams, ROMMethodPlugin
from aurora_flow.hookspecs import hookimpl


class SINDyParams(PluginParams):
    energy: float = Field(default=0.995, gt=0.0, le=1.0, description="POD energy criterion")
    order: int | None = Field(default=None, ge=1, description="fixed POD order (overrides energy)")
    max_order: int | None = Field(default=None, ge=1, description="cap on the POD order")
    degree: int = Field(default=1, ge=1, le=3, description="polynomial library degree in [r; u]")
    include_bias: bool = Field(default=False, description="constant term in the library")
    threshold: float = Field(default=1e-4, ge=0.0, description="STLSQ sparsity threshold λ")
    threshold_scale: Literal["relative", "absolute"] = Field(
        default="relative", description="relative: λ·max|Ξ_LS|; absolute: λ as is")
    alpha: float = Field(default=0.0, ge=0.0, description="ridge weight of STLSQ")
    derivative: Literal["finite_difference", "discrete"] = Field(
        default="finite_difference", description="continuous fit on centred differences, or discrete r_{k+1} fit")


def zoh_midpoint_inputs(U: np.ndarray) -> np.ndarray:
    """Inputs aligned with the centred difference of ZOH data: (K+1, m) from U (K, m).

    (r_{k+1} − r_{k−1})/(2Ts) is the mean of ṙ over [t_{k−1}, t_{k+1}], where a zero-order-held
    input averages (u_{k−1} + u_k)/2; the one-sided end differences see u_0 and u_{K−1}.
    Pairing the difference with u_k instead biases every jump of a PRBS by B·Δu/2.
    """
    out = np.empty((U.shape[0] + 1, U.shape[1]))
    out[0], out[-1] = U[0], U[-1]
    out[1:-1] = 0.5 * (U[:-1] + U[1:])
    return out


def nonlinear_model(info: Mapping[str, Any], sample_time: float) -> SINDyModel:
    """The identified (possibly nonlinear) SINDy model from a ``sindy`` ROM's ``info``."""
    Xi = np.asarray(info["sindy_coefficients"], dtype=float)
    return SINDyModel(
        coefficients=Xi, feature_names=list(info["sindy_features"]), degree=int(info["sindy_degree"]),
        include_bias=bool(info["sindy_include_bias"]), n_states=Xi.shape[1], n_inputs=int(info["sindy_inputs"]),
        Ts=float(sample_time), time=info["sindy_time"],
    )


class SINDy(ROMMethodPlugin):
    name: ClassVar[str] = "sindy"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = SINDyParams
    description: ClassVar[str] = "SINDy (STLSQ with inputs) of the dynamics of POD coordinates"
    preferred_excitation: ClassVar[str] = "prbs"

    def reduce(self, system: LinearSystem, data: Dataset, params: PluginParams, sample_time: float) -> LinearROM:
        assert isinstance(params, SINDyParams)
        X, U = data.train.X, data.train.U
        if X.shape[1] != U.shape[0] + 1:
            raise ValueError(
                f"sindy needs consecutive snapshots, but the training states were subsampled to {X.shape[1]} of "
                f"{U.shape[0] + 1} samples; raise data.max_snapshots to at least {U.shape[0] + 1}"
            )
        if not np.isclose(sample_time, data.sample_time):
            raise ValueError(f"sindy identifies at the data's sample time {data.sample_time}, not {sample_time}")
        basis_result = pod(X, energy=params.energy, order=params.order, max_rank=params.max_order)
        Phi = basis_result.basis
        R = (Phi.T @ X).T  # (K+1, r)
        U_fit = np.vstack([U, U[-1:]])  # u_k at every sample (held over the last one)
        if params.derivative == "finite_difference":
            U_fit = zoh_midpoint_inputs(U)
        fit = dict(degree=params.degree, derivative=params.derivative, alpha=params.alpha,
                   include_bias=params.include_bias)
        threshold = params.threshold
        if params.threshold_scale == "relative" and threshold > 0:
            ls = sindy_fit(R, U_fit, sample_time, threshold=0.0, **fit)
            threshold *= float(np.max(np.abs(ls.coefficients)))
        model = sindy_fit(R, U_fit, sample_time, threshold=threshold, **fit)
        J_x, J_u = model.linearize()
        m = U.shape[1]
        if model.time == "continuous":
            Ar, Br = J_x, J_u
            Ad, Bd = zoh(Ar, Br, sample_time)
        else:
            Ad, Bd = J_x, J_u
            continuous = zoh_inverse(Ad, Bd, sample_time)
            Ar, Br = continuous if continuous is not None else (np.zeros((0, 0)), np.zeros((0, m)))
        r = Phi.shape[1]
        linear_rows = slice(1 if params.include_bias else 0, (1 if params.include_bias else 0) + r + m)
        others = np.delete(model.coefficients, np.arange(model.coefficients.shape[0])[linear_rows], axis=0)
        return LinearROM(
            method=self.name, basis=Phi, left_basis=Phi, Ar=Ar, Br=Br, Cr=np.asarray(system.C @ Phi),
            Dr=system.dense_D(), Ad=Ad, Bd=Bd, sample_time=sample_time, Er=None,
            info={
                "energy": basis_result.energy_captured,
                "nonlinear": bool(np.any(others != 0.0)),
                "sindy_coefficients": model.coefficients,
                "sindy_features": list(model.feature_names),
                "sindy_degree": model.degree,
                "sindy_include_bias": model.include_bias,
                "sindy_inputs": model.n_inputs,
                "sindy_time": model.time,
                "sindy_threshold": threshold,
                "active_terms": int(np.count_nonzero(model.coefficients)),
            },
        )


@hookimpl
def aurora_rom_methods() -> list[ROMMethodPlugin]:
    return [SINDy()]
