"""The plugin contract: what each plugin kind offers and the artifacts stages exchange.

Artifacts are immutable dataclasses holding numpy arrays or scipy sparse matrices, so they
pickle (and so cache) exactly. Plugin kinds are abstract base classes with three class
attributes every plugin must set — ``name``, ``version`` and ``Params`` (a pydantic model with
``extra="forbid"``) — checked at registration by :mod:`aurora_flow.registry`.

Kinds (``kind`` attribute): ``system``, ``excitation``, ``rom_method``, ``controller``,
``llm_backend``, ``executor``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, ClassVar, Literal, Protocol, runtime_checkable

import numpy as np
from pydantic import BaseModel, ConfigDict

if TYPE_CHECKING:  # scipy costs a few tenths of a second to import: not at plugin discovery
    import scipy.sparse as sp

    Matrix = np.ndarray | sp.spmatrix | sp.sparray

PLUGIN_KINDS: tuple[str, ...] = (
    "system",
    "excitation",
    "rom_method",
    "controller",
    "llm_backend",
    "executor",
    "stage",
)


class PluginParams(BaseModel):
    """Base of every plugin's params model: unknown keys are errors, values are validated."""

    model_config = ConfigDict(extra="forbid", frozen=True)


#: ``json_schema_extra`` of a params field that names a file: a relative value is looked for
#: next to the pipeline file first (``Field(..., json_schema_extra=PIPELINE_RELATIVE_PATH)``)
PIPELINE_RELATIVE_PATH = {"pipeline_relative_path": True}


class NoParams(PluginParams):
    """Params model of a plugin that takes none."""


# --------------------------------------------------------------------------- checks


@dataclass(frozen=True)
class Check:
    """One named check, the common language of data quality, ROM validation, controller
    verification, the Code Agent's judge and the supervisor: ``{name, value, threshold, passed}``.

    ``comparison`` tells how value and threshold relate (``"<"``, ``">"``, ``"<="``, ``">="``);
    ``detail`` is a human sentence (e.g. why a consistent bound replaced the paper's).
    """

    name: str
    value: float
    threshold: float
    passed: bool
    comparison: str = "<"
    detail: str = ""

    @classmethod
    def compare(cls, name: str, value: float, threshold: float, comparison: str, detail: str = "") -> Check:
        """Build a check by applying ``value <comparison> threshold``; NaN never passes."""
        ops: dict[str, Callable[[float, float], bool]] = {
            "<": lambda a, b: a < b,
            "<=": lambda a, b: a <= b,
            ">": lambda a, b: a > b,
            ">=": lambda a, b: a >= b,
        }
        if comparison not in ops:
            raise ValueError(f"unknown comparison {comparison!r}")
        value = float(value)
        passed = bool(not math.isnan(value) and ops[comparison](value, float(threshold)))
        return cls(name, value, float(threshold), passed, comparison, detail)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "value": _json_float(self.value),
            "threshold": _json_float(self.threshold),
            "passed": self.passed,
            "comparison": self.comparison,
            "detail": self.detail,
        }

    def describe(self) -> str:
        verdict = "passed" if self.passed else "FAILED"
        return f"{self.name}: {self.value:.4g} (required {self.comparison} {self.threshold:.4g}) {verdict}"


def _json_float(x: float) -> float | str:
    if math.isfinite(x):
        return x
    return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")


class StageFailure(RuntimeError):
    """A stage could not produce a valid artifact; carries the failed named checks."""

    def __init__(self, stage: str, message: str, checks: Sequence[Check] = ()) -> None:
        self.stage = stage
        self.checks = tuple(checks)
        failed = "; ".join(c.describe() for c in self.checks if not c.passed)
        super().__init__(f"{stage}: {message}" + (f" [{failed}]" if failed else ""))


# --------------------------------------------------------------------------- systems


@dataclass(frozen=True)
class AffineTerm:
    """One term of a parameter's affine influence: ``matrix += (f(s) - f(1)) · operator``.

    ``s`` is the parameter's scale θ/θ₀; ``function`` is one of :data:`SCALE_FUNCTIONS`
    (e.g. ``"inverse"`` for a mass, whose change scales M⁻¹K and M⁻¹D by 1/s).
    """

    matrix: Literal["A", "B", "E"]
    function: str
    operator: Matrix

    def coefficient(self, scale: float) -> float:
        f = SCALE_FUNCTIONS[self.function]
        return f(scale) - f(1.0)


SCALE_FUNCTIONS: dict[str, Callable[[float], float]] = {
    "linear": lambda s: s,
    "inverse": lambda s: 1.0 / s,
    "sqrt": lambda s: math.sqrt(s),
    "inv_sqrt": lambda s: 1.0 / math.sqrt(s),
}


@dataclass(frozen=True)
class PhysicalParameter:
    """A physical parameter θᵢ of a system and how a change enters its matrices."""

    name: str
    nominal: float
    unit: str
    description: str
    terms: tuple[AffineTerm, ...]


@dataclass(frozen=True)
class SystemMetadata:
    """What the Central Agent knows about a system before designing anything."""

    name: str
    linear: bool
    origin: Literal["ODE", "PDE"]
    n_states: int
    n_inputs: int
    n_outputs: int
    descriptor: bool
    sample_time: float
    dominant_time_constant: float
    fastest_time_constant: float
    input_limits: tuple[tuple[float, float], ...] | None = None
    objective: str = "regulation"
    description: str = ""
    input_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    #: physical unit of each input / output channel ("rad", "K", …; empty when the model is scaled)
    input_units: tuple[str, ...] = ()
    output_units: tuple[str, ...] = ()
    #: (i, j): output i is the time derivative of output j (a joint rate beside its angle);
    #: references of output i are then the derivative of output j's
    output_rates: tuple[tuple[int, int], ...] = ()

    def input_bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(u_min, u_max) arrays of the actuator limits, or None without limits."""
        if not self.input_limits:
            return None
        return (np.array([lo for lo, _ in self.input_limits], dtype=float),
                np.array([hi for _, hi in self.input_limits], dtype=float))

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "linear": self.linear,
            "origin": self.origin,
            "n_states": self.n_states,
            "n_inputs": self.n_inputs,
            "n_outputs": self.n_outputs,
            "descriptor": self.descriptor,
            "sample_time": self.sample_time,
            "dominant_time_constant": self.dominant_time_constant,
            "fastest_time_constant": self.fastest_time_constant,
            "input_limits": [list(lim) for lim in self.input_limits] if self.input_limits else None,
            "objective": self.objective,
            "description": self.description,
            "output_rates": [list(pair) for pair in self.output_rates],
        }


class System(ABC):
    """A full-order model: sizes, metadata, declared physical parameters θ, an output map and
    the evaluation at other parameter values. How it steps in time is its structure's business:
    :class:`LinearSystem` (E ẋ = A x + B u, exact ZOH or implicit sparse schemes) and
    :class:`NonlinearSystem` (ẋ = f(x, u; θ), implicit Newton steps on its Jacobian) are the
    two structures, and ``aurora_flow.plants.stepper`` builds the stepper of either. Linear
    structure is a capability the checks ask for (``isinstance(system, LinearSystem)``), not
    the type every stage assumes."""

    metadata: SystemMetadata

    @property
    @abstractmethod
    def n(self) -> int: ...

    @property
    @abstractmethod
    def m(self) -> int: ...

    @property
    @abstractmethod
    def p(self) -> int: ...

    def output(self, x: np.ndarray) -> np.ndarray:
        """y = h(x): (N,) → (p,), or states (N, K) → outputs (K, p); by default the sensors C x."""
        y = np.asarray(self.C @ x)  # type: ignore[attr-defined]
        return y.ravel() if np.ndim(x) == 1 else y.T

    @abstractmethod
    def at(self, scales: Mapping[str, float]) -> System:
        """The system with θᵢ = sᵢ·θᵢ₀ (scales relative to nominal, absolute)."""


@dataclass(frozen=True)
class LinearSystem(System):
    """A full-order linear model ``E ẋ = A(θ) x + B(θ) u + G w``, ``y = C x + D u`` (``output``
    gives C x; D u is added where the input is known, as the Data stage does).

    Matrices may be dense or scipy sparse (sparse stays sparse). ``E`` is ``None`` for an
    ODE ``ẋ = A x + B u``. ``G`` (N×q) is an optional additive disturbance channel.
    ``parameters`` declares θ and its affine influence; :meth:`at` evaluates A(θ), B(θ), E(θ).
    """

    A: Matrix
    B: Matrix
    C: Matrix
    metadata: SystemMetadata
    D: np.ndarray | None = None
    E: Matrix | None = None
    G: Matrix | None = None
    parameters: tuple[PhysicalParameter, ...] = ()
    scales: tuple[tuple[str, float], ...] = ()

    @property
    def n(self) -> int:
        return int(self.A.shape[0])

    @property
    def m(self) -> int:
        return int(self.B.shape[1])

    @property
    def p(self) -> int:
        return int(self.C.shape[0])

    def parameter(self, name: str) -> PhysicalParameter:
        for param in self.parameters:
            if param.name == name:
                return param
        known = ", ".join(p.name for p in self.parameters) or "none"
        raise KeyError(f"system {self.metadata.name!r} has no parameter {name!r} (known: {known})")

    def at(self, scales: Mapping[str, float]) -> LinearSystem:
        """The system with θᵢ = sᵢ·θᵢ₀ for the given scales (absolute, relative to nominal).

        Evaluates A(s) = A₀ + Σ (f(s) − f(1)) A_term for every declared term (likewise B, E).
        """
        current = dict(self.scales)
        mats: dict[str, Matrix | None] = {"A": self.A, "B": self.B, "E": self.E}
        for name, scale in scales.items():
            if scale <= 0:
                raise ValueError(f"parameter scale for {name!r} must be > 0, got {scale}")
            param = self.parameter(name)
            previous = current.get(name, 1.0)
            for term in param.terms:
                delta = term.coefficient(scale) - term.coefficient(previous)
                if delta == 0.0:
                    continue
                base = mats[term.matrix]
                if base is None:
                    raise ValueError(f"parameter {name!r} acts on E but the system has no E")
                mats[term.matrix] = base + delta * term.operator
            current[name] = scale
        return replace(
            self,
            A=mats["A"],
            B=mats["B"],
            E=mats["E"],
            scales=tuple(sorted(current.items())),
        )

    def dense_D(self) -> np.ndarray:
        return np.zeros((self.p, self.m)) if self.D is None else np.asarray(self.D, dtype=float)



class NonlinearSystem(System):
    """A full-order nonlinear model ẋ = f(x, u; θ), y = C x (linear sensors), stiff or not.

    A plugin subclasses it (a picklable instance) with :meth:`rhs` and its state Jacobian
    :meth:`jacobian` (sparse for a PDE: it is what an implicit step factorizes). ``parameters``
    lists θ by name and nominal value; :meth:`at` returns the instance at other scales (any
    function of θ, not only affine terms). :meth:`equilibrium` is the trim for a constant
    input, :meth:`linearize` the Jacobians there as a :class:`LinearSystem`.
    """

    C: Matrix
    parameters: tuple[PhysicalParameter, ...] = ()
    scales: tuple[tuple[str, float], ...] = ()

    @property
    def p(self) -> int:
        return int(self.C.shape[0])

    @abstractmethod
    def rhs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """f(x, u; θ) (N,) for a state (N,) and an input (m,)."""

    @abstractmethod
    def jacobian(self, x: np.ndarray, u: np.ndarray) -> Matrix:
        """∂f/∂x (N×N) at (x, u), sparse where the model is."""

    @abstractmethod
    def input_jacobian(self, x: np.ndarray, u: np.ndarray) -> Matrix:
        """∂f/∂u (N×m) at (x, u)."""

    @abstractmethod
    def equilibrium(self, u: np.ndarray) -> np.ndarray:
        """x̄ with f(x̄, u) = 0 for a constant input u."""

    @abstractmethod
    def stepper(self, sample_time: float, method: str = "auto") -> Any:
        """Its own one-step map at ``sample_time`` with the input held (an implicit scheme on
        :meth:`jacobian` for a stiff PDE, an integrator or physics engine for a robot): an object
        with ``n``, ``m``, ``Ts``, ``reset()`` and ``step(x, u) -> x_next``."""

    def linearize(self, x: np.ndarray, u: np.ndarray) -> LinearSystem:
        """E = I, A = ∂f/∂x, B = ∂f/∂u at (x, u), C; the metadata and parameters carried over."""
        return LinearSystem(A=self.jacobian(x, u), B=self.input_jacobian(x, u), C=self.C,
                            metadata=replace(self.metadata, linear=True))

    def experiment_feedback(self, bandwidth_hz: float, damping_ratio: float, sample_time: float) -> ExperimentFeedback:
        """The stabilizer the Data stage closes around an experiment on a model that is unstable
        about its trim (``data.stabilizer``); a model that offers none raises NotImplementedError."""
        raise NotImplementedError(f"system {self.metadata.name!r} offers no experiment stabilizer "
                                  "(data.stabilizer needs one; leave it out for an open-loop experiment)")


# --------------------------------------------------------------------------- data


@dataclass(frozen=True)
class ExperimentFeedback:
    """Stabilizing feedback of an excitation experiment sampled at ``sample_time``:
    u = sat(w − K (x − x̄)).

    The excitation is a reference r(t) (m channels, in the units of the states ``P`` selects)
    and its rate ṙ; the feedforward w = K (P r + V ṙ) makes u = sat(K (x̄ + P r + V ṙ − x)),
    a state-feedback tracker of x_ref = x̄ + P r + V ṙ. ``lower``/``upper`` are the input limits
    (the saturation every actuator applies); the recorded input is the saturated one.
    """

    K: np.ndarray  # m × N
    x_bar: np.ndarray  # N
    P: np.ndarray  # N × m: reference positions → states
    V: np.ndarray  # N × m: reference rates → states
    lower: np.ndarray  # m
    upper: np.ndarray  # m
    sample_time: float
    description: str = ""

    def feedforward(self, R: np.ndarray) -> np.ndarray:
        """W (K×m) for a reference R (K×m): w_k = K (P r_k + V ṙ_k), ṙ by central differences."""
        R = np.asarray(R, dtype=float)
        R_dot = np.gradient(R, self.sample_time, axis=0) if R.shape[0] > 1 else np.zeros_like(R)
        return R @ (self.K @ self.P).T + R_dot @ (self.K @ self.V).T

    def input(self, w: np.ndarray, x: np.ndarray) -> np.ndarray:
        """u = sat(w − K (x − x̄))."""
        return np.clip(w - self.K @ (x - self.x_bar), self.lower, self.upper)


@dataclass(frozen=True)
class Trajectory:
    """One simulated experiment: times t (K+1), inputs U (K×m), states X (N×(K+1)) and outputs Y ((K+1)×p)."""

    t: np.ndarray
    U: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    R: np.ndarray | None = None  # K×m reference of a stabilized experiment (U is then the applied input)


@dataclass(frozen=True)
class Dataset:
    """Data-stage artifact: a training and a validation experiment plus the quality checks;
    ``more_validation`` holds further validation experiments (multi-trajectory validation);
    ``feedback`` the stabilizer of closed-loop experiments (their trajectories carry R)."""

    train: Trajectory
    validation: Trajectory
    sample_time: float
    excitation: str
    checks: tuple[Check, ...] = ()
    noise_std: float = 0.0
    more_validation: tuple[Trajectory, ...] = ()
    feedback: ExperimentFeedback | None = None  # the stabilizer the experiments ran under, if any

    @property
    def validations(self) -> tuple[Trajectory, ...]:
        return (self.validation, *self.more_validation)


@dataclass(frozen=True)
class ExcitationSignal:
    """Input sequence U (K×m) applied with zero-order hold at sample time Ts."""

    U: np.ndarray
    sample_time: float
    description: str = ""


# --------------------------------------------------------------------------- ROMs


@dataclass(frozen=True)
class LinearROM:
    """A linear reduced-order model ``Er ṙ = Ar r + Br u``, ``y ≈ Cr r + Dr u`` and its ZOH
    discretization ``r_{k+1} = Ad r_k + Bd u_k`` at sample time Ts.

    ``basis`` Φ (N×r) lifts r to the full state (x ≈ Φ r); ``left_basis`` Ψ (N×r) projects a
    full state onto reduced coordinates (r = Ψᵀ x); for a Galerkin ROM Ψ = Φ. ``info`` holds
    method metadata (e.g. Hankel singular values) reported in run.json.
    """

    method: str
    basis: np.ndarray | None
    left_basis: np.ndarray | None
    Ar: np.ndarray
    Br: np.ndarray
    Cr: np.ndarray
    Dr: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    sample_time: float
    Er: np.ndarray | None = None
    info: Mapping[str, Any] = field(default_factory=dict)

    @property
    def order(self) -> int:
        return int(self.Ad.shape[0])

    def project(self, x: np.ndarray) -> np.ndarray:
        """Reduced coordinates r = Ψᵀ x of full state(s) x (N or N×K)."""
        if self.left_basis is None:
            raise ValueError(f"{self.method} ROM has no projection basis")
        return self.left_basis.T @ x

    def lift(self, r: np.ndarray) -> np.ndarray:
        """Full-state approximation x ≈ Φ r."""
        if self.basis is None:
            raise ValueError(f"{self.method} ROM has no lifting basis")
        return self.basis @ r

    def step(self, r: np.ndarray, u: np.ndarray) -> np.ndarray:
        """r_{k+1} = A_d r_k + B_d u_k."""
        return self.Ad @ r + self.Bd @ u

    def output(self, r: np.ndarray) -> np.ndarray:
        """ŷ = C_r r (the D_r u feedthrough is added where the input is known)."""
        return self.Cr @ r

    def linearize(self, r0: np.ndarray, u0: np.ndarray) -> LinearROM:
        """A linear ROM is its own linearization."""
        return self

    def regressor(self, r: np.ndarray) -> np.ndarray:
        """φ(r) = r: the step is linear in (A_d, B_d) on (r, u) (:class:`LinearInOperators`)."""
        return np.asarray(r, dtype=float)

    @property
    def operators(self) -> tuple[np.ndarray, np.ndarray]:
        return self.Ad, self.Bd

    def with_operators(self, Ad: np.ndarray, Bd: np.ndarray, info: Mapping[str, Any]) -> LinearROM:
        """The ROM with (A_d, B_d) replaced; the continuous operators no longer match them and are
        dropped (``Ar`` empty, as for DMDc)."""
        return replace(self, Ad=Ad, Bd=Bd, Ar=np.zeros((0, 0)), Br=np.zeros((0, self.Bd.shape[1])), Er=None,
                       info={**self.info, **info})

    def to_statespace(self) -> Any:
        """Discrete-time ``control.StateSpace`` (Ad, Bd, Cr, Dr, Ts); imports python-control lazily."""
        import control

        return control.ss(self.Ad, self.Bd, self.Cr, self.Dr, self.sample_time)

    def to_pymor(self, discrete: bool = False) -> Any:
        """pyMOR ``LTIModel`` (when pyMOR is installed): continuous (Ar, Br, Cr, Dr, Er), or the
        discrete (Ad, Bd, Cr, Dr) at ``sampling_time`` Ts when ``discrete`` or when the ROM has
        no continuous operators (``Ar.size == 0``, e.g. a DMDc ROM without a real matrix log)."""
        from pymor.models.iosys import LTIModel

        if discrete or self.Ar is None or self.Ar.size == 0:
            return LTIModel.from_matrices(self.Ad, self.Bd, self.Cr, self.Dr, sampling_time=self.sample_time)
        return LTIModel.from_matrices(self.Ar, self.Br, self.Cr, self.Dr, self.Er)


@runtime_checkable
class Semilinear(Protocol):
    """A capability of a nonlinear model: f(x, u) = A x + B u + N g(x) with g componentwise
    (gᵢ depends on xᵢ alone), the structure (D)EIM reduction exploits. ``nonlinearity()`` is g,
    written with arithmetic operators only, so it evaluates on arrays and on CasADi symbols."""

    def linear_operator(self) -> Matrix: ...

    def input_operator(self) -> Matrix: ...

    def nonlinear_operator(self) -> Matrix: ...

    def nonlinearity(self) -> Callable[[Any], Any]: ...


class ReducedModel(Protocol):
    """What every ROM offers, linear or not: a one-step map at its sample time, an output map,
    projection r = Ψᵀx and lifting x ≈ Φr where a basis exists, and its linearization at an
    operating point. :class:`LinearROM` is the linear implementation; a nonlinear ROM (POD-DEIM,
    SINDy with a polynomial library) implements the same methods."""

    method: str
    sample_time: float
    basis: np.ndarray | None
    left_basis: np.ndarray | None
    info: Mapping[str, Any]

    @property
    def order(self) -> int: ...

    def step(self, r: np.ndarray, u: np.ndarray) -> np.ndarray: ...

    def output(self, r: np.ndarray) -> np.ndarray: ...

    def project(self, x: np.ndarray) -> np.ndarray: ...

    def lift(self, r: np.ndarray) -> np.ndarray: ...

    def linearize(self, r0: np.ndarray, u0: np.ndarray) -> LinearROM: ...


@runtime_checkable
class LinearInOperators(Protocol):
    """A capability of a ROM: its step is linear in its operators, r_{k+1} = A φ(r_k) + B u_k
    with a known regressor φ (φ(r) = r for :class:`LinearROM`; the re-lifted dictionary ψ(r) of
    EDMDc). RLS (Eq. (RLS)) estimates (A, B) from (φ(r_k), u_k) → r_{k+1} on projected states,
    and ``with_operators`` is the ROM on an estimate: RLS-A and the C2 response need nothing
    else of a ROM, linear or not."""

    def regressor(self, r: np.ndarray) -> np.ndarray: ...

    @property
    def operators(self) -> tuple[np.ndarray, np.ndarray]: ...

    def with_operators(self, A: np.ndarray, B: np.ndarray, info: Mapping[str, Any]) -> ReducedModel: ...


@runtime_checkable
class LinearInParameters(Protocol):
    """A capability of a ROM: a residual linear in a few named physical parameters,
    Φ(r_k, u_k, r_{k+1}) θ = y(r_k, u_k, r_{k+1}) (a Lagrangian ROM's inverse dynamics is linear
    in its mass and damping scales). RLS estimates θ on projected states, ``with_parameters``
    is the ROM at an estimate: what RLS-A and the C2 response need of a ROM whose step is not
    linear in its operators."""

    parameter_names: tuple[str, ...]

    @property
    def parameters(self) -> np.ndarray: ...

    def parameter_regression(self, r0: np.ndarray, u0: np.ndarray, r1: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def with_parameters(self, theta: np.ndarray, info: Mapping[str, Any]) -> ReducedModel: ...


# --------------------------------------------------------------------------- controllers


#: the state (or a policy's estimate) size beyond which a closed-loop run counts as diverged
DIVERGENCE_LIMIT = 1e12


class Diverged(ArithmeticError):
    """Raised by a policy whose internal model or estimate is no longer finite (or beyond
    :data:`DIVERGENCE_LIMIT`): the loop it closes is unstable, and the simulation says so."""


class Policy(Protocol):
    """The runtime side of a controller: maps (measurement, reference) to an input, holding state."""

    def reset(self, y0: np.ndarray, x0: np.ndarray | None = None) -> None: ...

    def step(self, y: np.ndarray, y_ref: np.ndarray, x: np.ndarray | None = None, *, t: float = 0.0) -> np.ndarray:
        """u_k from the measurement y_k, the reference y_ref,k, the full state x_k when the design
        asked for it (``needs_full_state``) and the time t_k = k·T_s since the run started (a
        trajectory-tracking law reads its feedforward at t)."""

    @property
    def state_estimate(self) -> np.ndarray: ...


def report_applied(policy: Policy, u_computed: np.ndarray, u_applied: np.ndarray) -> None:
    """Tell ``policy`` the input the actuators applied when a limit outside the controller's own
    knowledge changed it (actuator-feedback anti-windup). A policy with an internal model
    implements the optional ``applied(u)`` to predict and integrate with the applied input —
    its estimator would otherwise run on an input the plant never received."""
    hook = getattr(policy, "applied", None)
    if hook is not None and not np.array_equal(u_computed, u_applied):
        hook(u_applied)


class Controller(ABC):
    """A designed controller (picklable artifact): ``policy()`` returns fresh runtime state and
    ``summary()`` describes it — the contract. A design with a linear loop on its ROM (LQR,
    linear MPC, a nonlinear design linearized at its operating point) also offers
    :meth:`closed_loop_matrix` and :meth:`loop_state_space`, which the verification and the
    scoring window ask for (:func:`has_linear_loop`)."""

    name: str
    sample_time: float
    needs_full_state: bool = False  # True for the oracle r = Ψᵀx estimator
    #: samples per step of the loop matrices: a multi-rate cascade, whose outer loop acts every D
    #: samples, offers them over D·sample_time (lifted), its inner law in ``inner_loop()``
    loop_period: int = 1

    @abstractmethod
    def policy(self) -> Policy:
        """A new runtime policy, reset to zero state."""

    @abstractmethod
    def summary(self) -> dict[str, Any]:
        """JSON-ready description for run.json (gains' shapes, weights, horizons…)."""

    def closed_loop_matrix(self) -> np.ndarray:
        """ROM closed-loop state matrix for verification (e.g. Ad − Bd K); a capability."""
        raise NotImplementedError(f"controller {self.name!r} has no linear closed loop")

    def loop_state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A_L, B_L, C_L, D_L): the loop transfer on the ROM broken at the plant input (m×m) —
        for a cascade, at the command of its inner loop — negative-feedback convention, for
        gain/phase margins and σ_min(I + L); a capability."""
        raise NotImplementedError(f"controller {self.name!r} has no linear loop transfer")


def loop_sample_time(controller: Controller) -> float:
    """The time step of a controller's loop matrices: ``sample_time · loop_period``."""
    return float(controller.sample_time) * int(getattr(controller, "loop_period", 1))


def has_linear_loop(controller: Controller) -> bool:
    """Whether ``controller`` offers :meth:`Controller.closed_loop_matrix` and :meth:`Controller.loop_state_space`."""
    cls = type(controller)
    return cls.closed_loop_matrix is not Controller.closed_loop_matrix and \
        cls.loop_state_space is not Controller.loop_state_space


# --------------------------------------------------------------------------- plugin kinds


class Plugin(ABC):
    """Common base: every plugin has a ``kind``, a ``name``, a ``version`` and a ``Params`` model."""

    kind: ClassVar[str]
    name: ClassVar[str]
    version: ClassVar[str]
    Params: ClassVar[type[PluginParams]]
    description: ClassVar[str] = ""


@dataclass(frozen=True)
class SystemOutline:
    """What :meth:`SystemPlugin.build` will produce, known without building it (no assembly,
    no download): what validation compares a pipeline against. None: not known beforehand."""

    n_states: int | None = None
    parameters: tuple[str, ...] | None = None


class SystemPlugin(Plugin):
    kind = "system"

    def preflight(self, params: PluginParams, data_dir: str | None = None) -> None:
        """Cheap check, run when a pipeline is validated, that :meth:`build` can find what it
        needs (e.g. data files); raise ``FileNotFoundError`` with where to get them. Default: nothing."""

    def params_for(self, facts: Mapping[str, int | None]) -> dict[str, Any] | None:
        """Params that give the model the stated ``facts`` (``n_states``, ``n_inputs``,
        ``n_outputs``; None = not stated), for a plugin whose size is a choice (a generated
        plate or chain); None when they cannot be realized. Default: None (the size is the
        data's)."""
        return None

    def source_digest(self, params: PluginParams, data_dir: str | None = None) -> str | None:
        """A digest of the files :meth:`build` reads that its params do not pin (a user's own
        matrices: an edited file must be a new system node, not a cache hit). None when the
        params and the code say everything (generated models, registered benchmark data whose
        checksums the code holds). Default: None."""
        return None

    def outline(self, params: PluginParams, data_dir: str | None = None) -> SystemOutline:
        """The model's size and physical parameter names as far as they are known before
        :meth:`build` (a header read at most); raise ``ValueError`` for a model that cannot be
        built (e.g. a missing or mis-shaped matrix). Default: nothing known."""
        return SystemOutline()

    @abstractmethod
    def build(self, params: PluginParams, data_dir: str | None = None) -> System:
        """Assemble the full-order model (a :class:`LinearSystem` or a :class:`NonlinearSystem`)."""


class ExcitationPlugin(Plugin):
    kind = "excitation"
    suits: ClassVar[tuple[str, ...]] = ()  # ROM methods this excitation is matched to
    randomized: ClassVar[bool] = True  # False for deterministic signals (step, impulse)

    @abstractmethod
    def generate(
        self, params: PluginParams, n_inputs: int, n_steps: int, sample_time: float, seed: int, amplitude: np.ndarray
    ) -> ExcitationSignal:
        """Input sequence of ``n_steps`` samples for ``n_inputs`` channels."""


class ROMMethodPlugin(Plugin):
    kind = "rom_method"
    needs_data: ClassVar[bool] = True
    preferred_excitation: ClassVar[str] = "prbs"
    #: the model structure the method reduces: "linear" (a LinearSystem's matrices or only its
    #: data) or "semilinear" (a NonlinearSystem with the Semilinear capability)
    requires: ClassVar[str] = "linear"
    #: True when the method fits one-step pairs or derivatives of the training states, so the data
    #: stage must keep every sample (``data.max_snapshots: all``, or at least the experiment's samples)
    consecutive_snapshots: ClassVar[bool] = False

    @abstractmethod
    def reduce(self, system: System, data: Dataset, params: PluginParams, sample_time: float) -> ReducedModel:
        """Build the ROM (a :class:`LinearROM` or another :class:`ReducedModel`) from the system and/or its data."""


class ControllerPlugin(Plugin):
    kind = "controller"

    @abstractmethod
    def design(self, rom: ReducedModel, data: Dataset, system: SystemMetadata, params: PluginParams) -> Controller:
        """Synthesize a controller on the ROM."""


class LLMBackendPlugin(Plugin):
    """Answers the Central Agent's questions; the rule-based one is the paper's Scripted Pipeline."""

    kind = "llm_backend"
    #: True when the backend answers :meth:`complete_json` itself (no text, no repair loop).
    structured_native: ClassVar[bool] = False
    #: True when :meth:`complete_text` can write code for the Code Agent.
    writes_code: ClassVar[bool] = False

    @abstractmethod
    def choose(self, question: str, options: Sequence[str], context: Mapping[str, Any], params: PluginParams,
               *, cache_dir: str | None = None) -> Decision:
        """Pick one of ``options`` for ``question`` given the system ``context``; a backend that
        calls a model caches its reply in ``cache_dir`` (the pipeline cache; ``None``: no cache)."""

    def complete_text(self, messages: Sequence[Mapping[str, str]], params: PluginParams) -> tuple[str, Any]:
        """Reply to a chat (``[{role, content}, …]``): ``(text, aurora_flow.llm.CallRecord)``.

        Raises ``aurora_flow.llm.LLMError`` (``LLMUnavailable`` when unreachable after retries).
        """
        raise NotImplementedError(f"llm backend {self.name!r} does not answer free text")

    def complete_json(self, messages: Sequence[Mapping[str, str]], schema: type[BaseModel], params: PluginParams,
                      context: Mapping[str, Any] | None = None) -> tuple[BaseModel, Any]:
        """A validated ``schema`` instance answering the chat, and its ``CallRecord``, for a backend
        with ``structured_native = True``. ``context`` carries the structured facts the messages
        were rendered from, for backends that answer without reading text. A text backend gets
        JSON through :meth:`complete_text` and ``aurora_flow.llm.complete_json_via_text``."""
        raise NotImplementedError(f"llm backend {self.name!r} answers JSON through its text (complete_text)")


@dataclass(frozen=True)
class Decision:
    """A Central Agent choice and why it was made."""

    question: str
    choice: str
    rationale: str


class ExecutorPlugin(Plugin):
    """Runs independent tasks (a picklable top-level callable over picklable tasks)."""

    kind = "executor"

    @abstractmethod
    def run_tasks(
        self, fn: Callable[[Any], Any], tasks: Sequence[Any], params: PluginParams
    ) -> Iterator[tuple[int, Any]]:
        """Apply ``fn`` to every task, possibly in parallel; yield ``(index, result)`` as each finishes."""


class StagePlugin(Plugin):
    """A kind of pipeline node: ``module`` names the module whose ``run(config, inputs) ->
    StageOutput`` executes the node, in whatever process the executor picks. The Central Agent
    and the supervision responses place nodes; the engine runs any stage by this declaration."""

    kind = "stage"
    module: ClassVar[str]


PLUGIN_BASES: dict[str, type[Plugin]] = {
    "system": SystemPlugin,
    "excitation": ExcitationPlugin,
    "rom_method": ROMMethodPlugin,
    "controller": ControllerPlugin,
    "llm_backend": LLMBackendPlugin,
    "executor": ExecutorPlugin,
    "stage": StagePlugin,
}
