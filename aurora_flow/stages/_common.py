"""Helpers shared by the stage modules: plugin look-up with validated params."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from aurora_flow.contracts import Plugin, PluginParams
from aurora_flow.registry import default_registry


def plugin_and_params(kind: str, config: Mapping[str, Any]) -> tuple[Any, PluginParams]:
    """The registered plugin named by ``config['plugin']`` and its validated ``config['params']``."""
    plugin: Plugin = default_registry().get(kind, config["plugin"])
    return plugin, plugin.Params.model_validate(config.get("params", {}))


def plugin_config(kind: str, name: str, params: PluginParams) -> dict[str, Any]:
    """JSON config fragment identifying a plugin and its (validated, canonical) params."""
    info = default_registry().info(kind, name)
    return {"plugin": name, "params": params.model_dump(mode="json"), "module": info.module, "version": info.version}
