"""The Code Agent's judge: multi-level validation of a generated plugin module (paper Sec. 3.2).

:func:`judge_module` (parent side) runs :func:`child_main` in :mod:`aurora_flow.sandbox` —
the generated code is imported only in that child — and returns named
:class:`~aurora_flow.contracts.Check` values, level by level; a level runs only if the ones
before it passed:

1. ``import``: the module imports (traceback on failure); a sandbox violation or a killed
   child (time, memory) is a failed ``sandbox`` check;
2. ``contract``: the module registers with a fresh :class:`~aurora_flow.registry.Registry`
   (the same checks a third-party distribution passes: base class, name, version, Params
   forbidding extra keys) and provides exactly one plugin of the task's kind and name;
   :mod:`aurora_flow.testing`'s contract checks are added when that module is installed;
3. ``execution``: the plugin's method runs on a small fixture (heat2d, N = 36 unless the
   task names another fixture system) — ``build`` / ``generate`` / ``reduce`` / ``design``;
4. ``dimensions``: every returned array has the shape the contract promises, and is finite;
5. ``stability``: Re λ(A, E) < 0 for a system; ρ(A_d) for a ROM and ρ(A_d − B_d K) for a
   controller (the stages' checks below carry the sample-time-consistent bounds);
6. physics: the stages' own named checks — Data stage quality (SNR, snapshot condition,
   sampling factor) for an excitation, ROM validation (spectral radius, ε_L2, H∞, energy) for a
   ROM method, Control verification (closed-loop radius, margins or σ_min(I+L)) for a controller.
"""

from __future__ import annotations

import json
import math
import traceback
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from aurora_flow.contracts import Check
from aurora_flow.sandbox import Limits, SandboxResult, run_python

KINDS = ("system", "excitation", "rom_method", "controller")
MODULE_FILE = "candidate_plugin.py"
DEFAULT_FIXTURE: dict[str, Any] = {
    "system": {"plugin": "heat2d", "params": {"n": 6}},
    "excitation": {"plugin": "prbs", "params": {}},
    "rom": {"plugin": "pod_galerkin", "params": {"order": 4}},
    "controller": {"plugin": "lqr", "params": {}},
}


@dataclass(frozen=True)
class Verdict:
    """The judge's answer: all checks, whether every one passed, and the child's diagnostics."""

    checks: tuple[Check, ...]
    traceback: str
    sandbox: SandboxResult

    @property
    def passed(self) -> bool:
        return bool(self.checks) and all(c.passed for c in self.checks)

    def failed(self) -> list[Check]:
        return [c for c in self.checks if not c.passed]

    def feedback(self) -> str:
        """The named failures and traceback, as sent back to the LLM for revision."""
        lines = [f"- {c.describe()}" + (f" — {c.detail}" if c.detail else "") for c in self.failed()]
        if self.traceback:
            lines.append("Traceback (last lines):\n" + "\n".join(self.traceback.strip().splitlines()[-15:]))
        return "\n".join(lines)


def judge_module(source: str, kind: str, name: str | None = None, fixture: Mapping[str, Any] | None = None,
                 limits: Limits = Limits()) -> Verdict:
    """Judge plugin module ``source`` of ``kind`` (see module docstring) in the sandbox."""
    if kind not in KINDS:
        raise ValueError(f"unknown plugin kind {kind!r} (kinds: {', '.join(KINDS)})")
    task = {"kind": kind, "name": name, "fixture": {**DEFAULT_FIXTURE, **(fixture or {})}}
    main = "from aurora_flow.judge import child_main\nchild_main()\n"
    result = run_python(main, {MODULE_FILE: source, "task.json": json.dumps(task)}, limits)
    payload = result.result if isinstance(result.result, dict) else {}
    checks = [Check(**(c | {"value": _float(c["value"]), "threshold": _float(c["threshold"])}))
              for c in payload.get("checks", [])]
    tb = str(payload.get("traceback", ""))
    if not result.ok:
        failure = result.failure()
        checks.append(Check("sandbox", 0.0, 1.0, False, ">=", failure))
        if not tb:
            tb = "\n".join(line for line in result.stderr.splitlines()
                           if not line.startswith("AURORA-SANDBOX-VIOLATION"))[-3000:]
    return Verdict(tuple(checks), tb, result)


# --------------------------------------------------------------------------- child side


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

    def attempt(self, name: str, fn: Any, *args: Any) -> Any:
        try:
            return fn(*args)
        except Exception as exc:  # noqa: BLE001 - the generated code's error is the finding
            self.traceback = traceback.format_exc()
            self.check(name, False, f"{type(exc).__name__}: {exc}"[:500])
            raise _Stop(name) from None

    def extend(self, checks: Any) -> None:
        self.checks.extend(checks)


def _shape_check(j: _Judge, label: str, arr: Any, shape: tuple[int, ...]) -> None:
    import numpy as np

    got = tuple(getattr(arr, "shape", ()))
    ok = got == shape
    j.require(f"dimensions:{label}", ok, f"{label} has shape {got}, expected {shape}")
    dense = arr.toarray() if hasattr(arr, "toarray") else np.asarray(arr, dtype=float)
    j.require(f"finite:{label}", bool(np.all(np.isfinite(dense))), f"{label} has non-finite entries")


def _fixture(fix: Mapping[str, Any], stage: str) -> Any:
    from aurora_flow.stages import _common

    kind = {"system": "system", "excitation": "excitation", "rom": "rom_method", "controller": "controller"}[stage]
    return _common.plugin_and_params(kind, fix[stage])


def _system_and_data(fix: Mapping[str, Any], excitation: Mapping[str, Any] | None = None) -> tuple[Any, Any]:
    from aurora_flow.spec import DataSpec
    from aurora_flow.stages import data as data_stage

    plugin, params = _fixture(fix, "system")
    system = plugin.build(params)
    cfg = DataSpec().model_dump(mode="json", exclude={"excitation"})
    cfg["excitation"] = dict(excitation or fix["excitation"])
    cfg["sample_time"] = None
    cfg["quality"]["enforce"] = False
    return system, data_stage.run(cfg, {"system": system})


def child_main() -> None:  # pragma: no cover - runs in the sandbox child
    """Entry point inside the sandbox: read task.json, judge the module, write result.json."""
    import importlib
    import os

    import numpy as np
    import scipy.linalg  # noqa: F401 - trusted imports before arming

    import _aurora_guard  # type: ignore[import-not-found]
    from aurora_flow import contracts
    from aurora_flow.registry import Registry, default_registry
    from aurora_flow.spec import ControlVerificationSpec, ROMValidationSpec
    from aurora_flow.stages import control as control_stage, data as data_stage, rom as rom_stage  # noqa: F401

    with open("task.json", encoding="utf-8") as fh:
        task = json.load(fh)
    kind, wanted, fix = task["kind"], task["name"], task["fixture"]
    j = _Judge()
    registry = default_registry()
    try:
        _aurora_guard.arm()
        module = j.attempt("import", importlib.import_module, MODULE_FILE[:-3])
        j.check("import", True)
        fresh = Registry()
        infos = j.attempt("contract", fresh.register_module, module)
        mine = [i for i in infos if i.kind == kind]
        j.require("contract", len(mine) == 1 and (wanted is None or mine[0].name == wanted),
                  f"expected one {kind} plugin{f' named {wanted!r}' if wanted else ''}, "
                  f"got {[(i.kind, i.name) for i in infos]}")
        plugin = mine[0].plugin
        try:
            from aurora_flow import testing  # type: ignore[attr-defined]
        except ImportError:
            testing = None
        if testing is not None and hasattr(testing, "check_plugin"):
            problems = j.attempt("contract:testing", testing.check_plugin, plugin)
            j.check("contract:testing", not problems, "; ".join(map(str, problems))[:1500])
        params = j.attempt("contract:params", plugin.Params)
        j.attempt("contract:unique_name", registry.register_module, module)
        name = plugin.name

        if kind == "system":
            system = j.attempt("execution", plugin.build, params)
            j.require("execution", isinstance(system, contracts.LinearSystem), f"build returned {type(system).__name__}")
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
            dense = lambda M: M.toarray() if hasattr(M, "toarray") else np.asarray(M, dtype=float)  # noqa: E731
            if n <= 2000:
                lam = (scipy.linalg.eigvals(dense(system.A), dense(system.E)) if system.E is not None
                       else np.linalg.eigvals(dense(system.A)))
                lam = lam[np.isfinite(lam)]
                j.check("stability", bool(lam.size) and float(lam.real.max()) < 0, "max Re λ(A, E) < 0",
                        value=float(lam.real.max()) if lam.size else math.nan, threshold=0.0, comparison="<")
            sys_fix = {"plugin": name, "params": params.model_dump(mode="json")}
            _, data_out = j.attempt("execution:data", _system_and_data, {**fix, "system": sys_fix})
            j.extend(data_out.artifact.checks)

        elif kind == "excitation":
            amp = np.array([1.0, 2.0, 0.5])
            sig = j.attempt("execution", plugin.generate, params, 3, 200, 0.1, 0, amp)
            _shape_check(j, "U", sig.U, (200, 3))
            peak = np.max(np.abs(sig.U), axis=0)
            j.check("amplitude_bound", bool(np.all(peak <= amp * (1 + 1e-9))), "|u_j| ≤ amplitude_j",
                    value=float(np.max(peak / amp)), threshold=1.0, comparison="<=")
            again = plugin.generate(params, 3, 200, 0.1, 0, amp)
            j.check("deterministic", bool(np.array_equal(again.U, sig.U)), "same seed, same signal")
            _, data_out = j.attempt("execution:data", _system_and_data, fix, {"plugin": name, "params": {}})
            j.extend(data_out.artifact.checks)

        elif kind == "rom_method":
            system, data_out = _system_and_data(fix)
            data = data_out.artifact
            rom = j.attempt("execution", plugin.reduce, system, data, params, data.sample_time)
            j.require("execution", isinstance(rom, contracts.LinearROM), f"reduce returned {type(rom).__name__}")
            r = rom.Ad.shape[0] if getattr(rom.Ad, "ndim", 0) == 2 else -1
            _shape_check(j, "Ad", rom.Ad, (r, r))
            _shape_check(j, "Bd", rom.Bd, (r, system.m))
            _shape_check(j, "Cr", rom.Cr, (system.p, r))
            _shape_check(j, "Dr", rom.Dr, (system.p, system.m))
            if rom.basis is not None:
                _shape_check(j, "basis", rom.basis, (system.n, r))
            limits = ROMValidationSpec().model_dump(mode="json")
            j.extend(j.attempt("execution:validate", rom_stage.validate, rom, system, data, limits))

        elif kind == "controller":
            system, data_out = _system_and_data(fix)
            data = data_out.artifact
            rom_plugin, rom_params = _fixture(fix, "rom")
            rom = rom_plugin.reduce(system, data, rom_params, data.sample_time)
            ctrl = j.attempt("execution", plugin.design, rom, data, system.metadata, params)
            j.require("execution", isinstance(ctrl, contracts.Controller), f"design returned {type(ctrl).__name__}")
            Acl = j.attempt("execution:closed_loop_matrix", ctrl.closed_loop_matrix)
            q = Acl.shape[0] if getattr(Acl, "ndim", 0) == 2 else -1
            _shape_check(j, "closed_loop_matrix", Acl, (q, q))
            AL, BL, CL, DL = j.attempt("execution:loop_state_space", ctrl.loop_state_space)
            _shape_check(j, "loop_B", BL, (AL.shape[0], system.m))
            _shape_check(j, "loop_C", CL, (system.m, AL.shape[0]))
            policy = j.attempt("execution:policy", ctrl.policy)
            j.attempt("execution:reset", policy.reset, np.zeros(system.p), None)
            u = j.attempt("execution:step", policy.step, np.zeros(system.p), np.ones(system.p), None)
            _shape_check(j, "u", np.asarray(u, dtype=float), (system.m,))
            limits = ControlVerificationSpec().model_dump(mode="json")
            j.extend(j.attempt("execution:verify", control_stage.verify, ctrl, rom, system, limits))
    except _Stop:
        pass
    except Exception as exc:  # noqa: BLE001 - any other failure of the generated code
        j.traceback = j.traceback or traceback.format_exc()
        j.check("execution", False, f"{type(exc).__name__}: {exc}"[:500])
    out = {"checks": [c.to_dict() for c in j.checks], "traceback": j.traceback}
    with open(os.path.join(os.getcwd(), "result.json"), "w", encoding="utf-8") as fh:
        json.dump(out, fh)


def _float(x: Any) -> float:
    if x is None:
        return math.nan
    if isinstance(x, str):
        return float(x)  # "inf", "-inf", "nan"
    return float(x)
