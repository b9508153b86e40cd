"""The Code Agent's judge: multi-level validation of a generated plugin module (paper Sec. 3.2).

The judge is trusted code in this process; the candidate runs only in a sandboxed worker
(:class:`~aurora_flow.generated.PluginWorker`) that computes *outputs* — the plugin's
artifacts as arrays. Every check and the verdict are computed here from those outputs;
nothing the candidate writes is read as a verdict. Levels (a level runs only if the ones
before it passed):

1. ``import``: the module loads in the worker (its traceback on failure); a refused, killed
   or misbehaving worker (isolation, time, memory, processes, output, protocol) is a failed
   ``sandbox`` check naming the cause;
2. ``contract``: exactly one plugin of the task's kind and name; ``contract:params`` (its Params
   validate with defaults), ``contract:unique_name`` (no registered plugin of that name);
   :func:`aurora_flow.testing.check_plugin` on the stand-in (``contract:testing``);
3. ``execution``: the plugin's method on a small fixture (heat2d, N = 36 unless the task names
   another fixture system) — ``build`` / ``generate`` / ``reduce`` / ``design`` and a policy step;
4. ``dimensions`` / ``finite``: every returned array has the promised shape and is finite;
5. ``stability``: Re λ(A, E) < 0 for a system; ρ(A_d) for a ROM and ρ(A_d − B_d K) for a
   controller through the stages' checks;
6. physics: the stages' own named checks — Data stage quality for a system or an excitation,
   ROM validation for a ROM method, Control verification for a controller.
"""

from __future__ import annotations

import math
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from aurora_flow import contracts
from aurora_flow.contracts import Check
from aurora_flow.generated import GeneratedCodeError, GeneratedModule, PluginWorker, sha256_of, stand_in
from aurora_flow.sandbox import Limits, SandboxError, SandboxResult, SandboxUnavailable

KINDS = ("system", "excitation", "rom_method", "controller")
DEFAULT_FIXTURE: dict[str, Any] = {
    "system": {"plugin": "heat2d", "params": {"n": 6}},
    "excitation": {"plugin": "prbs", "params": {}},
    "rom": {"plugin": "pod_galerkin", "params": {"order": 4}},
    "controller": {"plugin": "lqr", "params": {}},
}


@dataclass(frozen=True)
class Verdict:
    """The judge's answer: all checks, whether every one passed, and how the worker ended."""

    checks: tuple[Check, ...]
    traceback: str
    sandbox: SandboxResult | None

    @property
    def passed(self) -> bool:
        return bool(self.checks) and all(c.passed for c in self.checks)

    @property
    def isolation(self) -> str:
        return self.sandbox.isolation.get("mode", "") if self.sandbox is not None else ""

    @property
    def seconds(self) -> float:
        return self.sandbox.seconds if self.sandbox is not None else 0.0

    def failed(self) -> list[Check]:
        return [c for c in self.checks if not c.passed]

    def feedback(self) -> str:
        """The named failures and traceback, as sent back to the LLM for revision."""
        lines = [f"- {c.describe()}" + (f" — {c.detail}" if c.detail else "") for c in self.failed()]
        if self.traceback:
            lines.append("Traceback (last lines):\n" + "\n".join(self.traceback.strip().splitlines()[-15:]))
        return "\n".join(lines)


class _Stop(Exception):
    """A level failed; later levels are skipped."""


class _Judge:
    def __init__(self) -> None:
        self.checks: list[Check] = []
        self.traceback = ""

    def check(self, name: str, passed: bool, detail: str = "", value: float | None = None,
              threshold: float = 1.0, comparison: str = ">=") -> bool:
        v = (1.0 if passed else 0.0) if value is None else float(value)
        self.checks.append(Check(name, v, float(threshold), bool(passed), comparison, detail))
        return passed

    def require(self, name: str, passed: bool, detail: str = "") -> None:
        if not self.check(name, passed, detail):
            raise _Stop(name)

    def attempt(self, name: str, fn: Callable[..., Any], *args: Any) -> Any:
        """Call ``fn``; a failure of the candidate (or of its sandbox) is the failed check ``name``."""
        try:
            return fn(*args)
        except (SandboxError, SandboxUnavailable) as exc:
            self.check("sandbox", False, str(exc)[:500])
            raise _Stop("sandbox") from None
        except GeneratedCodeError as exc:
            self.traceback = exc.traceback
            self.check(name, False, str(exc)[:500])
            raise _Stop(name) from None
        except Exception as exc:  # noqa: BLE001 - a wrong answer of the candidate is the finding
            self.traceback = traceback.format_exc()
            self.check(name, False, f"{type(exc).__name__}: {exc}"[:500])
            raise _Stop(name) from None


def judge_module(source: str, kind: str, name: str | None = None, fixture: Mapping[str, Any] | None = None,
                 limits: Limits = Limits(), allow_weak: bool = False) -> Verdict:
    """Judge plugin module ``source`` of ``kind`` (see module docstring)."""
    if kind not in KINDS:
        raise ValueError(f"unknown plugin kind {kind!r} (kinds: {', '.join(KINDS)})")
    fix = {**DEFAULT_FIXTURE, **(fixture or {})}
    worker = PluginWorker(GeneratedModule(kind, name or "", source, sha256_of(source), limits), limits, allow_weak)
    j = _Judge()
    try:
        _judge(j, worker, kind, name, fix)
    except _Stop:
        pass
    finally:
        result = worker.close()
    if result is not None and not result.ok and not any(c.name == "sandbox" for c in j.checks):
        if result.limit or result.violations or result.signal:
            j.check("sandbox", False, result.failure())
    return Verdict(tuple(j.checks), j.traceback, result)


def _judge(j: _Judge, worker: PluginWorker, kind: str, name: str | None, fix: Mapping[str, Any]) -> None:
    from aurora_flow.registry import default_registry

    j.attempt("import", worker.start)
    j.check("import", True)
    plugin = j.attempt("contract", stand_in, worker)
    j.check("contract", True, f"one {kind} plugin {plugin.name!r}")
    from aurora_flow import testing

    problems = j.attempt("contract:testing", testing.check_plugin, plugin)
    j.check("contract:testing", not problems, "; ".join(map(str, problems))[:1500])
    params = j.attempt("contract:params", plugin.Params)
    j.require("contract:unique_name", plugin.name not in default_registry().names(kind),
              f"a {kind} plugin named {plugin.name!r} is already registered")
    {"system": _system, "excitation": _excitation, "rom_method": _rom_method, "controller": _controller}[kind](
        j, plugin, params, fix)


def _shape_check(j: _Judge, label: str, arr: Any, shape: tuple[int, ...]) -> None:
    got = tuple(getattr(arr, "shape", ()))
    j.require(f"dimensions:{label}", got == shape, f"{label} has shape {got}, expected {shape}")
    dense = arr.toarray() if hasattr(arr, "toarray") else np.asarray(arr, dtype=float)
    j.require(f"finite:{label}", bool(np.all(np.isfinite(dense))), f"{label} has non-finite entries")


def _fixture(fix: Mapping[str, Any], stage: str) -> Any:
    from aurora_flow.stages import _common

    kind = {"system": "system", "excitation": "excitation", "rom": "rom_method", "controller": "controller"}[stage]
    return _common.plugin_and_params(kind, fix[stage])


def _data(system: contracts.LinearSystem, fix: Mapping[str, Any], excitation: Any = None) -> contracts.Dataset:
    """The Data stage on ``system`` with the fixture's excitation (or a stand-in one), quality not enforced."""
    from aurora_flow.spec import DataSpec
    from aurora_flow.stages import data as data_stage

    cfg = DataSpec().model_dump(mode="json", exclude={"excitation"})
    cfg["excitation"] = dict(fix["excitation"])
    cfg["sample_time"] = None
    cfg["quality"]["enforce"] = False
    inputs: dict[str, Any] = {"system": system}
    if excitation is not None:
        cfg["excitation"] = {"plugin": excitation.name, "params": {}}
        inputs["generated"] = excitation
    return data_stage.run(cfg, inputs).artifact


def _dense(M: Any) -> np.ndarray:
    return M.toarray() if hasattr(M, "toarray") else np.asarray(M, dtype=float)


def _system(j: _Judge, plugin: Any, params: Any, fix: Mapping[str, Any]) -> None:
    import scipy.linalg

    system = j.attempt("execution", plugin.build, params)
    n, meta = system.n, system.metadata
    m, p = system.B.shape[1], system.C.shape[0]
    _shape_check(j, "A", system.A, (n, n))
    _shape_check(j, "B", system.B, (n, m))
    _shape_check(j, "C", system.C, (p, n))
    if system.D is not None:
        _shape_check(j, "D", system.D, (p, m))
    if system.E is not None:
        _shape_check(j, "E", system.E, (n, n))
    j.require("dimensions:metadata", (meta.n_states, meta.n_inputs, meta.n_outputs) == (n, m, p),
              f"metadata says N={meta.n_states}, m={meta.n_inputs}, p={meta.n_outputs}; matrices say {n}, {m}, {p}")
    j.require("time_constants", 0 < meta.fastest_time_constant <= meta.dominant_time_constant
              and meta.sample_time > 0, "need 0 < τ_fast ≤ τ_dom and Ts > 0")
    for param in system.parameters:
        for term in param.terms:
            target = {"A": system.A, "B": system.B, "E": system.E}[term.matrix]
            j.require(f"dimensions:parameter:{param.name}", target is not None
                      and term.operator.shape == target.shape, f"operator of {param.name} on {term.matrix}")
    if n <= 2000:
        lam = (scipy.linalg.eigvals(_dense(system.A), _dense(system.E)) if system.E is not None
               else np.linalg.eigvals(_dense(system.A)))
        lam = lam[np.isfinite(lam)]
        j.check("stability", bool(lam.size) and float(lam.real.max()) < 0, "max Re λ(A, E) < 0",
                value=float(lam.real.max()) if lam.size else math.nan, threshold=0.0, comparison="<")
    data = j.attempt("execution:data", _data, system, fix)
    j.checks.extend(data.checks)


def _excitation(j: _Judge, plugin: Any, params: Any, fix: Mapping[str, Any]) -> None:
    amp = np.array([1.0, 2.0, 0.5])
    sig = j.attempt("execution", plugin.generate, params, 3, 200, 0.1, 0, amp)
    _shape_check(j, "U", sig.U, (200, 3))
    peak = np.max(np.abs(sig.U), axis=0)
    j.check("amplitude_bound", bool(np.all(peak <= amp * (1 + 1e-9))), "|u_j| ≤ amplitude_j",
            value=float(np.max(peak / amp)), threshold=1.0, comparison="<=")
    again = j.attempt("execution", plugin.generate, params, 3, 200, 0.1, 0, amp)
    j.check("deterministic", bool(np.array_equal(again.U, sig.U)), "same seed, same signal")
    system_plugin, system_params = _fixture(fix, "system")
    data = j.attempt("execution:data", _data, system_plugin.build(system_params), fix, plugin)
    j.checks.extend(data.checks)


def _system_and_data(fix: Mapping[str, Any]) -> tuple[contracts.LinearSystem, contracts.Dataset]:
    system_plugin, system_params = _fixture(fix, "system")
    system = system_plugin.build(system_params)
    return system, _data(system, fix)


def _rom_method(j: _Judge, plugin: Any, params: Any, fix: Mapping[str, Any]) -> None:
    from aurora_flow.spec import ROMValidationSpec
    from aurora_flow.stages import rom as rom_stage

    system, data = _system_and_data(fix)
    rom = j.attempt("execution", plugin.reduce, system, data, params, data.sample_time)
    r = rom.Ad.shape[0] if getattr(rom.Ad, "ndim", 0) == 2 else -1
    _shape_check(j, "Ad", rom.Ad, (r, r))
    _shape_check(j, "Bd", rom.Bd, (r, system.m))
    _shape_check(j, "Cr", rom.Cr, (system.p, r))
    _shape_check(j, "Dr", rom.Dr, (system.p, system.m))
    if rom.basis is not None:
        _shape_check(j, "basis", rom.basis, (system.n, r))
    limits = ROMValidationSpec().model_dump(mode="json")
    j.checks.extend(j.attempt("execution:validate", rom_stage.validate, rom, system, data, limits))


def _controller(j: _Judge, plugin: Any, params: Any, fix: Mapping[str, Any]) -> None:
    from aurora_flow.spec import ControlVerificationSpec
    from aurora_flow.stages import control as control_stage

    system, data = _system_and_data(fix)
    rom_plugin, rom_params = _fixture(fix, "rom")
    rom = rom_plugin.reduce(system, data, rom_params, data.sample_time)
    ctrl = j.attempt("execution", plugin.design, rom, data, system.metadata, params)
    Acl = j.attempt("execution:closed_loop_matrix", ctrl.closed_loop_matrix)
    _shape_check(j, "closed_loop_matrix", Acl, (Acl.shape[0], Acl.shape[0]))
    AL, BL, CL, DL = j.attempt("execution:loop_state_space", ctrl.loop_state_space)
    _shape_check(j, "loop_B", BL, (AL.shape[0], system.m))
    _shape_check(j, "loop_C", CL, (system.m, AL.shape[0]))
    policy = j.attempt("execution:policy", ctrl.policy)
    j.attempt("execution:reset", policy.reset, np.zeros(system.p), None)
    u = j.attempt("execution:step", policy.step, np.zeros(system.p), np.ones(system.p), None)
    _shape_check(j, "u", u, (system.m,))
    limits = ControlVerificationSpec().model_dump(mode="json")
    j.checks.extend(j.attempt("execution:verify", control_stage.verify, ctrl, rom, system, limits))
