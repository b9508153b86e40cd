"""The Central Agent: turns a validated pipeline into the DAG of stage nodes.

Graph: ``system → data → rom → control → evaluation[<scenario>]`` (one evaluation node per
scenario, so the scenario grid runs in parallel on the executor). Open choices in the
pipeline (``plugin: auto``) are put to the pipeline's ``llm_backend``; its
:class:`~aurora_flow.contracts.Decision` values (choice and rationale) are kept for
run.json. With the built-in ``rule_based`` backend this is the paper's Scripted Pipeline.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import networkx as nx

from aurora_flow.contracts import Decision, Plugin
from aurora_flow.graph import Node, add_node
from aurora_flow.pipeline import AUTO, Pipeline, with_choice
from aurora_flow.registry import Registry, default_registry


@dataclass(frozen=True)
class Assembly:
    """The graph, the pipeline with every ``auto`` filled, and the decisions taken."""

    graph: nx.DiGraph
    pipeline: Pipeline
    decisions: tuple[Decision, ...]


def _node(registry: Registry, node_id: str, stage: str, kind: str, plugin_name: str, config: dict[str, Any]) -> Node:
    info = registry.info(kind, plugin_name)
    return Node(node_id, stage, plugin_name, info.version, info.module, config)


def _ref_config(pipeline: Pipeline, slot: tuple[str, ...]) -> dict[str, Any]:
    ref = pipeline.ref(slot)
    return {"plugin": ref.plugin, "params": pipeline.params[slot].model_dump(mode="json")}


def assemble(pipeline: Pipeline, registry: Registry | None = None) -> Assembly:
    """Build the stage graph of ``pipeline`` (see module docstring)."""
    registry = registry or default_registry()
    spec = pipeline.spec
    llm = registry.get("llm_backend", spec.llm.plugin)
    llm_params = pipeline.params[("llm",)]
    decisions: list[Decision] = []

    rom_plugin: Plugin = registry.get("rom_method", spec.rom.plugin)
    if spec.data.excitation.plugin == AUTO:
        decision = llm.choose(
            "excitation",
            registry.names("excitation"),
            {"rom_method": spec.rom.plugin, "preferred_excitation": getattr(rom_plugin, "preferred_excitation", None)},
            llm_params,
        )
        decisions.append(decision)
        pipeline = with_choice(pipeline, ("data", "excitation"), decision.choice, registry)
        spec = pipeline.spec

    graph = nx.DiGraph()
    system_cfg = _ref_config(pipeline, ("system",))
    system_cfg["data_dir"] = pipeline.data_dir()
    system_cfg["perturbation"] = spec.system.perturbation.model_dump() if spec.system.perturbation else None
    add_node(graph, _node(registry, "system", "system", "system", spec.system.plugin, system_cfg))

    data_cfg = spec.data.model_dump(mode="json", exclude={"excitation"})
    data_cfg["excitation"] = _ref_config(pipeline, ("data", "excitation"))
    data_cfg["sample_time"] = spec.sample_time
    add_node(graph, _node(registry, "data", "data", "excitation", spec.data.excitation.plugin, data_cfg),
             {"system": "system"})

    rom_cfg = _ref_config(pipeline, ("rom",)) | {"validation": spec.rom.validation.model_dump(mode="json")}
    add_node(graph, _node(registry, "rom", "rom", "rom_method", spec.rom.plugin, rom_cfg),
             {"system": "system", "data": "data"})

    control_cfg = _ref_config(pipeline, ("control",)) | {"verification": spec.control.verification.model_dump(mode="json")}
    add_node(graph, _node(registry, "control", "control", "controller", spec.control.plugin, control_cfg),
             {"system": "system", "data": "data", "rom": "rom"})

    evaluation = spec.evaluation.model_dump(mode="json", exclude={"scenarios", "plot"})
    for scenario in spec.evaluation.scenarios:
        cfg = evaluation | {"scenario": scenario.model_dump(mode="json")}
        node = Node(f"evaluation[{scenario.name}]", "evaluation", "", "", "", cfg)
        add_node(graph, node, {"system": "system", "control": "control"})
    return Assembly(graph, pipeline, tuple(decisions))
