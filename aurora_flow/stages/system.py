"""System stage: build the full-order model from its plugin (optionally perturbed).

``system.perturbation`` in a pipeline changes the plant every later stage sees (design and
evaluation alike); per-scenario perturbations of the evaluation plant live in the
evaluation scenarios instead.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from aurora_flow.contracts import System
from aurora_flow.graph import StageOutput
from aurora_flow.stages._common import plugin_and_params


def run(config: Mapping[str, Any], inputs: Mapping[str, Any]) -> StageOutput:
    plugin, params = plugin_and_params("system", config, inputs)
    system = plugin.build(params, data_dir=config.get("data_dir"))
    perturbation = config.get("perturbation")
    if perturbation:
        system = system.at({perturbation["parameter"]: perturbation["scale"]})
    return StageOutput(system, describe(system))


def describe(system: System) -> dict[str, Any]:
    """The stage's report: the system's metadata, channel names and units, declared parameters
    and current scales."""
    meta = system.metadata
    report = meta.to_dict() | {"input_names": list(meta.input_names), "output_names": list(meta.output_names),
                               "input_units": list(meta.input_units), "output_units": list(meta.output_units)}
    report["parameters"] = [
        {"name": p.name, "nominal": p.nominal, "unit": p.unit, "description": p.description} for p in system.parameters
    ]
    report["scales"] = dict(system.scales)
    return report
