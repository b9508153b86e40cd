"""Node fingerprints: what a cached result depends on, hashed and readable.

``fingerprint = SHA-256(stage, plugin name, plugin version, code hash, canonical config,
upstream fingerprints)``. The code hash covers the plugin's module and the stage's module and,
transitively, the numerics they use (:func:`code_closure`: modules of the plugin's own
package, the built-in plugins, ``aurora_flow.algorithms``, ``.stages``, ``.supervision``,
``.contracts`` and ``.datasets`` reached through module globals; engine modules such as the
graph or the cache do not change results and are left out), each parsed and unparsed with
:mod:`ast` so comments, docstrings and formatting do not count. Imports made inside function
bodies are not seen.
Cache keys spell their parts out (``rom/pod_galerkin@0.1.0/<sha256>``) so a key can be
decoded by eye or by :func:`decode_key` (Hamilton's habit of readable cache keys).
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib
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
    module = sys.modules.get(module_name)
    if module is None:
        module = __import__(module_name, fromlist=["_"])
    try:
        source = inspect.getsource(module)
    except (OSError, TypeError):
        return sha256_text(f"<no source for {module_name}>")
    return sha256_text(_strip_docstrings(source))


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
    """``module_name`` and, transitively, the result-relevant modules its globals refer to."""
    own = module_name.split(".")[0]
    own = "" if own == "aurora_flow" else own  # the engine package itself is filtered by RESULT_PACKAGES
    seen: set[str] = set()
    stack = [module_name]
    while stack:
        name = stack.pop()
        if name in seen:
            continue
        seen.add(name)
        module = sys.modules.get(name) or importlib.import_module(name)
        for value in list(vars(module).values()):
            try:
                dep = value.__name__ if isinstance(value, types.ModuleType) else getattr(value, "__module__", None)
            except Exception:  # noqa: BLE001 - exotic objects in a module namespace
                continue
            if isinstance(dep, str) and dep not in seen and dep in sys.modules and _counts(dep, own):
                stack.append(dep)
    return tuple(sorted(seen))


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
