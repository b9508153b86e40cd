"""Helpers shared by the stage modules: plugin look-up with validated params."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pydantic import ValidationError

from aurora_flow import generated
from aurora_flow.contracts import Check, Plugin, PluginParams, StageFailure
from aurora_flow.registry import default_registry


def plugin_and_params(kind: str, config: Mapping[str, Any],
                      inputs: Mapping[str, Any] | None = None) -> tuple[Any, PluginParams]:
    """The plugin named by ``config['plugin']`` and its validated ``config['params']``.

    A plugin written by an upstream Code node (a ``GeneratedModule`` among ``inputs``) is its
    sandboxed stand-in (:func:`aurora_flow.generated.plugin_of`; so is a stand-in passed
    directly, as the judge does); its params, which could not be checked before it existed,
    are validated here, by the generated Params in its worker.
    """
    name = config["plugin"]
    made = [a for a in (inputs or {}).values()
            if isinstance(a, generated.GeneratedModule) and (a.kind, a.name) == (kind, name)]
    ready = [a for a in (inputs or {}).values()
             if isinstance(a, generated.StandIn) and (a.kind, a.name) == (kind, name)]
    if not made and not ready:
        plugin: Plugin = default_registry().get(kind, name)
        return plugin, plugin.Params.model_validate(config.get("params", {}))
    plugin = ready[0] if ready else generated.plugin_of(made[0])
    try:
        return plugin, plugin.Params.model_validate(config.get("params", {}))
    except ValidationError as exc:
        raise StageFailure(kind, f"params of the generated plugin {name!r} are invalid: "
                                 f"{exc.error_count()} error(s): {exc.errors(include_url=False)[0]['msg']}",
                           [Check("params", 0.0, 1.0, False, ">=", str(exc)[:500])]) from None
