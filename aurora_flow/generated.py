"""Validated generated plugin modules: the artifact of a Code node and how stages load it.

Trust boundary. Code written by an LLM runs only in the sandbox (:mod:`aurora_flow.sandbox`)
until the judge (:mod:`aurora_flow.judge`) has passed it. A :class:`GeneratedModule` exists
only for a *validated* module (the Code stage fails otherwise) and carries the judged bytes
and their SHA-256. Stages then run that module in the main (or worker) process — exactly
as ``code_agent.register_validated`` does:

- :func:`load` checks ``sha256(source) == artifact.sha256``, writes the bytes to
  ``<store>/<sha256>.py`` (content-addressed) and executes *those verified bytes* (compiled
  from memory, not re-read from disk) as module ``aurora_generated_<sha256>``;
- :func:`plugin_of` registers the module in a fresh :class:`~aurora_flow.registry.Registry`
  (the contract checks every distribution passes) and returns the plugin — the process-wide
  registry is not changed, so two runs generating different modules of one name never clash;
- artifacts holding instances of generated classes (a generated controller) are pickled by
  module name; :class:`_StoreFinder` lets the unpickling process (the main process reading the
  result cache, a spawned worker) import ``aurora_generated_<sha256>`` from a store directory
  announced with :func:`add_store`, again only if the file's hash equals the name's.

The store directories are as trusted as the result cache beside them (whose pickles can run
code anyway); nothing outside them is ever imported by this module.
"""

from __future__ import annotations

import hashlib
import importlib.abc
import importlib.machinery
import os
import sys
import types
from dataclasses import dataclass
from pathlib import Path
from typing import Any

PREFIX = "aurora_generated_"
STORE_ENV = "AURORA_GENERATED_STORE"
_STORES: list[Path] = []


@dataclass(frozen=True)
class GeneratedModule:
    """A judged plugin module: its kind, plugin name, source and content hash."""

    kind: str
    name: str
    source: str
    sha256: str

    @property
    def module_name(self) -> str:
        return PREFIX + self.sha256


def sha256_of(source: str) -> str:
    return hashlib.sha256(source.encode("utf-8")).hexdigest()


def add_store(directory: str | Path) -> Path:
    """Announce a store directory to this process and (through ``AURORA_GENERATED_STORE``) its children."""
    path = Path(directory).resolve()
    path.mkdir(parents=True, exist_ok=True)
    if path not in _STORES:
        _STORES.append(path)
    known = [p for p in os.environ.get(STORE_ENV, "").split(os.pathsep) if p]
    if str(path) not in known:
        os.environ[STORE_ENV] = os.pathsep.join([*known, str(path)])
    return path


def _stores() -> list[Path]:
    env = [Path(p) for p in os.environ.get(STORE_ENV, "").split(os.pathsep) if p]
    return _STORES + [p for p in env if p not in _STORES]


def _execute(name: str, source: bytes, filename: str) -> types.ModuleType:
    module = types.ModuleType(name)
    module.__file__ = filename
    sys.modules[name] = module
    try:
        exec(compile(source, filename, "exec"), module.__dict__)  # noqa: S102 - judged bytes only (see module docstring)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return module


def load(artifact: GeneratedModule, store_dir: str | Path) -> types.ModuleType:
    """Import the validated module (once per process): verify the hash, store, execute the bytes."""
    data = artifact.source.encode("utf-8")
    if hashlib.sha256(data).hexdigest() != artifact.sha256:
        raise ValueError(f"generated module {artifact.name!r}: source does not match its judged hash {artifact.sha256}")
    if artifact.module_name in sys.modules:
        return sys.modules[artifact.module_name]
    store = add_store(store_dir)
    path = store / f"{artifact.sha256}.py"
    if not path.is_file() or path.read_bytes() != data:
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_bytes(data)
        os.replace(tmp, path)
    return _execute(artifact.module_name, data, str(path))


def plugin_of(artifact: GeneratedModule, store_dir: str | Path) -> Any:
    """The generated plugin, registered in a fresh registry (contract checks), without touching the global one."""
    from aurora_flow.registry import Registry

    module = load(artifact, store_dir)
    registry = Registry()
    registry.register_module(module, distribution="<generated>", entry_point=artifact.sha256[:16])
    return registry.get(artifact.kind, artifact.name)


class _StoreFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Imports ``aurora_generated_<sha256>`` from a store, only when the file hashes to its name."""

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> importlib.machinery.ModuleSpec | None:
        if not fullname.startswith(PREFIX) or "." in fullname:
            return None
        digest = fullname[len(PREFIX):]
        for store in _stores():
            candidate = store / f"{digest}.py"
            if candidate.is_file() and hashlib.sha256(candidate.read_bytes()).hexdigest() == digest:
                return importlib.machinery.ModuleSpec(fullname, self, origin=str(candidate))
        return None

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> None:
        return None

    def exec_module(self, module: types.ModuleType) -> None:
        data = Path(str(module.__spec__.origin)).read_bytes()
        if hashlib.sha256(data).hexdigest() != module.__name__[len(PREFIX):]:
            raise ImportError(f"{module.__spec__.origin} changed since it was found")
        module.__file__ = module.__spec__.origin
        exec(compile(data, str(module.__file__), "exec"), module.__dict__)  # noqa: S102 - hash-verified bytes


def install_finder() -> None:
    """Put :class:`_StoreFinder` on ``sys.meta_path`` (idempotent)."""
    if not any(isinstance(f, _StoreFinder) for f in sys.meta_path):
        sys.meta_path.append(_StoreFinder())


install_finder()
