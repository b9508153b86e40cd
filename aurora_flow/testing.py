"""Reusable contract checks for plugins, for built-in and third-party authors alike.

In the spirit of scikit-learn's ``check_estimator``/``parametrize_with_checks``: each check is
a plain function ``check(plugin) -> None`` that raises :class:`ContractViolation` when the
plugin breaks the contract of :mod:`aurora_flow.contracts`, or :class:`CheckSkipped` when it
cannot be exercised here (benchmark data or an optional dependency missing). A plugin author
writes::

    from aurora_flow.testing import parametrize_with_checks
    from my_package.reductor import MyReductor

    @parametrize_with_checks([MyReductor()])
    def test_contract(plugin, check):
        check(plugin)

or, outside pytest, ``problems = check_plugin(MyReductor())`` (an empty list means compliant).
A plugin whose ``Params`` has required fields (a file path, say) is checked with the params
given by :func:`with_params` (``with_params(plugin, {"path": ...})``, or a zero-argument
callable returning them) or by a ``contract_params`` attribute or method of the plugin class;
otherwise its behavioural checks skip.

Checks, by kind, are the ``check_*`` functions of this module (:func:`checks_for` lists a kind's;
each docstring states what it asserts): class attributes and ``Params`` for every plugin, then
per kind a default build or a run on the tiny fixtures (:func:`tiny_system`, :func:`tiny_rom`, …)
checked for consistent shapes, finite values, determinism and pickling.

Only two errors raised inside plugin code become skips, with the reason: benchmark data that is
absent (:class:`aurora_flow.datasets.DataNotFoundError`) and a missing optional package (a
``ModuleNotFoundError``, or an ``ImportError`` raised ``from`` one, whose top-level package or
distribution is not installed). Any other error — a ``FileNotFoundError`` for another file, an
``ImportError`` of an installed package — is a violation: skipping it would hide a bug.
"""

from __future__ import annotations

import copy
import functools
import importlib
import importlib.metadata
import importlib.util
import inspect
import json
import math
import os
import pickle
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import replace
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from pydantic import BaseModel, ValidationError

from aurora_flow.contracts import (
    PLUGIN_BASES,
    PLUGIN_KINDS,
    SCALE_FUNCTIONS,
    AffineTerm,
    Controller,
    Dataset,
    Decision,
    ExcitationSignal,
    LinearROM,
    LinearSystem,
    NonlinearSystem,
    PhysicalParameter,
    Plugin,
    PluginParams,
    SystemMetadata,
    Trajectory,
)
from aurora_flow.datasets import DataNotFoundError

__all__ = [
    "CheckSkipped",
    "ContractViolation",
    "check_plugin",
    "checks_for",
    "parametrize_with_checks",
    "with_params",
    "small_pipeline_yaml",
    "tiny_dataset",
    "tiny_lagrangian",
    "closed_loop_dataset",
    "tiny_rom",
    "tiny_system",
]

_NAME_RE = re.compile(r"^[a-z][a-z0-9_]*$")

Check = Callable[[Plugin], None]


class ContractViolation(AssertionError):
    """A plugin broke its contract; the message says which rule and how."""


class CheckSkipped(Exception):
    """A check cannot run here (missing benchmark data or optional dependency)."""


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ContractViolation(message)


def _label(plugin: Any) -> str:
    return f"{getattr(plugin, 'kind', '?')} plugin {getattr(plugin, 'name', type(plugin).__name__)!r}"


def with_params(plugin: Plugin, params: Mapping[str, Any] | Callable[[], Mapping[str, Any]]) -> Plugin:
    """A copy of ``plugin`` whose checks use ``Params.model_validate(params)`` instead of ``Params()``.

    For a plugin with required params (a file path, say). ``params`` may be a zero-argument
    callable, called once when a check first needs it (e.g. to write a small input file).
    """
    clone = copy.copy(plugin)
    clone.contract_params = functools.cache(params) if callable(params) else dict(params)  # type: ignore[attr-defined]
    return clone


def _contract_params(plugin: Plugin) -> PluginParams | None:
    """The params given by :func:`with_params` / ``contract_params``, validated; None if none."""
    given = getattr(plugin, "contract_params", None)
    if given is None:
        return None
    return plugin.Params.model_validate(dict(given() if callable(given) else given))


def _default_params(plugin: Plugin) -> PluginParams:
    given = _contract_params(plugin)
    if given is not None:
        return given
    try:
        return plugin.Params()
    except ValidationError as exc:
        required = [e["loc"][0] for e in exc.errors() if e["type"] == "missing"]
        raise CheckSkipped(f"{_label(plugin)}: Params has required fields {required}; behavioural checks need "
                           "default-constructible params or aurora_flow.testing.with_params(plugin, {...})") from None


def _is_installed(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):  # ValueError: imported, but without __spec__
        return True


def _missing_optional_package(exc: BaseException) -> str | None:
    """The package whose absence ``exc`` reports, or None if it reports something else.

    ``exc`` or an ImportError it was raised ``from`` (its ``__cause__`` chain) must be a
    ``PackageNotFoundError`` of an uninstalled distribution, or a ``ModuleNotFoundError`` whose
    top-level package ``importlib.util.find_spec`` cannot find. ``import numpy.no_such`` (numpy
    installed) or a hand-raised ``ImportError`` without such a cause is not a missing package.
    """
    seen: BaseException | None = exc
    while isinstance(seen, ImportError):
        if isinstance(seen, importlib.metadata.PackageNotFoundError):
            try:
                importlib.metadata.distribution(seen.name)
            except importlib.metadata.PackageNotFoundError:
                return seen.name
        elif isinstance(seen, ModuleNotFoundError) and seen.name:
            top = seen.name.partition(".")[0]
            if not _is_installed(top):
                return top
        seen = seen.__cause__
    return None


def _guard(plugin: Plugin, what: str, call: Callable[[], Any]) -> Any:
    """Run a plugin method; absent benchmark data or a missing optional package become skips,
    any other ``FileNotFoundError`` / ``ImportError`` a :class:`ContractViolation` (module docstring)."""
    try:
        return call()
    except DataNotFoundError as exc:
        raise CheckSkipped(f"{_label(plugin)}: {what} needs data that is not available here: {exc}") from None
    except FileNotFoundError as exc:
        raise ContractViolation(f"{_label(plugin)}: {what} raised {type(exc).__name__} ({exc}), which is not "
                                "absent benchmark data (aurora_flow.datasets.DataNotFoundError)") from exc
    except ImportError as exc:
        package = _missing_optional_package(exc)
        if package is not None:
            raise CheckSkipped(f"{_label(plugin)}: {what} needs the optional package {package!r}: {exc}") from None
        raise ContractViolation(f"{_label(plugin)}: {what} raised {type(exc).__name__} ({exc}), which is not a "
                                "missing optional package (its top-level package is installed)") from exc


# --------------------------------------------------------------------------- small fixtures


def tiny_system(n: int = 40, m: int = 2, diffusivity: float = 0.1) -> LinearSystem:
    """A small 1-D heat rod ``ẋ = α L x + B u``, ``y = C x`` (sparse, N = ``n``), m heaters
    with collocated patch sensors and one physical parameter ``diffusivity`` (A ∝ α).

    L is the Dirichlet second-difference matrix on h = 1/(n+1); slowest rate απ², so
    τ_dom ≈ 1/(απ²) (≈ 1 s by default) and Ts = τ_dom / 50.
    """
    h = 1.0 / (n + 1)
    L = sp.diags([np.ones(n - 1), -2.0 * np.ones(n), np.ones(n - 1)], [-1, 0, 1], format="csc") / h**2
    A = (diffusivity * L).tocsc()
    xi = np.arange(1, n + 1) * h
    centers = (np.arange(m) + 0.5) / m
    patches = np.column_stack([(np.abs(xi - c) <= 0.5 / m * 0.6).astype(float) for c in centers])
    patches /= patches.sum(axis=0, keepdims=True)
    B, C = patches * n, patches.T
    tau_dom = 1.0 / (diffusivity * math.pi**2)
    meta = SystemMetadata(
        name="tiny_rod", linear=True, origin="PDE", n_states=n, n_inputs=m, n_outputs=m, descriptor=False,
        sample_time=tau_dom / 50.0, dominant_time_constant=tau_dom,
        fastest_time_constant=1.0 / (diffusivity * (5 * math.pi) ** 2),
        input_limits=tuple((-5.0, 5.0) for _ in range(m)), objective="regulation",
        description="1-D heat rod used by aurora_flow.testing",
    )
    parameter = PhysicalParameter("diffusivity", diffusivity, "m²/s", "A(α) = (α/α₀)·A₀", (AffineTerm("A", "linear", A),))
    return LinearSystem(A=A, B=B, C=C, metadata=meta, parameters=(parameter,))


def _experiment(system: LinearSystem, n_steps: int, seed: int) -> Trajectory:
    from aurora_flow.algorithms.simulation import make_stepper, simulate

    Ts = system.metadata.sample_time
    rng = np.random.default_rng(seed)
    hold = 5
    U = np.repeat(rng.choice([-1.0, 1.0], size=(n_steps // hold + 1, system.m)), hold, axis=0)[:n_steps]
    X = simulate(make_stepper(system.A, system.B, Ts, E=system.E), np.zeros(system.n), U).T
    Y = np.asarray(system.C @ X).T
    return Trajectory(np.arange(n_steps + 1) * Ts, U, X, Y)


def tiny_dataset(system: LinearSystem | None = None, n_steps: int = 300, seed: int = 0) -> Dataset:
    """Training (``seed``) and validation (``seed + 1``) experiments of ``system`` (default
    :func:`tiny_system`) under a random binary input held 5 samples, from x₀ = 0, noise-free."""
    system = system or tiny_system()
    train, validation = _experiment(system, n_steps, seed), _experiment(system, n_steps, seed + 1)
    return Dataset(train, validation, system.metadata.sample_time, "random_binary")


def tiny_rom(system: LinearSystem | None = None, data: Dataset | None = None, order: int = 6) -> LinearROM:
    """POD-Galerkin ROM of order ``order`` of ``system`` from ``data`` (defaults: the tiny ones),
    ZOH-discretized at the data's sample time."""
    from aurora_flow.algorithms.discretization import zoh
    from aurora_flow.algorithms.pod import pod
    from aurora_flow.algorithms.projection import petrov_galerkin

    system = system or tiny_system()
    data = data or tiny_dataset(system)
    Phi = pod(data.train.X, order=order, method="svd").basis
    Ar, Br, Cr, _ = petrov_galerkin(system.A, system.B, system.C, Phi)
    Ad, Bd = zoh(Ar, Br, data.sample_time)
    return LinearROM("pod_galerkin", Phi, Phi, Ar, Br, Cr, system.dense_D(), Ad, Bd, data.sample_time)


class TinyReactionDiffusion(NonlinearSystem):
    """A small semilinear rod ``ẋ = α L x + B u − γ x⊙x⊙x``, ``y = C x`` (the
    :func:`tiny_system` rod with a cubic sink), stepped by RK4 with enough substeps to be
    stable; parameter ``reaction`` (γ). For the contract checks of nonlinear ROM methods."""

    def __init__(self, rod: LinearSystem, reaction: float = 2.0, scale: float = 1.0) -> None:
        self.rod, self.gamma0, self.scale = rod, reaction, scale
        self.metadata = replace(rod.metadata, name="tiny_reaction_diffusion", linear=False)
        self.parameters = (PhysicalParameter("reaction", reaction, "1/s", "cubic sink γ", ()),)
        self.scales = (("reaction", scale),)

    n = property(lambda self: self.rod.n)
    m = property(lambda self: self.rod.m)
    C = property(lambda self: self.rod.C)

    def linear_operator(self) -> Any:
        return self.rod.A

    def input_operator(self) -> Any:
        return self.rod.B

    def nonlinear_operator(self) -> Any:
        return -self.gamma0 * self.scale * sp.identity(self.n, format="csr")

    def nonlinearity(self) -> Callable[[Any], Any]:
        return _cube

    def rhs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.asarray(self.rod.A @ x + self.rod.B @ u) - self.gamma0 * self.scale * x**3

    def jacobian(self, x: np.ndarray, u: np.ndarray) -> Any:
        return (self.rod.A - sp.diags(3.0 * self.gamma0 * self.scale * x**2)).tocsr()

    def input_jacobian(self, x: np.ndarray, u: np.ndarray) -> Any:
        return self.rod.B

    def equilibrium(self, u: np.ndarray) -> np.ndarray:
        if np.any(u):
            raise NotImplementedError("the tiny rod's trim is known for u = 0 only")
        return np.zeros(self.n)

    def stepper(self, sample_time: float, method: str = "auto") -> Any:
        return _RK4Stepper(self, sample_time)

    def at(self, scales: Mapping[str, float]) -> TinyReactionDiffusion:
        return TinyReactionDiffusion(self.rod, self.gamma0, float(scales.get("reaction", self.scale)))


def _cube(z: Any) -> Any:
    return z * z * z


class _RK4Stepper:
    def __init__(self, system: NonlinearSystem, sample_time: float) -> None:
        from aurora_flow.algorithms.integrators import rk4_substeps

        lam = float(abs(spla.eigsh(sp.csc_matrix(system.jacobian(np.zeros(system.n), np.zeros(system.m))), k=1,
                                   which="LM", return_eigenvectors=False)[0]))
        self.system, self.n, self.m, self.Ts = system, system.n, system.m, sample_time
        self.substeps = rk4_substeps(lam, sample_time)

    def reset(self) -> None:
        pass

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        from aurora_flow.algorithms.integrators import rk4

        return rk4(self.system.rhs, x, u, self.Ts, self.substeps)


def tiny_semilinear_system(n: int = 40, m: int = 2) -> TinyReactionDiffusion:
    """The :func:`tiny_system` rod with a cubic sink (:class:`TinyReactionDiffusion`)."""
    return TinyReactionDiffusion(tiny_system(n, m))


def _nonlinear_experiment(system: NonlinearSystem, n_steps: int, seed: int) -> Trajectory:
    from aurora_flow.algorithms.simulation import simulate

    rng = np.random.default_rng(seed)
    U = np.repeat(rng.choice([-2.0, 2.0], size=(n_steps // 5 + 1, system.m)), 5, axis=0)[:n_steps]
    X = simulate(system.stepper(system.metadata.sample_time), np.zeros(system.n), U).T
    return Trajectory(np.arange(n_steps + 1) * system.metadata.sample_time, U, X, np.asarray(system.C @ X).T)


@functools.cache
def _tiny_semilinear() -> tuple[TinyReactionDiffusion, Dataset]:
    system = tiny_semilinear_system()
    data = Dataset(_nonlinear_experiment(system, 300, 0), _nonlinear_experiment(system, 300, 1),
                   system.metadata.sample_time, "random_binary")
    return system, data


@functools.cache
def _tiny() -> tuple[LinearSystem, Dataset, LinearROM]:
    system = tiny_system()
    data = tiny_dataset(system)
    return system, data, tiny_rom(system, data)


# --------------------------------------------------------------------------- generic checks


def check_class_attributes(plugin: Plugin) -> None:
    """``name`` (lower-case identifier), ``version`` and ``description`` strings on the class."""
    cls = type(plugin)
    for attr in ("name", "version", "Params"):
        _require(hasattr(cls, attr), f"{_label(plugin)}: class attribute {attr!r} is missing")
    _require(isinstance(plugin.name, str) and bool(_NAME_RE.match(plugin.name)),
             f"{_label(plugin)}: name must be a lower-case identifier [a-z][a-z0-9_]*, got {plugin.name!r}")
    _require(isinstance(plugin.version, str) and bool(plugin.version.strip()),
             f"{_label(plugin)}: version must be a non-empty string, got {plugin.version!r}")
    _require(isinstance(getattr(plugin, "description", ""), str), f"{_label(plugin)}: description must be a string")


def check_kind_base(plugin: Plugin) -> None:
    """The plugin is an instance (not the class) of its kind's base in :mod:`aurora_flow.contracts`."""
    _require(not isinstance(plugin, type), f"{_label(plugin)}: pass an instance, not the class")
    kind = getattr(plugin, "kind", None)
    _require(kind in PLUGIN_KINDS, f"{_label(plugin)}: kind {kind!r} is not one of {PLUGIN_KINDS}")
    base = PLUGIN_BASES[kind]
    _require(isinstance(plugin, base), f"{_label(plugin)}: must be an instance of aurora_flow.contracts.{base.__name__}")


def check_params_model(plugin: Plugin) -> None:
    """``Params``: pydantic, ``extra='forbid'``, rejects unknown keys, defaults or documented
    required fields, and its JSON dump (of the defaults, or of the :func:`with_params` params
    when fields are required) validates back to the same value."""
    params = getattr(plugin, "Params", None)
    _require(isinstance(params, type) and issubclass(params, BaseModel),
             f"{_label(plugin)}: Params must be a pydantic BaseModel subclass (use contracts.PluginParams)")
    _require(params.model_config.get("extra") == "forbid",
             f"{_label(plugin)}: Params must forbid unknown keys (model_config extra='forbid')")
    try:
        params.model_validate({"__surely_not_a_parameter__": 1})
    except ValidationError:
        pass
    else:
        raise ContractViolation(f"{_label(plugin)}: Params accepted an unknown key")
    required = [name for name, f in params.model_fields.items() if f.is_required()]
    undocumented = [name for name in required if not params.model_fields[name].description]
    _require(not undocumented, f"{_label(plugin)}: required Params fields {undocumented} need a description")
    default = _contract_params(plugin) if required else params()
    if default is None:
        return
    dumped = default.model_dump(mode="json")
    try:
        json.dumps(dumped, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ContractViolation(f"{_label(plugin)}: default Params are not JSON data: {exc}") from None
    _require(params.model_validate(dumped) == default,
             f"{_label(plugin)}: Params JSON dump does not validate back to the same params")


# --------------------------------------------------------------------------- systems


@functools.lru_cache(maxsize=8)
def _built(plugin: Plugin) -> LinearSystem:
    data_dir = os.environ.get("AURORA_DATA_DIR")
    return _guard(plugin, "build", lambda: plugin.build(_default_params(plugin), data_dir=data_dir))


def _shape(M: Any) -> tuple[int, ...]:
    return tuple(int(s) for s in np.shape(M)) if not sp.issparse(M) else tuple(int(s) for s in M.shape)


def _finite(M: Any) -> bool:
    if M is None:
        return True
    data = M.data if sp.issparse(M) else np.asarray(M, dtype=float)
    return bool(np.all(np.isfinite(data)))


def _max_abs_diff(a: Any, b: Any) -> float:
    """max |a − b| over the entries, without densifying sparse operands."""
    d = a - b
    if sp.issparse(d):
        return float(abs(d).max()) if d.nnz else 0.0
    d = np.asarray(d, dtype=float)
    return float(np.max(np.abs(d))) if d.size else 0.0


def _probe_state(system: NonlinearSystem, scale: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    return (np.asarray(system.equilibrium(np.zeros(system.m))) + scale * rng.standard_normal(system.n),
            scale * rng.standard_normal(system.m))


def check_nonlinear_system(plugin: Plugin, system: NonlinearSystem) -> None:
    """f (N,), ∂f/∂x (N×N, matching a finite difference), ∂f/∂u (N×m), C (p×N), one finite step."""
    n, m, p = system.n, system.m, system.p
    _require(min(n, m, p) >= 1, f"{_label(plugin)}: empty system (n, m, p) = {(n, m, p)}")
    _require(_shape(system.C) == (p, n), f"{_label(plugin)}: C must be {(p, n)}, got {_shape(system.C)}")
    x, u = _probe_state(system)
    f = np.asarray(system.rhs(x, u))
    _require(f.shape == (n,) and bool(np.all(np.isfinite(f))), f"{_label(plugin)}: rhs must be finite (N,), got {f.shape}")
    J, Bu = system.jacobian(x, u), system.input_jacobian(x, u)
    _require(_shape(J) == (n, n) and _finite(J), f"{_label(plugin)}: jacobian must be finite {(n, n)}")
    _require(_shape(Bu) == (n, m) and _finite(Bu), f"{_label(plugin)}: input_jacobian must be finite {(n, m)}")
    d = np.random.default_rng(1).standard_normal(n)
    eps = 1e-6 * max(1.0, float(np.linalg.norm(x))) / float(np.linalg.norm(d))
    fd = (np.asarray(system.rhs(x + eps * d, u)) - np.asarray(system.rhs(x - eps * d, u))) / (2 * eps)
    Jd = np.asarray(J @ d)
    _require(float(np.linalg.norm(Jd - fd)) <= 1e-4 * max(float(np.linalg.norm(fd)), 1e-12),
             f"{_label(plugin)}: jacobian disagrees with a central difference of rhs")
    stepper = system.stepper(system.metadata.sample_time)
    x1 = np.asarray(stepper.step(x, u))
    _require(x1.shape == (n,) and bool(np.all(np.isfinite(x1))), f"{_label(plugin)}: one step must give a finite (N,) state")


def check_system_build(plugin: Plugin) -> None:
    """Default build: a LinearSystem with A (N×N), B (N×m), C (p×N), D, E, G consistent and finite,
    or a NonlinearSystem (:func:`check_nonlinear_system`)."""
    system = _built(plugin)
    if isinstance(system, NonlinearSystem):
        return check_nonlinear_system(plugin, system)
    _require(isinstance(system, LinearSystem),
             f"{_label(plugin)}: build must return a LinearSystem or a NonlinearSystem, got {type(system).__name__}")
    n, m, p = system.n, system.m, system.p
    _require(_shape(system.A) == (n, n), f"{_label(plugin)}: A must be square, got {_shape(system.A)}")
    _require(_shape(system.B)[0] == n, f"{_label(plugin)}: B has {_shape(system.B)[0]} rows, A has {n}")
    _require(_shape(system.C)[1] == n, f"{_label(plugin)}: C has {_shape(system.C)[1]} columns, A has {n}")
    _require(min(n, m, p) >= 1, f"{_label(plugin)}: empty system (n, m, p) = {(n, m, p)}")
    if system.D is not None:
        _require(_shape(system.D) == (p, m), f"{_label(plugin)}: D must be {(p, m)}, got {_shape(system.D)}")
    if system.E is not None:
        _require(_shape(system.E) == (n, n), f"{_label(plugin)}: E must be {(n, n)}, got {_shape(system.E)}")
    if system.G is not None:
        _require(_shape(system.G)[0] == n, f"{_label(plugin)}: G must have {n} rows, got {_shape(system.G)}")
    for name in ("A", "B", "C", "D", "E", "G"):
        _require(_finite(getattr(system, name)), f"{_label(plugin)}: {name} has non-finite entries")


def check_system_metadata(plugin: Plugin) -> None:
    """Metadata n/m/p match the matrices; positive finite time constants and sample time; limits per input."""
    system = _built(plugin)
    meta = system.metadata
    _require(isinstance(meta, SystemMetadata), f"{_label(plugin)}: metadata must be a SystemMetadata")
    _require((meta.n_states, meta.n_inputs, meta.n_outputs) == (system.n, system.m, system.p),
             f"{_label(plugin)}: metadata (n, m, p) = {(meta.n_states, meta.n_inputs, meta.n_outputs)} "
             f"but the matrices give {(system.n, system.m, system.p)}")
    for attr in ("sample_time", "dominant_time_constant", "fastest_time_constant"):
        value = getattr(meta, attr)
        _require(isinstance(value, (int, float)) and math.isfinite(value) and value > 0,
                 f"{_label(plugin)}: metadata.{attr} must be finite and > 0, got {value!r}")
    _require(meta.fastest_time_constant <= meta.dominant_time_constant,
             f"{_label(plugin)}: fastest_time_constant {meta.fastest_time_constant} exceeds "
             f"dominant_time_constant {meta.dominant_time_constant}")
    if getattr(system, "E", None) is None:
        _require(not meta.descriptor, f"{_label(plugin)}: metadata.descriptor is True but E is None")
    if meta.input_limits is not None:
        _require(len(meta.input_limits) == system.m,
                 f"{_label(plugin)}: {len(meta.input_limits)} input limits for {system.m} inputs")
        for lo, hi in meta.input_limits:
            _require(lo < hi, f"{_label(plugin)}: input limit ({lo}, {hi}) is empty")
    for attr, count in (("input_names", system.m), ("output_names", system.p),
                        ("input_units", system.m), ("output_units", system.p)):
        names = getattr(meta, attr)
        _require(not names or len(names) == count, f"{_label(plugin)}: {len(names)} {attr} for {count} channels")
    json.dumps(meta.to_dict(), allow_nan=False)


def check_system_outline(plugin: Plugin) -> None:
    """What ``outline`` promises before building (validation relies on it) is what ``build`` gives:
    the same N and the same parameter names, where the outline says."""
    data_dir = os.environ.get("AURORA_DATA_DIR")
    outline = _guard(plugin, "outline", lambda: plugin.outline(_default_params(plugin), data_dir=data_dir))
    system = _built(plugin)
    if outline.n_states is not None:
        _require(outline.n_states == system.n, f"{_label(plugin)}: outline says N = {outline.n_states}, build gives {system.n}")
    if outline.parameters is not None:
        built = tuple(p.name for p in system.parameters)
        _require(tuple(outline.parameters) == built,
                 f"{_label(plugin)}: outline declares parameters {outline.parameters}, build gives {built}")


def check_system_params_for(plugin: Plugin) -> None:
    """Params ``params_for`` proposes for stated facts build a model with exactly those facts."""
    for facts in ({"n_inputs": 3, "n_outputs": None, "n_states": None}, {"n_inputs": 2, "n_outputs": 2, "n_states": 64}):
        overrides = plugin.params_for(facts)
        if not overrides:
            continue
        params = plugin.Params.model_validate(overrides)
        system = _guard(plugin, "build", lambda: plugin.build(params, data_dir=os.environ.get("AURORA_DATA_DIR")))
        got = {"n_inputs": system.m, "n_outputs": system.p, "n_states": system.n}
        wrong = {k: (v, got[k]) for k, v in facts.items() if v is not None and got[k] != v}
        _require(not wrong, f"{_label(plugin)}: params_for({facts}) → {overrides} builds {wrong} (stated, built)")


def check_system_parameters(plugin: Plugin) -> None:
    """Parameter terms fit their matrices; ``at({p: 1})`` is the identity, ``at({p: 1.2})`` changes
    the model and ``at({p: 1.2}).at({p: 1})`` returns to nominal."""
    system = _built(plugin)
    names = [p.name for p in system.parameters]
    _require(len(set(names)) == len(names), f"{_label(plugin)}: duplicate parameter names {names}")
    for param in system.parameters:
        where = f"{_label(plugin)}: parameter {param.name!r}"
        _require(isinstance(param, PhysicalParameter), f"{where}: must be a PhysicalParameter")
        _require(math.isfinite(param.nominal), f"{where}: nominal value must be finite")
        if isinstance(system, NonlinearSystem):
            _check_nonlinear_parameter(system, param.name, where)
            continue
        _require(len(param.terms) >= 1, f"{where}: declares no affine terms")
        for term in param.terms:
            _require(term.matrix in ("A", "B", "E"), f"{where}: term acts on unknown matrix {term.matrix!r}")
            _require(term.function in SCALE_FUNCTIONS,
                     f"{where}: unknown scale function {term.function!r} (known: {', '.join(SCALE_FUNCTIONS)})")
            base = getattr(system, term.matrix)
            _require(base is not None, f"{where}: term acts on {term.matrix} but the system has none")
            _require(_shape(term.operator) == _shape(base),
                     f"{where}: operator on {term.matrix} has shape {_shape(term.operator)}, {term.matrix} has {_shape(base)}")
        same = system.at({param.name: 1.0})
        for mat in ("A", "B", "E"):
            if getattr(system, mat) is not None:
                _require(_max_abs_diff(getattr(system, mat), getattr(same, mat)) == 0.0,
                         f"{where}: at({{{param.name!r}: 1.0}}) changed {mat}")
        moved = system.at({param.name: 1.2})
        change = max(_max_abs_diff(getattr(system, mat), getattr(moved, mat))
                     for mat in ("A", "B", "E") if getattr(system, mat) is not None)
        _require(change > 0.0, f"{where}: at({{{param.name!r}: 1.2}}) left A, B and E unchanged")
        back = moved.at({param.name: 1.0})
        for mat in ("A", "B", "E"):
            a = getattr(system, mat)
            if a is not None:
                scale = max(_max_abs_diff(a, 0 * a), 1e-300)
                _require(_max_abs_diff(a, getattr(back, mat)) <= 1e-10 * scale,
                         f"{where}: at(1.2) then at(1.0) does not return to nominal {mat}")


def _check_nonlinear_parameter(system: NonlinearSystem, name: str, where: str) -> None:
    x, u = _probe_state(system)
    f0 = np.asarray(system.rhs(x, u))
    _require(np.array_equal(np.asarray(system.at({name: 1.0}).rhs(x, u)), f0), f"{where}: at({{{name!r}: 1.0}}) changed f")
    moved = system.at({name: 1.2})
    _require(not np.array_equal(np.asarray(moved.rhs(x, u)), f0), f"{where}: at({{{name!r}: 1.2}}) left f unchanged")
    back = np.asarray(moved.at({name: 1.0}).rhs(x, u))
    _require(float(np.max(np.abs(back - f0))) <= 1e-10 * max(float(np.max(np.abs(f0))), 1e-300),
             f"{where}: at(1.2) then at(1.0) does not return to nominal f")


def check_system_pickles(plugin: Plugin) -> None:
    """The built system pickles and round-trips (the cache stores artifacts by pickle)."""
    system = _built(plugin)
    again = pickle.loads(pickle.dumps(system))
    same = (np.array_equal(np.asarray(again.rhs(*_probe_state(system))), np.asarray(system.rhs(*_probe_state(system))))
            if isinstance(system, NonlinearSystem) else _shape(again.A) == _shape(system.A))
    _require(again.metadata == system.metadata and same, f"{_label(plugin)}: system does not round-trip through pickle")


# --------------------------------------------------------------------------- excitations


def _generate(plugin: Plugin, n_inputs: int, n_steps: int, seed: int, amplitude: np.ndarray) -> ExcitationSignal:
    params = _default_params(plugin)
    return _guard(plugin, "generate", lambda: plugin.generate(params, n_inputs, n_steps, 0.05, seed, amplitude))


def check_excitation_signal(plugin: Plugin) -> None:
    """``generate`` returns an ExcitationSignal with finite U of shape (K, m), within the amplitude."""
    amplitude = np.array([0.5, 2.0, 1.0])
    for n_inputs, n_steps in ((3, 400), (1, 37)):
        amp = amplitude[:n_inputs]
        signal = _generate(plugin, n_inputs, n_steps, 0, amp)
        _require(isinstance(signal, ExcitationSignal), f"{_label(plugin)}: generate must return an ExcitationSignal")
        U = np.asarray(signal.U)
        _require(U.shape == (n_steps, n_inputs), f"{_label(plugin)}: U must have shape {(n_steps, n_inputs)}, got {U.shape}")
        _require(bool(np.all(np.isfinite(U))), f"{_label(plugin)}: U has non-finite entries")
        _require(math.isclose(signal.sample_time, 0.05), f"{_label(plugin)}: sample_time changed to {signal.sample_time}")
        peak = np.max(np.abs(U), axis=0)
        _require(bool(np.all(peak <= amp * (1 + 1e-9))),
                 f"{_label(plugin)}: |U| per channel {peak.tolist()} exceeds the amplitude {amp.tolist()}")
        _require(bool(np.all(peak > 0)), f"{_label(plugin)}: some channel is identically zero")


def check_excitation_seeds(plugin: Plugin) -> None:
    """Same seed → the same signal; another seed → another signal. A seed-free signal (step,
    impulse) declares ``randomized = False``; undeclared, it is a skip, with ``randomized = True`` a violation."""
    amp = np.array([1.0, 1.0])
    first, again = _generate(plugin, 2, 300, 3, amp), _generate(plugin, 2, 300, 3, amp)
    _require(np.array_equal(first.U, again.U), f"{_label(plugin)}: generate is not deterministic for a fixed seed")
    declared = getattr(plugin, "randomized", None)
    if declared is False:
        return
    others = [_generate(plugin, 2, 300, seed, amp).U for seed in (4, 5)]
    if all(np.array_equal(first.U, U) for U in others):
        if declared is None:  # a step or impulse is legitimately seed-free: say so, do not fail
            raise CheckSkipped(f"{_label(plugin)}: the signal does not depend on the seed; declare the class "
                               "attribute randomized = False to confirm (True to require seed dependence)")
        raise ContractViolation(f"{_label(plugin)}: seeds 3, 4 and 5 give the same signal although randomized = True")


# --------------------------------------------------------------------------- ROM methods


def _reduce(plugin: Plugin) -> tuple[Any, Any, Dataset]:
    if getattr(plugin, "requires", "linear") == "semilinear":
        system, data = _tiny_semilinear()
    else:
        system, data, _ = _tiny()
    params = _default_params(plugin)
    rom = _guard(plugin, "reduce", lambda: plugin.reduce(system, data, params, data.sample_time))
    return rom, system, data


def check_rom_reduce(plugin: Plugin) -> None:
    """``reduce`` on the tiny rod (the semilinear one for ``requires = "semilinear"``) gives a
    LinearROM with consistent shapes, finite Ad/Bd and the right Ts — or another ReducedModel
    whose step, output, projection, lifting and linearization have those shapes."""
    rom, system, data = _reduce(plugin)
    if not isinstance(rom, LinearROM):
        return _check_reduced_model(plugin, rom, system, data)
    r, n, m, p = rom.order, system.n, system.m, system.p
    _require(1 <= r <= n, f"{_label(plugin)}: order {r} outside [1, {n}]")
    expected = {"Ad": (r, r), "Bd": (r, m), "Cr": (p, r), "Dr": (p, m)}
    for attr, shape in expected.items():
        _require(np.shape(getattr(rom, attr)) == shape, f"{_label(plugin)}: {attr} must be {shape}, got {np.shape(getattr(rom, attr))}")
    if rom.Ar is not None and np.size(rom.Ar):
        _require(np.shape(rom.Ar) == (r, r) and np.shape(rom.Br) == (r, m),
                 f"{_label(plugin)}: continuous Ar/Br must be {(r, r)}/{(r, m)}")
    if rom.Er is not None:
        _require(np.shape(rom.Er) == (r, r), f"{_label(plugin)}: Er must be {(r, r)}")
    for attr in ("basis", "left_basis"):
        basis = getattr(rom, attr)
        if basis is not None:
            _require(np.shape(basis) == (n, r), f"{_label(plugin)}: {attr} must be {(n, r)}, got {np.shape(basis)}")
    for attr in ("Ad", "Bd", "Cr", "Dr"):
        _require(bool(np.all(np.isfinite(getattr(rom, attr)))), f"{_label(plugin)}: {attr} has non-finite entries")
    _require(math.isclose(rom.sample_time, data.sample_time), f"{_label(plugin)}: ROM sample_time {rom.sample_time} "
             f"differs from the requested {data.sample_time}")
    _require(isinstance(rom.method, str) and bool(rom.method), f"{_label(plugin)}: ROM method must be named")


def _check_reduced_model(plugin: Plugin, rom: Any, system: Any, data: Dataset) -> None:
    for attr in ("order", "sample_time", "method", "info", "step", "output", "project", "lift", "linearize"):
        _require(hasattr(rom, attr), f"{_label(plugin)}: a ReducedModel needs {attr!r} ({type(rom).__name__} lacks it)")
    r, n, m, p = rom.order, system.n, system.m, system.p
    _require(1 <= r <= n, f"{_label(plugin)}: order {r} outside [1, {n}]")
    r0 = rom.project(data.train.X[:, -1])
    _require(np.shape(r0) == (r,), f"{_label(plugin)}: project must give ({r},), got {np.shape(r0)}")
    _require(np.shape(rom.lift(r0)) == (n,), f"{_label(plugin)}: lift must give ({n},)")
    r1, y = np.asarray(rom.step(r0, np.zeros(m))), np.asarray(rom.output(r0))
    _require(r1.shape == (r,) and bool(np.all(np.isfinite(r1))), f"{_label(plugin)}: step must give a finite ({r},)")
    _require(y.shape == (p,), f"{_label(plugin)}: output must give ({p},), got {y.shape}")
    lin = rom.linearize(r0, np.zeros(m))
    _require(isinstance(lin, LinearROM) and np.shape(lin.Ad) == (r, r) and np.shape(lin.Bd) == (r, m)
             and np.shape(lin.Cr) == (p, r), f"{_label(plugin)}: linearize must give a ({r}, {m}, {p}) LinearROM")
    _require(math.isclose(rom.sample_time, data.sample_time), f"{_label(plugin)}: ROM sample_time {rom.sample_time} "
             f"differs from the requested {data.sample_time}")
    _require(isinstance(rom.method, str) and bool(rom.method), f"{_label(plugin)}: ROM method must be named")


def check_rom_artifact(plugin: Plugin) -> None:
    """The ROM pickles exactly and its ``info`` is JSON-ready (arrays allowed) for run.json."""
    rom, _, data = _reduce(plugin)
    again = pickle.loads(pickle.dumps(rom))
    if isinstance(rom, LinearROM):
        same = np.array_equal(again.Ad, rom.Ad) and np.array_equal(again.Bd, rom.Bd)
    else:
        r0, u0 = rom.project(data.train.X[:, -1]), np.ones(data.train.U.shape[1])
        same = np.array_equal(np.asarray(again.step(r0, u0)), np.asarray(rom.step(r0, u0)))
    _require(same, f"{_label(plugin)}: ROM does not round-trip through pickle")
    _require(isinstance(rom.info, Mapping), f"{_label(plugin)}: info must be a mapping")
    try:
        json.dumps({k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in rom.info.items()})
    except (TypeError, ValueError) as exc:
        raise ContractViolation(f"{_label(plugin)}: ROM info is not JSON-ready: {exc}") from None


# --------------------------------------------------------------------------- controllers


def tiny_lagrangian() -> tuple[Any, Dataset, Any]:
    """The registered ``panda`` at 1 ms with its rigid Lagrangian ROM (``second_order_galerkin``,
    ``elastic_modes = 0``), and a 20-sample dataset from its trim: the smallest mechanical model
    aurora-flow ships, for controllers that need a rigid-body structure. Needs the ``robots``
    extra (pin, example-robot-data)."""
    from aurora_flow.registry import default_registry
    from aurora_flow.stages.plant import initial_state

    registry = default_registry()
    arm = registry.get("system", "panda")
    system = arm.build(arm.Params(sample_time=1e-3))
    reductor = registry.get("rom_method", "second_order_galerkin")
    x0 = initial_state(system)
    X = np.repeat(x0[:, None], 21, axis=1)
    run = Trajectory(t=np.arange(21) * 1e-3, U=np.zeros((20, system.m)), X=X, Y=np.asarray(system.C @ X).T)
    data = Dataset(train=run, validation=run, sample_time=1e-3, excitation="none (the trim)")
    rom = reductor.reduce(system, data, reductor.Params(elastic_modes=0), 1e-3)
    return system, data, rom


def closed_loop_dataset(system: Any, controller: Controller, reference: Mapping[str, Any], duration: float) -> Dataset:
    """A Dataset recorded from ``controller`` tracking ``reference`` on ``system`` for ``duration``
    seconds (the evaluation's scenario runner, full state kept): training data for a design that
    needs motion a trim cannot give (e.g. an NMPC's output weights and noise sizing on a robot)."""
    from aurora_flow.stages import runner

    config = {"scenario": {"name": "train", "perturbation": {}, "seed": 0, "reference": dict(reference)},
              "reference": dict(reference), "noise_std": 0.0, "duration": duration}
    signals = runner.scenario_signals(config, system, controller.sample_time)
    states: list[np.ndarray] = []
    policy = controller.policy()

    def record(k: int, x: np.ndarray, y: np.ndarray, u: np.ndarray, y_ref: np.ndarray) -> None:
        states.append(np.array(x, dtype=float))

    loop = runner.run(signals, policy, observers=(record,))
    if not loop.stable:
        raise RuntimeError("closed_loop_dataset: the recording loop diverged")
    X = np.column_stack(states + [states[-1]])
    Ts = controller.sample_time
    run = Trajectory(t=np.arange(X.shape[1]) * Ts, U=loop.U, X=X, Y=np.asarray(system.C @ X).T)
    return Dataset(train=run, validation=run, sample_time=Ts, excitation=f"closed loop of {controller.name}")


def _design(plugin: Plugin) -> tuple[Controller, Any, Any]:
    if getattr(plugin, "requires", "linear") == "lagrangian":
        system, data, rom = _guard(plugin, "the Lagrangian fixture", tiny_lagrangian)
    else:
        system, data, rom = _tiny()
    params = _default_params(plugin)
    controller = _guard(plugin, "design", lambda: plugin.design(rom, data, system.metadata, params))
    return controller, system, rom


def check_controller_design(plugin: Plugin) -> None:
    """``design`` returns a picklable Controller with a positive sample time and a JSON summary."""
    controller, _, rom = _design(plugin)
    _require(isinstance(controller, Controller), f"{_label(plugin)}: design must return a contracts.Controller")
    _require(isinstance(controller.sample_time, float | int) and controller.sample_time > 0,
             f"{_label(plugin)}: controller sample_time must be > 0")
    again = pickle.loads(pickle.dumps(controller))
    _require(type(again) is type(controller), f"{_label(plugin)}: controller does not round-trip through pickle")
    try:
        json.dumps(controller.summary(), default=lambda v: v.tolist() if hasattr(v, "tolist") else str(v))
    except (TypeError, ValueError) as exc:
        raise ContractViolation(f"{_label(plugin)}: summary() is not JSON-ready: {exc}") from None


def _run_policy(controller: Controller, system: Any, steps: int) -> list[np.ndarray]:
    policy = controller.policy()
    for attr in ("reset", "step"):
        _require(callable(getattr(policy, attr, None)), f"policy has no {attr}()")
    nonlinear = isinstance(system, NonlinearSystem)
    x = np.asarray(system.equilibrium(np.zeros(system.m)), dtype=float) if nonlinear else np.zeros(system.n)
    y0 = np.asarray(system.C @ x).ravel()
    policy.reset(y0, x)
    y_ref = y0 + 0.01 if nonlinear else np.ones(system.p)
    stepper = system.stepper(controller.sample_time) if nonlinear else None
    out = []
    for k in range(steps):
        u = np.asarray(policy.step(np.asarray(system.C @ x).ravel(), y_ref, x, t=k * controller.sample_time))
        out.append(u)
        x = stepper.step(x, u) if nonlinear else x + 0.01 * np.asarray(system.B @ u).ravel()
    _ = policy.state_estimate
    return out


def check_controller_policy(plugin: Plugin) -> None:
    """``policy().step`` returns finite (m,) inputs; two fresh policies start from the same state."""
    controller, system, _ = _design(plugin)
    first = _run_policy(controller, system, 5)
    for u in first:
        _require(u.shape == (system.m,), f"{_label(plugin)}: policy step returned shape {u.shape}, expected {(system.m,)}")
        _require(bool(np.all(np.isfinite(u))), f"{_label(plugin)}: policy step returned non-finite input")
    second = _run_policy(controller, system, 5)
    _require(all(np.allclose(a, b, rtol=1e-9, atol=1e-12) for a, b in zip(first, second)),
             f"{_label(plugin)}: policy() does not return fresh, independent runtime state")


def check_controller_loop(plugin: Plugin) -> None:
    """``closed_loop_matrix`` is square and finite; ``loop_state_space`` is (q×q, q×m, m×q, m×m)."""
    controller, system, _ = _design(plugin)
    Acl = np.asarray(controller.closed_loop_matrix())
    _require(Acl.ndim == 2 and Acl.shape[0] == Acl.shape[1] and Acl.shape[0] >= 1,
             f"{_label(plugin)}: closed_loop_matrix must be square, got {Acl.shape}")
    _require(bool(np.all(np.isfinite(Acl))), f"{_label(plugin)}: closed_loop_matrix has non-finite entries")
    AL, BL, CL, DL = (np.atleast_2d(np.asarray(M, dtype=float)) for M in controller.loop_state_space())
    # broken at the plant input, or a cascade's at the command of its inner loop u = F_ref v − F_y y
    q, m = AL.shape[0], system.m if controller.loop_period == 1 else controller.inner_loop()[0].shape[1]
    shapes = {"A_L": (AL.shape, (q, q)), "B_L": (BL.shape, (q, m)), "C_L": (CL.shape, (m, q)), "D_L": (DL.shape, (m, m))}
    for name, (got, want) in shapes.items():
        _require(got == want, f"{_label(plugin)}: loop_state_space {name} has shape {got}, expected {want}")


# --------------------------------------------------------------------------- LLM backends


#: The (question, options, context) that :func:`check_llm_choose` asks, e.g. to record a transcript.
LLM_CHOOSE_CASES: tuple[tuple[str, tuple[str, ...], Mapping[str, Any]], ...] = (
    ("excitation", ("prbs", "multisine", "chirp"), {"rom_method": "pod_galerkin", "preferred_excitation": "prbs"}),
    ("excitation", ("multisine", "chirp"), {"rom_method": "pod_galerkin", "preferred_excitation": "prbs"}),
)


def check_llm_choose(plugin: Plugin) -> None:
    """``choose`` answers the excitation question with a Decision among the options, with a rationale."""
    params = _default_params(plugin)
    for question, choices, context in LLM_CHOOSE_CASES:
        options = list(choices)
        decision = _guard(plugin, "choose", lambda: plugin.choose(question, options, dict(context), params))
        _require(isinstance(decision, Decision), f"{_label(plugin)}: choose must return a Decision")
        _require(decision.choice in options, f"{_label(plugin)}: choice {decision.choice!r} not among {options}")
        _require(decision.question == question, f"{_label(plugin)}: Decision.question must echo the question")
        _require(isinstance(decision.rationale, str) and bool(decision.rationale.strip()),
                 f"{_label(plugin)}: Decision needs a rationale")


# --------------------------------------------------------------------------- executors


def square_task(x: int) -> int:
    """A picklable top-level task used by the executor check."""
    return x * x


def check_executor_run_tasks(plugin: Plugin) -> None:
    """``run_tasks`` yields every index exactly once with ``fn(task)``; no tasks → nothing."""
    params = _default_params(plugin)
    tasks = list(range(5))
    results = list(_guard(plugin, "run_tasks", lambda: list(plugin.run_tasks(square_task, tasks, params))))
    indices = [i for i, _ in results]
    _require(sorted(indices) == tasks, f"{_label(plugin)}: yielded indices {indices}, expected each of {tasks} once")
    for index, value in results:
        _require(value == square_task(tasks[index]), f"{_label(plugin)}: task {index} gave {value!r}")
    _require(list(plugin.run_tasks(square_task, [], params)) == [], f"{_label(plugin)}: no tasks must yield nothing")


def check_stage_module(plugin: Plugin) -> None:
    """``module`` is an importable module with a callable ``run(config, inputs)``."""
    module_name = getattr(plugin, "module", None)
    _require(isinstance(module_name, str) and bool(module_name), f"{_label(plugin)}: module must name a module")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        _require(exc.name != module_name, f"{_label(plugin)}: no module named {module_name!r}")
        package = _missing_optional_package(exc)
        if package is None:
            raise ContractViolation(f"{_label(plugin)}: importing {module_name!r} raised {exc}, and that "
                                    "package is installed: not a missing optional package") from exc
        raise CheckSkipped(f"{_label(plugin)}: module needs the optional package {package!r}: {exc}") from None
    run = getattr(module, "run", None)
    _require(callable(run), f"{_label(plugin)}: module {module_name!r} has no callable run(config, inputs)")
    names = list(inspect.signature(run).parameters)
    _require(len(names) >= 2, f"{_label(plugin)}: {module_name}.run must take (config, inputs), takes {names}")


# --------------------------------------------------------------------------- collection


GENERIC_CHECKS: tuple[Check, ...] = (check_class_attributes, check_kind_base, check_params_model)

KIND_CHECKS: dict[str, tuple[Check, ...]] = {
    "system": (check_system_build, check_system_metadata, check_system_outline, check_system_params_for,
               check_system_parameters, check_system_pickles),
    "excitation": (check_excitation_signal, check_excitation_seeds),
    "rom_method": (check_rom_reduce, check_rom_artifact),
    "controller": (check_controller_design, check_controller_policy, check_controller_loop),
    "llm_backend": (check_llm_choose,),
    "executor": (check_executor_run_tasks,),
    "stage": (check_stage_module,),
}


def checks_for(plugin: Plugin) -> list[Check]:
    """The generic checks, then those of the plugin's kind."""
    return list(GENERIC_CHECKS) + list(KIND_CHECKS.get(getattr(plugin, "kind", ""), ()))


def check_plugin(plugin: Plugin) -> list[str]:
    """Run every check on ``plugin``; the list of violations (empty when compliant).

    Skipped checks (absent benchmark data or a missing optional package) are reported as ``"skipped: …"``.
    Unexpected exceptions from the plugin count as violations.
    """
    problems: list[str] = []
    for check in checks_for(plugin):
        try:
            check(plugin)
        except CheckSkipped as exc:
            problems.append(f"skipped: {check.__name__}: {exc}")
        except ContractViolation as exc:
            problems.append(f"{check.__name__}: {exc}")
        except Exception as exc:  # noqa: BLE001 - a crashing plugin violates its contract
            problems.append(f"{check.__name__}: {_label(plugin)} raised {type(exc).__name__}: {exc}")
    return problems


def _pytest_check(check: Check) -> Check:
    @functools.wraps(check)
    def run(plugin: Plugin) -> None:
        import pytest

        try:
            check(plugin)
        except CheckSkipped as exc:
            pytest.skip(str(exc))

    return run


def parametrize_with_checks(plugins: Iterable[Plugin]) -> Any:
    """A ``pytest.mark.parametrize("plugin, check", ...)`` over every (plugin, check) pair,
    with ids ``<kind>:<name>-<check>``; a :class:`CheckSkipped` becomes ``pytest.skip``."""
    import pytest

    cases = []
    for plugin in plugins:
        for check in checks_for(plugin):
            ident = f"{getattr(plugin, 'kind', '?')}:{getattr(plugin, 'name', type(plugin).__name__)}-{check.__name__}"
            cases.append(pytest.param(plugin, _pytest_check(check), id=ident))
    return pytest.mark.parametrize("plugin, check", cases)


# --------------------------------------------------------------------------- pipelines


def small_pipeline_yaml(
    name: str = "small-demo",
    *,
    n: int = 10,
    excitation: str = "auto",
    rom: str = "pod_galerkin",
    rom_params: str = "{energy: 0.995}",
    controller: str = "lqr",
    data_duration: float = 10.0,
    eval_duration: float = 10.0,
    executor: str = "serial",
) -> str:
    """A fast variant of ``pipelines/demo.yaml`` (heat2d n×n, short experiments, three scenarios,
    no plot) as YAML text, for trying a plugin in a whole pipeline; swap in your plugin's name.
    Its coarse grid fails the ROM and control checks and its default-tuned loop tracks no better
    than a zero output, so it sets ``enforce: false`` and a ``performance_limit`` of 1000 % on
    purpose: they are reported, and the run exits 0 (the CLI's exit 3 is for what a pipeline
    enforces)."""
    return f"""\
name: {name}
system:
  plugin: heat2d
  params: {{n: {n}, conductivity: 0.01}}
data:
  excitation: {{plugin: {excitation}}}
  amplitude: 0.5
  duration: {data_duration}
rom:
  plugin: {rom}
  params: {rom_params}
  validation: {{enforce: false}}
control:
  plugin: {controller}
  params: {{}}
  verification: {{enforce: false}}
evaluation:
  duration: {eval_duration}
  reference: {{kind: step, amplitude: 1.0, start: 1.0}}
  noise_std: 0.005
  performance_limit: 1000.0
  plot: false
  scenarios:
    - {{name: nominal}}
    - {{name: conductivity-20pct, perturbation: {{conductivity: 0.8}}}}
    - {{name: conductivity+20pct, perturbation: {{conductivity: 1.2}}}}
executor: {{plugin: {executor}}}
"""
