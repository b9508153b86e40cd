"""Node fingerprints: what a cached result depends on, hashed and readable.

``fingerprint = SHA-256(stage, plugin name, plugin version, code hash, canonical config,
upstream fingerprints)``. The code hash covers the plugin's module and the stage's module and,
transitively, the numerics they use (:func:`code_closure`: modules of the plugin's own
package, the built-in plugins, ``aurora_flow.algorithms``, ``.stages``, ``.supervision``,
``.contracts`` and ``.datasets`` named by an ``import`` statement anywhere in the source —
heavy dependencies are imported inside functions, so a module's globals would miss them;
engine modules such as the graph or the cache do not change
results and are left out), each parsed and unparsed with :mod:`ast` so comments, docstrings
and formatting do not count. A module found only in the source is hashed from its file,
without importing it.
Cache keys spell their parts out (``rom/pod_galerkin@0.1.0/<sha256>``) so a key can be
decoded by eye or by :func:`decode_key` (Hamilton's habit of readable cache keys).
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib
import importlib.util
import inspect
import json
import sys
import types
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

KEY_PREFIX = "aurora/v1"


def canonical_json(value: Any) -> str:
    """Deterministic JSON: sorted keys, no whitespace, floats by repr."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=str, allow_nan=True)


def sha256_text(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


@functools.cache
def module_code_hash(module_name: str) -> str:
    """SHA-256 of a module's source with comments and docstrings removed."""
    source = _source(module_name)
    if source is None:
        return sha256_text(f"<no source for {module_name}>")
    return sha256_text(_strip_docstrings(source))


def _source(module_name: str) -> str | None:
    """The module's source: from the imported module, else from its file (not imported)."""
    module = sys.modules.get(module_name)
    try:
        if module is not None:
            return inspect.getsource(module)
        spec = importlib.util.find_spec(module_name)
        if spec is None or not spec.origin or not spec.origin.endswith(".py"):
            return None
        with open(spec.origin, encoding="utf-8") as handle:
            return handle.read()
    except (OSError, TypeError, ImportError, ValueError):
        return None


#: Modules (and their submodules) whose code can change a node's result.
RESULT_PACKAGES = (
    "aurora_flow_plugins",
    "aurora_flow.algorithms",
    "aurora_flow.stages",
    "aurora_flow.supervision",
    "aurora_flow.contracts",
    "aurora_flow.datasets",
)


def _counts(name: str, own: str) -> bool:
    return name.split(".")[0] == own or any(name == p or name.startswith(p + ".") for p in RESULT_PACKAGES)


@functools.cache
def code_closure(module_name: str) -> tuple[str, ...]:
    """``module_name`` and, transitively, the result-relevant modules its source imports
    (module docstring). Read from the sources only, so the closure does not depend on what the
    process happens to have imported."""
    own = module_name.split(".")[0]
    own = "" if own == "aurora_flow" else own  # the engine package itself is filtered by RESULT_PACKAGES
    seen: set[str] = set()
    stack = [module_name]
    while stack:
        name = stack.pop()
        if name in seen:
            continue
        seen.add(name)
        stack.extend(dep for dep in _imported_in_source(name, own) if dep not in seen)
    return tuple(sorted(seen))


def _imported_in_source(module_name: str, own: str) -> list[str]:
    """Result-relevant modules named by the ``import`` statements anywhere in the module's
    source (function bodies included); ``from package import name`` counts ``package.name``
    when that is a module. Nothing else is looked up, so no heavy package gets imported."""
    source = _source(module_name)
    if source is None:
        return []
    try:
        spec = importlib.util.find_spec(module_name)
    except (ImportError, ValueError):
        spec = None
    is_package = spec is not None and spec.submodule_search_locations is not None
    package = module_name if is_package else module_name.rpartition(".")[0]
    found: list[str] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.extend(alias.name for alias in node.names if _counts(alias.name, own))
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                try:
                    base = importlib.util.resolve_name("." * node.level + base, package)
                except ImportError:
                    continue
            if _counts(base, own):
                found.append(base)
                found.extend(f"{base}.{alias.name}" for alias in node.names if _is_module(f"{base}.{alias.name}"))
    return found


def _is_module(name: str) -> bool:
    """Whether ``name`` is a module, importing at most the packages above it (a submodule can
    only live in a package, so a plain module's attribute is answered without importing it)."""
    if name in sys.modules:
        return True
    try:
        parent = importlib.util.find_spec(name.rpartition(".")[0])
        if parent is None or parent.submodule_search_locations is None:
            return False
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False


def _strip_docstrings(source: str) -> str:
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(getattr(body[0], "value", None), ast.Constant):
                if isinstance(body[0].value.value, str):
                    node.body = body[1:] or [ast.Pass()]
    return ast.unparse(tree)


@dataclass(frozen=True)
class Fingerprint:
    """The parts of a node's identity and their combined hash."""

    node_id: str
    stage: str
    plugin: str
    version: str
    code_hash: str
    config_hash: str
    upstream: Mapping[str, str]
    digest: str

    @property
    def key(self) -> str:
        plugin = f"{self.plugin}@{self.version}" if self.plugin else "-"
        return f"{KEY_PREFIX}/{self.node_id}/{plugin}/{self.digest}"

    def to_dict(self) -> dict[str, Any]:
        return {
            "node_id": self.node_id,
            "stage": self.stage,
            "plugin": self.plugin,
            "version": self.version,
            "code_hash": self.code_hash,
            "config_hash": self.config_hash,
            "upstream": dict(self.upstream),
            "digest": self.digest,
        }


def fingerprint(
    node_id: str,
    stage: str,
    plugin: str,
    version: str,
    code_modules: tuple[str, ...],
    config: Mapping[str, Any],
    upstream: Mapping[str, str],
) -> Fingerprint:
    """Fingerprint of one node from its parts (see module docstring)."""
    modules = sorted({m for root in code_modules for m in code_closure(root)})
    code_hash = sha256_text("|".join(f"{m}:{module_code_hash(m)}" for m in modules))
    config_hash = sha256_text(canonical_json(config))
    digest = sha256_text(
        canonical_json(
            {
                "stage": stage,
                "plugin": plugin,
                "version": version,
                "code": code_hash,
                "config": config_hash,
                "upstream": dict(sorted(upstream.items())),
            }
        )
    )
    return Fingerprint(node_id, stage, plugin, version, code_hash, config_hash, dict(upstream), digest)


def decode_key(key: str) -> dict[str, str]:
    """Split a cache key into ``node_id``, ``plugin``, ``version`` and ``digest``."""
    if not key.startswith(KEY_PREFIX + "/"):
        raise ValueError(f"not an aurora-flow cache key: {key!r}")
    node_id, plugin_part, digest = key[len(KEY_PREFIX) + 1 :].rsplit("/", 2)
    plugin, _, version = plugin_part.partition("@")
    return {"node_id": node_id, "plugin": "" if plugin == "-" else plugin, "version": version, "digest": digest}


def content_digest(value: Any) -> str | None:
    """SHA-256 of what a value holds, independent of object identity (early cut-off).

    Pickle bytes are not a content digest: an array whose dtype came out of an unpickled input
    is a separate dtype object, which pickle memoizes differently, so equal outputs computed
    from cached and from fresh inputs pickle to different bytes. Rule: scalars by type and repr;
    arrays by dtype, shape and C-order bytes; sparse matrices by their CSR arrays; mappings by
    sorted keys; sequences in order; other objects by class and ``__getstate__()`` (pickle's own
    state, so what a cache stores is what is compared), falling back to their pickle. None when
    some part cannot be serialized at all: the caller then treats the value as changed."""
    digest = hashlib.sha256()
    try:
        _feed(digest, value, set())
    except Exception:  # noqa: BLE001 - an unhashable part: no claim of equality
        return None
    return digest.hexdigest()


def _feed(digest: Any, value: Any, active: set[int]) -> None:
    import pickle  # both already loaded by then: a lookup in sys.modules per call

    import numpy as np

    if value is None or isinstance(value, (bool, int, float, complex, str, bytes)):
        digest.update(f"{type(value).__name__}:{value!r};".encode())
    elif isinstance(value, np.ndarray) and not value.dtype.hasobject:
        array = np.ascontiguousarray(value)
        digest.update(f"ndarray:{array.dtype.str}:{array.shape};".encode())
        digest.update(array.tobytes())
    elif isinstance(value, np.generic):
        digest.update(f"scalar:{value.dtype.str}:".encode() + value.tobytes())
    elif type(value).__module__.startswith("scipy.sparse"):
        csr = value.tocsr()
        digest.update(f"sparse:{csr.shape};".encode())
        for part in (csr.data, csr.indices, csr.indptr):
            _feed(digest, part, active)
    elif isinstance(value, (type, types.FunctionType, types.BuiltinFunctionType, types.ModuleType)):
        digest.update(f"ref:{getattr(value, '__module__', '')}.{getattr(value, '__qualname__', value)};".encode())
    elif id(value) in active:
        digest.update(b"<cycle>;")
    else:
        active.add(id(value))
        try:
            if isinstance(value, Mapping):
                digest.update(f"map:{len(value)};".encode())
                for key in sorted(value, key=repr):
                    _feed(digest, key, active)
                    _feed(digest, value[key], active)
            elif isinstance(value, (list, tuple)) or (isinstance(value, np.ndarray)):
                digest.update(f"seq:{type(value).__name__}:{len(value)};".encode())
                for item in value:
                    _feed(digest, item, active)
            elif isinstance(value, (set, frozenset)):
                digest.update(f"set:{len(value)};".encode())
                for item in sorted(value, key=repr):
                    _feed(digest, item, active)
            else:
                digest.update(f"obj:{type(value).__module__}.{type(value).__qualname__};".encode())
                state = value.__getstate__()
                if state is None:
                    digest.update(pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL))
                else:
                    _feed(digest, state, active)
        finally:
            active.discard(id(value))
