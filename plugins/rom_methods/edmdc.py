"""``edmdc``: extended DMD with control — a Koopman-type linear predictor on a dictionary.

Rule (:mod:`aurora_flow.algorithms.edmd`): reduced coordinates s = Ψᵀ(x − x̄) with x ≈ x̄ + Φ s,
a dictionary ψ(s) = [s; g(s)], and [A B] fitted by least squares to ψ(s_{k+1}) ≈ A ψ(s_k) + B u_k
on the training run (plus ``training_runs`` runs of the model under sign-flipped,
channel-permuted copies of the training input, :mod:`aurora_flow.algorithms.training_runs`:
from one run the regression explains its own trajectory and extrapolates wildly along
combinations it did not excite). Coordinates (``coordinates: auto``): for a rigid body
carrying a cord of point masses (the ``quadrotor``) the 12 rigid-body states exactly and the
cord in the body-following frame, reduced by a mass-weighted POD
(:func:`~aurora_flow.algorithms.edmd.cable_coordinates`); otherwise a POD of x − x̄. Observables
(``observables: auto``): ``thrust_direction`` and ``gyroscopic`` for the rigid body — the
quadrotor's translational acceleration is linear in its body z axis R(φ)e_z and its rate
dynamics carry ω × Iω — else the products of the three leading POD coordinates.

Propagation: ``relift`` (default) maps s_{k+1} = [I 0](A ψ(s_k) + B u_k), re-evaluating the
observables from the new coordinates at every step: a nonlinear ROM of order r = dim s whose
observables stay consistent with its state. ``koopman`` propagates the lifted state z = ψ(s)
linearly, z_{k+1} = A z_k + B u_k (order dim ψ; no linear lifting basis, so the ROM stage's
linearization check does not apply). Linearization: A_d, B_d the Jacobians of the step (central
differences; for ``koopman`` A and B), A_r, B_r their ZOH preimage by the principal logarithm
when it is real (else empty: the linearization check is then skipped). ``step`` and ``output``
also take CasADi columns (the dictionary is written for both), so ``nonlinear_mpc`` plans on
the predictor itself: the Koopman-type NMPC of the paper's quadrotor expert.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field

from aurora_flow.algorithms.discretization import zoh_inverse
from aurora_flow.algorithms.edmd import (
    RIGID_BODY_OBSERVABLES,
    cable_coordinates,
    edmdc_fit,
    quadratic_observables,
    rigid_body_observables,
)
from aurora_flow.algorithms.integrators import step_jacobians
from aurora_flow.algorithms.pod import pod
from aurora_flow.algorithms.robots.symbolic import is_symbolic
from aurora_flow.contracts import (
    Dataset,
    LinearROM,
    LinearSystem,
    PluginParams,
    ROMMethodPlugin,
    System,
)
from aurora_flow.hookspecs import hookimpl


class EDMDcParams(PluginParams):
    coordinates: Literal["auto", "rigid_body_cable", "pod"] = Field(default="auto", description=(
        "auto: rigid_body_cable for a body carrying a cord of point masses, else pod"))
    order: int | None = Field(default=None, ge=1, description="cord POD order (rigid_body_cable) or POD order (pod)")
    energy: float = Field(default=0.999999, gt=0.0, le=1.0, description="POD energy when order is unset")
    max_order: int = Field(default=60, ge=1, description="cap on the POD order (pod)")
    observables: list[str] | Literal["auto"] = Field(default="auto", description=(
        "rigid-body observables (thrust_direction, rotation, gyroscopic, attitude_rates), 'quadratic', or auto"))
    quadratic_terms: int = Field(default=3, ge=1, description="leading coordinates whose products 'quadratic' adds")
    propagation: Literal["relift", "koopman"] = Field(default="relift", description=(
        "relift: re-evaluate the observables each step; koopman: propagate the lifted state linearly"))
    ridge: float = Field(default=0.0, ge=0.0, description="ridge weight, relative to the mean regressor energy")
    training_runs: int = Field(default=0, ge=0, le=64, description=(
        "extra training runs of the model under sign-flipped copies of the training input"))
    permute_inputs: bool = Field(default=False, description=(
        "also permute the input channels in the extra runs (channels of equal amplitude)"))
    training_seed: int = Field(default=0, description="seed of the sign flips and permutations")


class Dictionary:
    """ψ(s) = [s; g(s)] (picklable; module docstring)."""

    def __init__(self, names: tuple[str, ...], rigid_body: bool, quadratic_terms: int) -> None:
        self.names, self.rigid_body, self.quadratic_terms = names, rigid_body, quadratic_terms
        self.rigid = tuple(n for n in names if n in RIGID_BODY_OBSERVABLES)
        unknown = [n for n in names if n not in RIGID_BODY_OBSERVABLES and n != "quadratic"]
        if unknown:
            raise ValueError(f"unknown observables {unknown} (known: {', '.join(RIGID_BODY_OBSERVABLES)}, quadratic)")
        if self.rigid and not rigid_body:
            raise ValueError(f"observables {list(self.rigid)} need rigid-body coordinates (coordinates: rigid_body_cable)")

    def __call__(self, s: Any) -> Any:
        """ψ(s) for a numpy vector, or a CasADi column (an NMPC's expression)."""
        parts = [s]
        if self.rigid:
            parts.append(rigid_body_observables(s, self.rigid))
        if "quadratic" in self.names:
            parts.append(quadratic_observables(s, self.quadratic_terms))
        if is_symbolic(s):
            import casadi as ca

            return ca.vertcat(*parts)
        return np.concatenate(parts)


@dataclass(frozen=True, eq=False)
class EDMDcROM:
    """The identified predictor (module docstring); a :class:`~aurora_flow.contracts.ReducedModel`."""

    method: str
    A: np.ndarray
    B: np.ndarray
    dictionary: Dictionary
    coordinates: np.ndarray  # Φ (N × r_s)
    coordinate_left: np.ndarray  # Ψ (N × r_s)
    x_bar: np.ndarray
    C: np.ndarray
    sample_time: float
    propagation: str
    info: Mapping[str, Any] = field(default_factory=dict)

    @property
    def n_coordinates(self) -> int:
        return int(self.coordinates.shape[1])

    @property
    def order(self) -> int:
        return self.n_coordinates if self.propagation == "relift" else int(self.A.shape[0])

    @property
    def basis(self) -> np.ndarray | None:
        return self.coordinates if self.propagation == "relift" else None

    @property
    def left_basis(self) -> np.ndarray | None:
        return self.coordinate_left if self.propagation == "relift" else None

    def step(self, r: Any, u: Any) -> Any:
        """The predictor on numpy vectors, or on CasADi columns (the graph ``nonlinear_mpc``
        differentiates: the dictionary is written for both)."""
        if not (is_symbolic(r) or is_symbolic(u)):
            r, u = np.asarray(r, dtype=float), np.asarray(u, dtype=float)
        if self.propagation == "koopman":
            return self.A @ r + self.B @ u
        return self.A[:self.n_coordinates] @ self.dictionary(r) + self.B[:self.n_coordinates] @ u

    def regressor(self, r: np.ndarray) -> np.ndarray:
        """φ(r) of r_{k+1} = A φ(r_k) + B u_k: the dictionary ψ(s) (relift), the lifted state
        itself (koopman). With :attr:`operators` and :meth:`with_operators`, RLS runs on it
        (:class:`~aurora_flow.contracts.LinearInOperators`)."""
        r = np.asarray(r, dtype=float)
        return self.dictionary(r) if self.propagation == "relift" else r

    @property
    def operators(self) -> tuple[np.ndarray, np.ndarray]:
        """The rows of [A B] the step uses: those of the coordinates (relift), all (koopman)."""
        return self.A[:self.order], self.B[:self.order]

    def with_operators(self, A: np.ndarray, B: np.ndarray, info: Mapping[str, Any]) -> EDMDcROM:
        """The predictor with those rows replaced (the others, never used by ``relift``, kept)."""
        A_new, B_new = self.A.copy(), self.B.copy()
        A_new[:self.order], B_new[:self.order] = A, B
        return replace(self, A=A_new, B=B_new, info={**self.info, **info})

    def project(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        s = self.coordinate_left.T @ (x - (self.x_bar if x.ndim == 1 else self.x_bar[:, None]))
        if self.propagation == "relift":
            return s
        return self.dictionary(s) if s.ndim == 1 else np.column_stack([self.dictionary(c) for c in s.T])

    def lift(self, r: np.ndarray) -> np.ndarray:
        r = np.asarray(r, dtype=float)
        s = r[:self.n_coordinates]
        return (self.x_bar if r.ndim == 1 else self.x_bar[:, None]) + self.coordinates @ s

    def output(self, r: Any) -> Any:
        """y = C(x̄ + Φ s): on numpy vectors (one or a column per sample) or a CasADi column."""
        if is_symbolic(r):
            return (self.C @ self.x_bar).reshape(-1, 1) + (self.C @ self.coordinates) @ r[:self.n_coordinates]
        return self.C @ self.lift(r)

    def linearize(self, r0: np.ndarray, u0: np.ndarray) -> LinearROM:
        r0, u0 = np.asarray(r0, dtype=float), np.asarray(u0, dtype=float)
        if self.propagation == "koopman":
            Ad, Bd = self.A, self.B
        else:
            Ad, Bd = step_jacobians(self.step, r0, u0)
        continuous = zoh_inverse(Ad, Bd, self.sample_time)
        Ar, Br = continuous if continuous is not None else (np.zeros((0, 0)), np.zeros((0, u0.size)))
        Cr = self.C @ np.hstack([self.coordinates, np.zeros((self.coordinates.shape[0], self.order - self.n_coordinates))])
        return LinearROM(method=f"{self.method} (linearized)", basis=self.basis, left_basis=self.left_basis,
                         Ar=Ar, Br=Br, Cr=Cr, Dr=np.zeros((Cr.shape[0], u0.size)), Ad=Ad, Bd=Bd,
                         sample_time=self.sample_time, info={"operating_point": {"r": r0.tolist(), "u": u0.tolist()}})


def cable_layout(system: System) -> tuple[int, np.ndarray] | None:
    """(nodes, node masses) of a rigid body carrying a cord of point masses, or None."""
    model = getattr(system, "model", None)
    nodes, masses = getattr(model, "nodes", None), getattr(model, "node_mass", None)
    if isinstance(nodes, int) and masses is not None and system.n == 12 + 6 * nodes:
        return nodes, np.asarray(masses, dtype=float)
    return None


class EDMDc(ROMMethodPlugin):
    name: ClassVar[str] = "edmdc"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = EDMDcParams
    description: ClassVar[str] = "extended DMD with control on a dictionary of reduced coordinates and observables"
    preferred_excitation: ClassVar[str] = "smooth_multisine"
    requires: ClassVar[str] = "data"
    consecutive_snapshots: ClassVar[bool] = True

    def reduce(self, system: System, data: Dataset, params: PluginParams, sample_time: float) -> EDMDcROM:
        import scipy.sparse as sp

        assert isinstance(params, EDMDcParams)
        from aurora_flow_plugins.rom_methods.nonlinear_pod import extra_training_runs


        X, U = data.train.X, data.train.U
        if X.shape[1] != U.shape[0] + 1:
            raise ValueError(f"edmdc needs consecutive snapshots, but the training states were subsampled to "
                             f"{X.shape[1]} of {U.shape[0] + 1} samples; raise data.max_snapshots")
        if not np.isclose(sample_time, data.sample_time):
            raise ValueError(f"edmdc identifies at the data's sample time {data.sample_time}, not {sample_time}")
        x_bar = np.asarray(X[:, 0], dtype=float) if isinstance(system, LinearSystem) else \
            np.asarray(system.equilibrium(np.zeros(system.m)), dtype=float)
        runs = [(U, X), *extra_training_runs(system, data, sample_time, params.training_runs, params.training_seed,
                                             params.permute_inputs)]
        D = np.hstack([Xi for _, Xi in runs]) - x_bar[:, None]
        layout = cable_layout(system)
        coordinates = params.coordinates
        if coordinates == "auto":
            coordinates = "rigid_body_cable" if layout is not None else "pod"
        if coordinates == "rigid_body_cable":
            if layout is None:
                raise TypeError(f"coordinates: rigid_body_cable needs a rigid body with a cord of point masses; "
                                f"system {system.metadata.name!r} has none")
            Phi, Psi, sv = cable_coordinates(D, layout[0], layout[1], params.order, params.energy)
            cum = np.cumsum(sv**2) / np.sum(sv**2)
            energy = float(cum[(Phi.shape[1] - 12) // 2 - 1])
        else:
            res = pod(D, energy=params.energy, order=params.order, method="svd", max_rank=min(params.max_order, *D.shape))
            Phi = Psi = res.basis
            sv, energy = res.singular_values, res.energy_captured
        names = params.observables
        if names == "auto":
            names = ["thrust_direction", "gyroscopic"] if coordinates == "rigid_body_cable" else ["quadratic"]
        dictionary = Dictionary(tuple(names), coordinates == "rigid_body_cable", params.quadratic_terms)
        Z = [np.column_stack([dictionary(s) for s in (Psi.T @ (Xi - x_bar[:, None])).T]) for _, Xi in runs]
        A, B = edmdc_fit(Z, [Ui for Ui, _ in runs], params.ridge)
        C = system.C.toarray() if sp.issparse(system.C) else np.asarray(system.C, dtype=float)
        info = {"coordinates": coordinates, "observables": list(names), "propagation": params.propagation,
                "n_coordinates": int(Phi.shape[1]), "dictionary_size": int(A.shape[0]), "energy": energy,
                "training_runs": len(runs), "koopman_spectral_radius": float(np.max(np.abs(np.linalg.eigvals(A)))),
                "singular_values": np.asarray(sv[:30])}
        return EDMDcROM(self.name, A, B, dictionary, Phi, Psi, x_bar, C, sample_time, params.propagation, info)


@hookimpl
def aurora_rom_methods() -> list[ROMMethodPlugin]:
    return [EDMDc()]
