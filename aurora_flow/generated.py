"""Generated plugins: the Code node's artifact, and the plugins that stand for it in this process.

Trust boundary: this process never imports, ``exec``s or unpickles generated code. A
:class:`GeneratedModule` (the judged source and its SHA-256) is used through a
:class:`PluginWorker` — one sandboxed worker process (:mod:`aurora_flow.sandbox.worker`,
bubblewrap and tree limits) per module and process — and :func:`plugin_of` returns a
*stand-in* plugin of the same kind, name, version and Params fields, whose methods send
their inputs to the worker and rebuild the answer from arrays into the contract's own
dataclasses (:mod:`aurora_flow.sandbox.wire`). So a generated system, excitation or ROM method
gives this process a plain ``LinearSystem`` / ``ExcitationSignal`` / ``LinearROM``; a generated
controller gives a :class:`SandboxedController`, whose matrices were computed in the worker
and whose policies step in a worker, one request per ``step`` (its round-trip time is in the
scenario report, ``controller_stats``). Its pickle holds the
controller's own pickle as opaque bytes, which only a worker unpickles.

Params are validated by the plugin's own Params in the worker: the stand-in's Params model
has the same fields (typed ``Any``) and asks the worker for the canonical values.
"""

from __future__ import annotations

import atexit
import hashlib
import threading
import time
import types
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from pydantic import Field, create_model, model_validator

from aurora_flow import contracts
from aurora_flow.algorithms.metrics import median_and_p95
from aurora_flow.sandbox import Limits, SandboxedProcess, SandboxError, SandboxResult
from aurora_flow.sandbox.process import python_argv

WORKER_BOOT = "from aurora_flow.sandbox.worker import main\nmain()\n"


@dataclass(frozen=True)
class GeneratedModule:
    """A judged plugin module: its kind, plugin name, source, content hash and the limits of its workers."""

    kind: str
    name: str
    source: str
    sha256: str
    limits: Limits = Limits()


def sha256_of(source: str) -> str:
    return hashlib.sha256(source.encode("utf-8")).hexdigest()


class GeneratedCodeError(RuntimeError):
    """The generated code raised in its worker: its exception type, message and traceback (as text)."""

    def __init__(self, error: Mapping[str, Any]) -> None:
        self.type = str(error.get("type", "Error"))
        self.message = str(error.get("message", ""))
        self.traceback = str(error.get("traceback", ""))
        super().__init__(f"{self.type}: {self.message}")


# --------------------------------------------------------------------------- the worker


class PluginWorker:
    """One sandboxed worker hosting one generated module; started on first use, thread-safe."""

    def __init__(self, module: GeneratedModule, limits: Limits = Limits(), allow_weak: bool = False) -> None:
        self.module, self.limits, self.allow_weak = module, limits, allow_weak
        self._proc: SandboxedProcess | None = None
        self._lock = threading.Lock()
        self.description: dict[str, Any] | None = None
        self.restored: dict[bytes, int] = {}  # controller pickle -> handle in this worker
        self.result: SandboxResult | None = None

    def start(self) -> dict[str, Any]:
        """Start the worker and load the module; its answer to ``load`` (see the worker's docstring)."""
        with self._lock:
            if self.description is None:
                self._proc = SandboxedProcess(python_argv(WORKER_BOOT), self.limits, channel=True,
                                              allow_weak=self.allow_weak)
                m = self.module
                self.description = self._ask({"op": "load", "source": m.source, "sha256": m.sha256,
                                              "kind": m.kind, "name": m.name or None})
        return self.description

    def call(self, op: str, **args: Any) -> Any:
        self.start()
        with self._lock:
            return self._ask({"op": op, **args})

    def _ask(self, message: dict[str, Any]) -> Any:
        if self._proc is None:
            raise SandboxError("the worker was closed")
        reply = self._proc.request(message)
        if not isinstance(reply, dict) or ("ok" not in reply and "error" not in reply):
            self._proc.kill()
            raise SandboxError("protocol: the worker's answer is neither ok nor error")
        if "error" in reply:
            raise GeneratedCodeError(reply["error"] if isinstance(reply["error"], dict) else {})
        return reply["ok"]

    @property
    def isolation(self) -> dict[str, str]:
        return self._proc.isolation.to_dict() if self._proc is not None else {}

    def close(self) -> SandboxResult | None:
        with self._lock:
            if self._proc is not None:
                self.result = self._proc.close()
                self._proc = None
        return self.result


_WORKERS: dict[tuple[str, str, str], PluginWorker] = {}
_WORKERS_LOCK = threading.Lock()


def worker_for(module: GeneratedModule, limits: Limits = Limits(), allow_weak: bool = False) -> PluginWorker:
    """This process's worker for ``module`` (one per module, kind and name; closed at exit)."""
    key = (module.sha256, module.kind, module.name)
    with _WORKERS_LOCK:
        worker = _WORKERS.get(key)
        if worker is None or (worker._proc is None and worker.description is not None):
            worker = _WORKERS[key] = PluginWorker(module, limits, allow_weak)
        return worker


@atexit.register
def close_workers() -> None:
    with _WORKERS_LOCK:
        workers = list(_WORKERS.values())
        _WORKERS.clear()
    for worker in workers:
        worker.close()


# --------------------------------------------------------------------------- stand-in plugins


class WorkerParams(contracts.PluginParams):
    """Params of a stand-in plugin: the generated Params' fields, validated by the worker."""

    worker: ClassVar[PluginWorker | None] = None

    @model_validator(mode="before")
    @classmethod
    def _validate_in_worker(cls, data: Any) -> Any:
        if cls.worker is None or not isinstance(data, Mapping) or set(data) - set(cls.model_fields):
            return data  # unknown keys: pydantic's extra='forbid' says so
        try:
            return cls.worker.call("params", values=dict(data))
        except GeneratedCodeError as exc:
            raise ValueError(exc.message) from None


def _params_model(worker: PluginWorker, name: str, fields: list[dict[str, Any]]) -> type[WorkerParams]:
    spec: dict[str, Any] = {}
    for f in fields:
        default = ... if f["required"] else f["default"]
        spec[str(f["name"])] = (Any, Field(default=default, description=str(f["description"]) or None))
    model = create_model(f"{name}_Params", __base__=WorkerParams, **spec)
    model.worker = worker
    return model


class StandIn:
    """Base of the stand-in plugins: a generated plugin's face in this process, its worker behind."""

    worker: ClassVar[PluginWorker]

    def _params(self, params: contracts.PluginParams) -> dict[str, Any]:
        return params.model_dump(mode="json")


class SandboxedSystem(StandIn, contracts.SystemPlugin):
    def build(self, params: contracts.PluginParams, data_dir: str | None = None) -> contracts.LinearSystem:
        return _expect(self.worker.call("build", params=self._params(params)), contracts.LinearSystem, "build")


class SandboxedExcitation(StandIn, contracts.ExcitationPlugin):
    def generate(self, params: contracts.PluginParams, n_inputs: int, n_steps: int, sample_time: float, seed: int,
                 amplitude: np.ndarray) -> contracts.ExcitationSignal:
        out = self.worker.call("generate", params=self._params(params), n_inputs=int(n_inputs), n_steps=int(n_steps),
                               sample_time=float(sample_time), seed=int(seed), amplitude=np.asarray(amplitude, float))
        return _expect(out, contracts.ExcitationSignal, "generate")


class SandboxedROMMethod(StandIn, contracts.ROMMethodPlugin):
    def reduce(self, system: contracts.LinearSystem, data: contracts.Dataset, params: contracts.PluginParams,
               sample_time: float) -> contracts.LinearROM:
        out = self.worker.call("reduce", system=system, data=data, params=self._params(params),
                               sample_time=float(sample_time))
        return _expect(out, contracts.LinearROM, "reduce")


class SandboxedControllerPlugin(StandIn, contracts.ControllerPlugin):
    def design(self, rom: contracts.LinearROM, data: contracts.Dataset, system: contracts.SystemMetadata,
               params: contracts.PluginParams) -> SandboxedController:
        made = self.worker.call("design", rom=rom, data=data, metadata=system, params=self._params(params))
        return SandboxedController(self.worker.module, self.worker.limits, self.worker.allow_weak, made)


_STAND_INS: dict[str, type[StandIn]] = {"system": SandboxedSystem, "excitation": SandboxedExcitation,
                                         "rom_method": SandboxedROMMethod, "controller": SandboxedControllerPlugin}


def _expect(value: Any, cls: type, method: str) -> Any:
    if not isinstance(value, cls):
        raise TypeError(f"{method} returned {type(value).__name__}, not {cls.__name__}")
    return value


def stand_in(worker: PluginWorker) -> Any:
    """The stand-in plugin for the worker's module (starts the worker; :class:`GeneratedCodeError`,
    :class:`~aurora_flow.sandbox.SandboxError` if it does not load; ``LookupError`` if the module
    has no single plugin of its kind and name)."""
    described = worker.start()
    chosen = described.get("chosen")
    if not chosen:
        found = [(p["kind"], p["name"]) for p in described.get("plugins", [])]
        wanted = f" named {worker.module.name!r}" if worker.module.name else ""
        raise LookupError(f"expected one {worker.module.kind} plugin{wanted}, got {found}")
    name = str(chosen["name"])
    base = _STAND_INS[worker.module.kind]
    flags = {k: v for k, v in dict(chosen.get("attributes") or {}).items()
             if isinstance(v, (bool, int, float, str)) and str(k).isidentifier() and k != "kind"
             and (not hasattr(base, k) or isinstance(getattr(base, k), (bool, int, float, str)))}
    cls = type(f"Sandboxed_{name}", (base,), {**flags,
        "name": name, "version": str(chosen["version"]), "description": str(chosen["description"]),
        "Params": _params_model(worker, name, list(chosen["params"])), "worker": worker,
        "__module__": __name__})
    return cls()


def plugin_of(module: GeneratedModule, allow_weak: bool = False) -> Any:
    """The stand-in plugin of a validated module, backed by this process's worker for it."""
    return stand_in(worker_for(module, module.limits, allow_weak))


def as_module(plugin: Any, sha256: str) -> types.ModuleType:
    """A (trusted, in-memory) plugin module returning ``plugin``, for ``Registry.register_module``."""
    from aurora_flow.hookspecs import hookimpl

    module = types.ModuleType(f"aurora_sandboxed_{sha256[:16]}")
    hook = {"system": "aurora_systems", "excitation": "aurora_excitations", "rom_method": "aurora_rom_methods",
            "controller": "aurora_controllers"}[plugin.kind]
    setattr(module, hook, hookimpl(lambda: [plugin]))
    getattr(module, hook).__name__ = hook
    return module


# --------------------------------------------------------------------------- generated controllers


class SandboxedController(contracts.Controller):
    """A controller designed in a worker: its matrices as arrays, its policies stepped in a worker."""

    def __init__(self, module: GeneratedModule, limits: Limits, allow_weak: bool, made: Mapping[str, Any]) -> None:
        self.module, self.limits, self.allow_weak = module, limits, allow_weak
        self.name = str(made["name"]) or module.name
        self.sample_time = float(made["sample_time"])
        self.needs_full_state = bool(made["needs_full_state"])
        self._items = {k: made[k] for k in ("summary", "closed_loop_matrix", "loop_state_space",
                                            "compensator_state_space", "state")}

    def _item(self, key: str) -> Any:
        item = self._items[key]
        if item is None:
            raise AttributeError(key)
        if "error" in item:
            raise GeneratedCodeError(item["error"])
        return item["value"]

    def summary(self) -> dict[str, Any]:
        value = self._item("summary")
        return dict(value) if isinstance(value, Mapping) else {"summary": value}

    def closed_loop_matrix(self) -> np.ndarray:
        return _matrix(self._item("closed_loop_matrix"), "closed_loop_matrix")

    def loop_state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return _four(self._item("loop_state_space"), "loop_state_space")

    def __getattr__(self, name: str) -> Any:
        if name == "compensator_state_space" and self.__dict__.get("_items", {}).get(name) is not None:
            return lambda: _four(self._item(name), name)
        raise AttributeError(name)

    def policy(self) -> SandboxedPolicy:
        worker = worker_for(self.module, self.limits, self.allow_weak)
        state = self._item("state")
        if not isinstance(state, bytes):
            raise TypeError("the generated controller's state is not bytes")
        handle = worker.restored.get(state)
        if handle is None:
            handle = worker.restored[state] = int(worker.call("restore", state=state)["handle"])
        made = worker.call("policy", handle=handle)
        return SandboxedPolicy(worker, int(made["policy"]), bool(made["applied"]))


class SandboxedPolicy:
    """A generated controller's runtime policy, one worker request per call."""

    def __init__(self, worker: PluginWorker, handle: int, has_applied: bool) -> None:
        self.worker, self.handle = worker, handle
        self._estimate = np.zeros(0)
        self._seconds: list[float] = []
        if has_applied:
            self.applied = self._applied

    def reset(self, y0: np.ndarray, x0: np.ndarray | None = None) -> None:
        self.worker.call("reset", policy=self.handle, y0=np.asarray(y0, float),
                         x0=None if x0 is None else np.asarray(x0, float))

    def step(self, y: np.ndarray, y_ref: np.ndarray, x: np.ndarray | None = None, *, t: float = 0.0) -> np.ndarray:
        t0 = time.perf_counter()
        out = self.worker.call("step", policy=self.handle, y=np.asarray(y, float), y_ref=np.asarray(y_ref, float),
                               x=None if x is None else np.asarray(x, float), t=float(t))
        self._seconds.append(time.perf_counter() - t0)
        estimate = out.get("state_estimate") if isinstance(out, dict) else None
        self._estimate = estimate if isinstance(estimate, np.ndarray) else np.zeros(0)
        return _matrix(out["u"], "u", ndim=1) if isinstance(out, dict) and "u" in out else _matrix(None, "u", 1)

    def _applied(self, u: np.ndarray) -> None:
        self.worker.call("applied", policy=self.handle, u=np.asarray(u, float))

    @property
    def state_estimate(self) -> np.ndarray:
        return self._estimate

    def stats(self) -> dict[str, Any]:
        """The cost of stepping in the worker: calls and round-trip microseconds (median, p95)."""
        if not self._seconds:
            return {}
        median, p95 = median_and_p95(1e6 * np.asarray(self._seconds))
        return {"sandboxed_steps": len(self._seconds), "step_round_trip_us_median": median,
                "step_round_trip_us_p95": p95, "isolation": self.worker.isolation.get("mode")}


def _matrix(value: Any, what: str, ndim: int = 2) -> np.ndarray:
    if not isinstance(value, np.ndarray) or value.ndim != ndim or value.dtype.kind not in "fiub":
        raise TypeError(f"{what} from the worker is not a real {ndim}-d array")
    return value.astype(float, copy=False)


def _four(value: Any, what: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    if not isinstance(value, (tuple, list)) or len(value) != 4:
        raise TypeError(f"{what} from the worker is not four matrices")
    a, b, c, d = (_matrix(v, what) for v in value)
    return a, b, c, d
