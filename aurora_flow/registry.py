"""Plugin registry: discovers plugins through entry points and checks their contract.

Discovery: every entry point of group ``aurora_flow`` names a module; the module is
registered with a pluggy ``PluginManager`` (which validates its hookimpls against
:mod:`aurora_flow.hookspecs`), and each hook's returned plugin objects are checked:

- the object is an instance of the kind's base class in :mod:`aurora_flow.contracts`;
- ``name`` is a lower-case identifier, ``version`` a non-empty string;
- ``Params`` is a pydantic model that forbids extra keys;
- no two plugins of one kind share a name.

Every violation raises :class:`RegistryError` naming the offending distribution and entry point.
"""

from __future__ import annotations

import functools
import re
import types
from collections.abc import Iterable
from dataclasses import dataclass
from importlib import metadata
from typing import Any

import pluggy
from pydantic import BaseModel

from aurora_flow import hookspecs
from aurora_flow.contracts import PLUGIN_BASES, PLUGIN_KINDS, Plugin
from aurora_flow.spec import did_you_mean

_NAME_RE = re.compile(r"^[a-z][a-z0-9_]*$")


class RegistryError(RuntimeError):
    """A plugin distribution broke the contract (import failure, bad attributes, duplicates)."""


class UnknownPluginError(KeyError):
    """A pipeline named a plugin that is not registered."""

    def __init__(self, kind: str, name: str, known: list[str]) -> None:
        self.kind, self.name, self.known = kind, name, known
        what = f"{kind} plugin" if kind else "plugin"
        super().__init__(f"unknown {what} {name!r}{did_you_mean(name, known)} (registered: {', '.join(known) or 'none'})")

    def __str__(self) -> str:  # KeyError quotes its message otherwise
        return str(self.args[0])


@dataclass(frozen=True)
class PluginInfo:
    """Where a registered plugin comes from."""

    kind: str
    name: str
    version: str
    distribution: str
    distribution_version: str
    module: str
    plugin: Plugin

    def to_dict(self) -> dict[str, str]:
        return {
            "kind": self.kind,
            "name": self.name,
            "version": self.version,
            "distribution": self.distribution,
            "distribution_version": self.distribution_version,
            "module": self.module,
        }


class Registry:
    """All registered plugins, by kind and name."""

    def __init__(self) -> None:
        self._pm = pluggy.PluginManager(hookspecs.PROJECT)
        self._pm.add_hookspecs(hookspecs)
        self._infos: dict[tuple[str, str], PluginInfo] = {}

    # ------------------------------------------------------------------ discovery
    @classmethod
    def from_entry_points(cls, group: str = hookspecs.ENTRY_POINT_GROUP) -> Registry:
        """Registry of every plugin module advertised under entry-point ``group``."""
        registry = cls()
        about: dict[int, tuple[str, str]] = {}  # per distribution: each read of .name or .version parses its METADATA

        def distribution(ep: metadata.EntryPoint) -> tuple[str, str]:
            if id(ep.dist) not in about:
                about[id(ep.dist)] = (ep.dist.name, ep.dist.version) if ep.dist else ("<unknown distribution>", "")
            return about[id(ep.dist)]

        entry_points = list(metadata.entry_points(group=group))  # alive while ``about`` is keyed by their ids
        for ep in sorted(entry_points, key=lambda e: (distribution(e)[0] if e.dist else "", e.name)):
            dist_name, dist_version = distribution(ep)
            try:
                module = ep.load()
            except Exception as exc:  # noqa: BLE001 - reported with the distribution's name
                raise RegistryError(
                    f"distribution {dist_name!r}: entry point {ep.name!r} = {ep.value!r} failed to import: "
                    f"{type(exc).__name__}: {exc}"
                ) from exc
            registry.register_module(module, distribution=dist_name, distribution_version=dist_version, entry_point=ep.name)
        return registry

    def register_module(
        self,
        module: types.ModuleType | Any,
        *,
        distribution: str = "<local>",
        distribution_version: str = "",
        entry_point: str | None = None,
    ) -> list[PluginInfo]:
        """Register a module (or any object) implementing hooks; returns the plugins it added."""
        where = f"distribution {distribution!r}" + (f", entry point {entry_point!r}" if entry_point else "")
        if self._pm.is_registered(module):
            return []
        try:
            self._pm.register(module, name=f"{distribution}:{entry_point or getattr(module, '__name__', id(module))}")
            self._pm.check_pending()
        except (pluggy.PluginValidationError, ValueError) as exc:
            self._pm.unregister(module)
            raise RegistryError(f"{where}: invalid hook implementation: {exc}") from exc
        added: list[PluginInfo] = []
        try:
            for kind, hook_name in hookspecs.HOOK_OF_KIND.items():
                impls = [impl for impl in getattr(self._pm.hook, hook_name).get_hookimpls() if impl.plugin is module]
                for impl in impls:
                    returned = impl.function()
                    for plugin in _as_list(returned, where, hook_name):
                        added.append(self._check_and_add(kind, plugin, where, distribution, distribution_version))
        except RegistryError:
            for info in added:
                self._infos.pop((info.kind, info.name), None)
            self._pm.unregister(module)
            raise
        return added

    def _check_and_add(self, kind: str, plugin: Any, where: str, dist: str, dist_version: str) -> PluginInfo:
        base = PLUGIN_BASES[kind]
        label = f"{where}: {kind} plugin {getattr(plugin, 'name', type(plugin).__name__)!r}"
        if isinstance(plugin, type):
            raise RegistryError(f"{label}: the hook returned the class {plugin.__name__}; return an instance")
        if not isinstance(plugin, base):
            raise RegistryError(f"{label}: must be an instance of aurora_flow.contracts.{base.__name__}")
        for attr in ("name", "version", "Params"):
            if not hasattr(plugin, attr):
                raise RegistryError(f"{label}: missing required attribute {attr!r}")
        if not isinstance(plugin.name, str) or not _NAME_RE.match(plugin.name):
            raise RegistryError(f"{label}: name must be a lower-case identifier, got {plugin.name!r}")
        if not isinstance(plugin.version, str) or not plugin.version:
            raise RegistryError(f"{label}: version must be a non-empty string")
        params = plugin.Params
        if not (isinstance(params, type) and issubclass(params, BaseModel)):
            raise RegistryError(f"{label}: Params must be a pydantic BaseModel subclass")
        if params.model_config.get("extra") != "forbid":
            raise RegistryError(f"{label}: Params must forbid unknown keys (model_config extra='forbid')")
        key = (kind, plugin.name)
        if key in self._infos:
            other = self._infos[key]
            raise RegistryError(
                f"{label}: duplicate {kind} name {plugin.name!r}, already registered by distribution "
                f"{other.distribution!r} (module {other.module})"
            )
        info = PluginInfo(kind, plugin.name, plugin.version, dist, dist_version, type(plugin).__module__, plugin)
        self._infos[key] = info
        return info

    # ------------------------------------------------------------------ lookup
    def get(self, kind: str, name: str) -> Plugin:
        """The plugin of ``kind`` called ``name``; :class:`UnknownPluginError` with a hint otherwise."""
        return self.info(kind, name).plugin

    def info(self, kind: str, name: str) -> PluginInfo:
        if kind not in PLUGIN_KINDS:
            raise ValueError(f"unknown plugin kind {kind!r} (kinds: {', '.join(PLUGIN_KINDS)})")
        try:
            return self._infos[(kind, name)]
        except KeyError:
            raise UnknownPluginError(kind, name, self.names(kind)) from None

    def stage_module(self, stage: str) -> str:
        """The module that runs nodes of the registered stage ``stage``."""
        return self.info("stage", stage).plugin.module

    def names(self, kind: str) -> list[str]:
        return sorted(name for k, name in self._infos if k == kind)

    def infos(self) -> list[PluginInfo]:
        return sorted(self._infos.values(), key=lambda i: (PLUGIN_KINDS.index(i.kind), i.name))


def _as_list(returned: Any, where: str, hook_name: str) -> Iterable[Any]:
    if returned is None:
        return []
    if isinstance(returned, (list, tuple)):
        return returned
    raise RegistryError(f"{where}: hook {hook_name} must return a list of plugins, got {type(returned).__name__}")


@functools.cache
def default_registry() -> Registry:
    """The process-wide registry of installed plugins (discovered once)."""
    return Registry.from_entry_points()
