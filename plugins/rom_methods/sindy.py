"""``sindy``: sparse identification (STLSQ with control inputs; Brunton, Proctor & Kutz 2016) of
the reduced dynamics on POD coordinates.

1. POD basis Φ of the training snapshots at the energy criterion (default ≥ 99.5 %) or a fixed
   order (:func:`aurora_flow.algorithms.pod.pod`), coordinates r_k = Φᵀ x_k.
2. :func:`aurora_flow.algorithms.sindy.sindy_fit` on (r_k, u_k) with a polynomial library of
   ``degree`` in [r; u]: continuous time on centred finite differences (``finite_difference``,
   default; paired with the interval-mean ZOH input (u_{k−1} + u_k)/2, see
   :func:`zoh_midpoint_inputs`) or discrete time ``r_{k+1} = Θ(r_k, u_k) Ξ`` (``discrete``,
   exact for ZOH data).
3. ``model: linear`` (default) returns the Jacobian at (r, u) = (0, 0) as a :class:`LinearROM`
   (``SINDyModel.linearize``): continuous (Ar, Br) → Ad, Bd by the block-exponential ZOH;
   discrete (Ad, Bd) → (Ar, Br) by the principal matrix logarithm when real (else Ar is 0×0
   and the ROM stage works in discrete time). For ``degree = 1`` (and no bias) this *is* the
   identified model. ``model: nonlinear`` (degree ≥ 2) returns the identified model itself,
   a :class:`SINDyROM`: ṙ = c + A r + B u + Σ_{d≥2} W_d μ_d(z), z = [r; u], μ_d the retained
   degree-d monomials, stepped by RK4 with the fewest substeps keeping dt·ρ(A) ≤ 2.5 (as
   ``pod_deim``; A is the Jacobian at 0), or the identified discrete map. A monomial is a
   product of selected coordinates, Π_k (S_k z) with 0/1 selectors S_k, written with matrix
   products and ``*`` only, so ``step`` evaluates on arrays and on CasADi symbols alike and a
   nonlinear MPC optimizes the model that is validated.

Either way ``info`` carries the identified model as plain data — ``sindy_coefficients`` Ξ
(p × r), ``sindy_features`` (names), ``sindy_degree``, ``sindy_time``, ``sindy_include_bias``,
``sindy_inputs`` — rebuilt by :func:`nonlinear_model`; ``info['nonlinear']`` says whether any
term of degree ≥ 2 (or a bias) survived the thresholding.

Threshold: ``threshold`` is relative by default — λ = threshold · max|Ξ_LS| of the plain
least-squares fit on the same library (coordinates and inputs have arbitrary scales, so an
absolute λ would not transfer between systems); ``threshold_scale="absolute"`` uses it as is
(pysindy's meaning).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from aurora_flow.algorithms.discretization import zoh, zoh_inverse
from aurora_flow.algorithms.integrators import rk4, rk4_substeps, step_jacobians
from aurora_flow.algorithms.pod import pod
from aurora_flow.algorithms.sindy import SINDyModel, monomials, sindy_fit
from aurora_flow.contracts import Dataset, LinearROM, LinearSystem, PluginParams, ROMMethodPlugin, System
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
    model: Literal["linear", "nonlinear"] = Field(
        default="linear", description="linear: the LinearROM at (0, 0); nonlinear: the identified model (degree ≥ 2)")

    @model_validator(mode="after")
    def _nonlinear_needs_degree(self) -> SINDyParams:
        if self.model == "nonlinear" and self.degree < 2:
            raise ValueError("model: nonlinear needs degree ≥ 2 (degree 1 identifies a linear model)")
        return self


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


@dataclass(frozen=True, eq=False)
class Monomials:
    """The retained monomials of one degree d ≥ 2 of z = [r; u] and their coefficients:
    ``W · Π_k (S_k^r r + S_k^u u)``, the product elementwise over the q monomials.

    ``factors`` holds d pairs (S_k^r (q, n), S_k^u (q, m)), 0/1 rows selecting the k-th factor
    of each monomial; ``weights`` W is (n, q). Cost of an evaluation O(d q (n + m) + n q).
    """

    factors: tuple[tuple[np.ndarray, np.ndarray], ...]
    weights: np.ndarray

    def __call__(self, r: Any, u: Any) -> Any:
        """W Π_k (S_k z): arrays (n,), (m,) → (n,); CasADi symbols (n, 1), (m, 1) → (n, 1)."""
        (Sr, Su), *rest = self.factors
        product = Sr @ r + Su @ u
        for Sr, Su in rest:
            product = product * (Sr @ r + Su @ u)
        return self.weights @ product

    def jacobian(self, r: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(∂/∂r (n, n), ∂/∂u (n, m)) at numeric (r, u): W Σ_k diag(Π_{j≠k} S_j z) S_k."""
        values = [Sr @ r + Su @ u for Sr, Su in self.factors]
        d_r, d_u = 0.0, 0.0
        for k, (Sr, Su) in enumerate(self.factors):
            others = np.prod([v for j, v in enumerate(values) if j != k], axis=0)[:, None]
            d_r, d_u = d_r + others * Sr, d_u + others * Su
        return self.weights @ d_r, self.weights @ d_u


def polynomial_terms(model: SINDyModel) -> tuple[np.ndarray | None, np.ndarray, np.ndarray, tuple[Monomials, ...]]:
    """Split ṙ = Θ(r, u) Ξ into (c, A, B, terms): the bias c (n,) or None without a bias
    column, the degree-1 coefficients A (n, n), B (n, m), and one :class:`Monomials` per
    degree ≥ 2 with the library columns that have a non-zero coefficient. Cost O(p (n + m) d)."""
    n, m = model.n_states, model.n_inputs
    library = monomials(n + m, model.degree, model.include_bias)
    Xi = model.coefficients
    bias = Xi[0].copy() if model.include_bias else None
    A, B = model.linearize()
    terms = []
    for degree in range(2, model.degree + 1):
        columns = [j for j, term in enumerate(library) if len(term) == degree and np.any(Xi[j] != 0.0)]
        if not columns:
            continue
        selectors = np.zeros((degree, len(columns), n + m))
        for row, j in enumerate(columns):
            for k, variable in enumerate(library[j]):
                selectors[k, row, variable] = 1.0
        terms.append(Monomials(tuple((S[:, :n], S[:, n:]) for S in selectors), Xi[columns].T.copy()))
    return bias, A, B, tuple(terms)


@dataclass(frozen=True, eq=False)
class SINDyROM:
    """The identified polynomial SINDy model on POD coordinates (see module docstring);
    implements :class:`~aurora_flow.contracts.ReducedModel`.

    ``time`` "continuous": :meth:`rhs` is ṙ and :meth:`step` RK4 over the sample time in
    ``substeps``; "discrete": :meth:`rhs` is r_{k+1} and :meth:`step` is that map.
    """

    method: str
    basis: np.ndarray
    left_basis: np.ndarray
    A: np.ndarray
    B: np.ndarray
    bias: np.ndarray | None
    terms: tuple[Monomials, ...]
    Cr: np.ndarray
    Dr: np.ndarray
    sample_time: float
    time: Literal["continuous", "discrete"]
    substeps: int
    info: Mapping[str, Any] = field(default_factory=dict)

    @property
    def order(self) -> int:
        return int(self.A.shape[0])

    def rhs(self, r: Any, u: Any) -> Any:
        """Θ(r, u) Ξ = c + A r + B u + Σ_d W_d Π_k (S_k z): ṙ, or r_{k+1} for a discrete model.
        Arrays (r,), (m,) or CasADi symbols (r, 1), (m, 1). Cost O(Σ_d d q_d (r + m))."""
        out = self.A @ r + self.B @ u
        if self.bias is not None:
            out = out + self.bias.reshape(out.shape)
        for term in self.terms:
            out = out + term(r, u)
        return out

    def step(self, r: Any, u: Any) -> Any:
        """r_{k+1} with u held over the sample time (RK4 substeps, or the discrete map)."""
        if self.time == "discrete":
            return self.rhs(r, u)
        return rk4(self.rhs, r, u, self.sample_time, self.substeps)

    def output(self, r: Any) -> Any:
        return self.Cr @ r

    def project(self, x: np.ndarray) -> np.ndarray:
        return self.left_basis.T @ x

    def lift(self, r: np.ndarray) -> np.ndarray:
        return self.basis @ r

    def jacobian(self, r: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(∂rhs/∂r (r, r), ∂rhs/∂u (r, m)) at (r, u), exact for the polynomial."""
        J_r, J_u = self.A.copy(), self.B.copy()
        for term in self.terms:
            d_r, d_u = term.jacobian(r, u)
            J_r, J_u = J_r + d_r, J_u + d_u
        return J_r, J_u

    def linearize(self, r0: np.ndarray, u0: np.ndarray) -> LinearROM:
        """The LinearROM at (r0, u0). Continuous: Ar, Br the exact Jacobians of ṙ, Ad, Bd those of
        :meth:`step` by central differences (error O(h²), h = 1e-6·max(1, ‖r0‖)). Discrete:
        Ad, Bd the exact Jacobians of the map, (Ar, Br) its ZOH preimage when real (else 0×0).
        Cost O(r + m) steps."""
        r0, u0 = np.asarray(r0, dtype=float), np.asarray(u0, dtype=float)
        J_r, J_u = self.jacobian(r0, u0)
        if self.time == "discrete":
            Ad, Bd = J_r, J_u
            continuous = zoh_inverse(Ad, Bd, self.sample_time)
            Ar, Br = continuous if continuous is not None else (np.zeros((0, 0)), np.zeros((0, u0.size)))
        else:
            Ar, Br = J_r, J_u
            Ad, Bd = step_jacobians(self.step, r0, u0)
        return LinearROM(method=f"{self.method} (linearized)", basis=self.basis, left_basis=self.left_basis,
                         Ar=Ar, Br=Br, Cr=self.Cr, Dr=self.Dr, Ad=Ad, Bd=Bd, sample_time=self.sample_time,
                         info={"operating_point": {"r": r0.tolist(), "u": u0.tolist()}})


class SINDy(ROMMethodPlugin):
    name: ClassVar[str] = "sindy"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = SINDyParams
    description: ClassVar[str] = "SINDy (STLSQ with inputs) of the dynamics of POD coordinates, linear or nonlinear ROM"
    preferred_excitation: ClassVar[str] = "prbs"
    consecutive_snapshots: ClassVar[bool] = True

    def reduce(self, system: System, data: Dataset, params: PluginParams, sample_time: float) -> LinearROM | SINDyROM:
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
        r, m = Phi.shape[1], U.shape[1]
        linear_rows = slice(1 if params.include_bias else 0, (1 if params.include_bias else 0) + r + m)
        others = np.delete(model.coefficients, np.arange(model.coefficients.shape[0])[linear_rows], axis=0)
        Cr = np.asarray(system.C @ Phi)
        Dr = system.dense_D() if isinstance(system, LinearSystem) else np.zeros((system.p, m))
        info: dict[str, Any] = {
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
        }
        if params.model == "nonlinear":
            bias, A, B, terms = polynomial_terms(model)
            substeps = 1
            if model.time == "continuous":
                rho = float(np.max(np.abs(np.linalg.eigvals(A))))
                substeps = rk4_substeps(rho, sample_time)
                info["rk4_substeps"] = substeps
            return SINDyROM(self.name, Phi, Phi, A, B, bias, terms, Cr, Dr, sample_time, model.time, substeps, info)
        J_x, J_u = model.linearize()
        if model.time == "continuous":
            Ar, Br = J_x, J_u
            Ad, Bd = zoh(Ar, Br, sample_time)
        else:
            Ad, Bd = J_x, J_u
            continuous = zoh_inverse(Ad, Bd, sample_time)
            Ar, Br = continuous if continuous is not None else (np.zeros((0, 0)), np.zeros((0, m)))
        return LinearROM(method=self.name, basis=Phi, left_basis=Phi, Ar=Ar, Br=Br, Cr=Cr, Dr=Dr, Ad=Ad, Bd=Bd,
                         sample_time=sample_time, Er=None, info=info)


@hookimpl
def aurora_rom_methods() -> list[ROMMethodPlugin]:
    return [SINDy()]
