"""The child side of a sandboxed plugin: host one generated module and answer the parent's calls.

Runs only inside a sandbox (:mod:`aurora_flow.sandbox.process` starts it with a channel).
Requests arrive on stdin, answers leave on the answer descriptor, both as
:mod:`~aurora_flow.sandbox.wire` frames: ``{"ok": value}`` or ``{"error": {type, message,
traceback}}``. The operations (``op``) are the plugin contract, one call each:

- ``load`` — import the module (as ``aurora_generated_<sha256>``, so its objects pickle by
  name), register it in a fresh :class:`~aurora_flow.registry.Registry` and describe the
  plugin of the asked kind: name, version, description, its Params fields and its plain
  class attributes (flags such as an excitation's ``randomized``);
- ``params`` — validate params with the plugin's own Params and return their JSON dump;
- ``build`` / ``generate`` / ``reduce`` — the system, excitation and ROM-method methods, with
  contract artifacts in and out;
- ``design`` — design a controller, keep it under a handle, and return what the parent needs
  without calling it again: name, sample time, summary, closed-loop matrix, loop and
  compensator state spaces (each a value or an error) and its pickle (opaque to the parent,
  handed back only to a worker through ``restore``);
- ``restore``, ``policy``, ``reset``, ``step``, ``applied``, ``drop`` — a controller's
  runtime policies, one handle each.

The audit hook (:mod:`~aurora_flow.sandbox.guard`) is armed around every call into the
module as an early warning; it is not what contains the module.
"""

from __future__ import annotations

import importlib
import itertools
import os
import pickle
import sys
import traceback
from collections.abc import Callable
from typing import Any

import numpy as np

import aurora_flow.sandbox.guard as guard
import aurora_flow.sandbox.wire as wire
from aurora_flow.sandbox.process import ANSWER_FD_ENV

PREFIX = "aurora_generated_"
_DESCRIBED = frozenset({"name", "version", "description", "kind"})


class _Host:
    def __init__(self) -> None:
        self.plugin: Any = None
        self.objects: dict[int, Any] = {}
        self.ids = itertools.count(1)

    def _keep(self, obj: Any) -> int:
        handle = next(self.ids)
        self.objects[handle] = obj
        return handle

    def _params(self, values: dict[str, Any]) -> Any:
        return self.plugin.Params.model_validate(values)

    def load(self, source: str, sha256: str, kind: str, name: str | None) -> dict[str, Any]:
        from aurora_flow.registry import Registry

        module_name = PREFIX + sha256
        path = os.path.join(os.getcwd(), module_name + ".py")
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(source)
        sys.path.insert(0, os.getcwd())
        module = _guarded(importlib.import_module, module_name)
        infos = Registry().register_module(module, distribution="<generated>", entry_point=sha256[:16])
        found = [{"kind": i.kind, "name": i.name} for i in infos]
        mine = [i for i in infos if i.kind == kind and (name is None or i.name == name)]
        if len(mine) != 1:
            return {"plugins": found, "chosen": None}
        self.plugin = mine[0].plugin
        fields = []
        for field_name, info in self.plugin.Params.model_fields.items():
            required = info.is_required()
            default = None if required else info.get_default(call_default_factory=True)
            fields.append({"name": field_name, "required": required, "description": info.description or "",
                           "default": _jsonable(default)})
        cls = type(self.plugin)
        flags = {k: getattr(cls, k) for k in dir(cls) if not k.startswith("_") and k not in _DESCRIBED
                 and isinstance(getattr(cls, k, None), (bool, int, float, str))}
        return {"plugins": found, "chosen": {"kind": kind, "name": self.plugin.name, "version": self.plugin.version,
                                             "description": getattr(self.plugin, "description", ""),
                                             "params": fields, "attributes": flags}}

    def params(self, values: dict[str, Any]) -> dict[str, Any]:
        return self._params(values).model_dump(mode="json")

    def build(self, params: dict[str, Any]) -> Any:
        return _guarded(self.plugin.build, self._params(params))

    def generate(self, params: dict[str, Any], n_inputs: int, n_steps: int, sample_time: float, seed: int,
                 amplitude: Any) -> Any:
        return _guarded(self.plugin.generate, self._params(params), n_inputs, n_steps, sample_time, seed, amplitude)

    def reduce(self, system: Any, data: Any, params: dict[str, Any], sample_time: float) -> Any:
        return _guarded(self.plugin.reduce, system, data, self._params(params), sample_time)

    def design(self, rom: Any, data: Any, metadata: Any, params: dict[str, Any]) -> dict[str, Any]:
        from aurora_flow.contracts import Controller

        ctrl = _guarded(self.plugin.design, rom, data, metadata, self._params(params))
        if not isinstance(ctrl, Controller):
            raise TypeError(f"design returned {type(ctrl).__name__}, not an aurora_flow.contracts.Controller")
        return self._describe(ctrl)

    def _describe(self, ctrl: Any) -> dict[str, Any]:
        out: dict[str, Any] = {"handle": self._keep(ctrl), "name": str(getattr(ctrl, "name", "")),
                               "sample_time": float(ctrl.sample_time),
                               "needs_full_state": bool(getattr(ctrl, "needs_full_state", False))}
        compensator = getattr(ctrl, "compensator_state_space", None)
        calls: dict[str, Callable[[], Any] | None] = {
            "summary": ctrl.summary, "closed_loop_matrix": ctrl.closed_loop_matrix,
            "loop_state_space": ctrl.loop_state_space,
            "compensator_state_space": compensator if callable(compensator) else None,
            "state": lambda: pickle.dumps(ctrl, protocol=pickle.HIGHEST_PROTOCOL)}
        for key, call in calls.items():
            if call is None:
                out[key] = None
                continue
            try:
                value = _guarded(call)
                wire.dumps(value)  # must cross the boundary
                out[key] = {"value": value}
            except Exception as exc:  # noqa: BLE001 - reported to the parent as that item's failure
                out[key] = {"error": _error(exc)}
        return out

    def restore(self, state: bytes) -> dict[str, Any]:
        from aurora_flow.contracts import Controller

        ctrl = _guarded(pickle.loads, state)
        if not isinstance(ctrl, Controller):
            raise TypeError("the restored object is not a Controller")
        return {"handle": self._keep(ctrl)}

    def policy(self, handle: int) -> dict[str, Any]:
        policy = _guarded(self.objects[handle].policy)
        return {"policy": self._keep(policy), "applied": callable(getattr(policy, "applied", None))}

    def reset(self, policy: int, y0: Any, x0: Any) -> None:
        _guarded(self.objects[policy].reset, y0, x0)

    def step(self, policy: int, y: Any, y_ref: Any, x: Any, t: float = 0.0) -> dict[str, Any]:
        pol = self.objects[policy]
        u = np.asarray(_guarded(lambda: pol.step(y, y_ref, x, t=float(t))), dtype=float)
        try:
            estimate = np.asarray(_guarded(lambda: pol.state_estimate), dtype=float)
        except Exception:  # noqa: BLE001 - an estimate is optional
            estimate = None
        return {"u": u, "state_estimate": estimate}

    def applied(self, policy: int, u: Any) -> None:
        _guarded(self.objects[policy].applied, u)

    def drop(self, handle: int) -> None:
        self.objects.pop(handle, None)


def _guarded(fn: Callable[..., Any], *args: Any) -> Any:
    guard.arm()
    try:
        return fn(*args)
    finally:
        guard.disarm()


def _jsonable(value: Any) -> Any:
    from pydantic_core import to_jsonable_python

    try:
        return to_jsonable_python(value)
    except Exception:  # noqa: BLE001 - a default that is not JSON data
        return None


def _error(exc: BaseException) -> dict[str, str]:
    return {"type": type(exc).__name__, "message": str(exc)[:2000], "traceback": traceback.format_exc()[-6000:]}


def main() -> None:  # pragma: no cover - runs in the sandboxed child
    answers = os.fdopen(int(os.environ[ANSWER_FD_ENV]), "wb")
    requests = sys.stdin.buffer
    import aurora_flow.contracts  # noqa: F401 - trusted imports before anything generated
    import aurora_flow.registry  # noqa: F401
    import scipy.linalg  # noqa: F401

    host = _Host()
    ops = {name: getattr(host, name) for name in ("load", "params", "build", "generate", "reduce", "design", "restore",
                                                   "policy", "reset", "step", "applied", "drop")}
    while True:
        try:
            message = wire.read(requests)
        except EOFError:
            return
        try:
            op = ops[message.pop("op")]
            reply: dict[str, Any] = {"ok": op(**message)}
        except Exception as exc:  # noqa: BLE001 - the generated code's error is the answer
            reply = {"error": _error(exc)}
        try:
            frame = wire.dumps(reply)
        except Exception as exc:  # noqa: BLE001 - e.g. a return value that cannot cross
            frame = wire.dumps({"error": {"type": type(exc).__name__, "traceback": "",
                                          "message": f"the result cannot cross the sandbox boundary: {exc}"}})
        answers.write(frame)
        answers.flush()


if __name__ == "__main__":  # pragma: no cover
    main()
