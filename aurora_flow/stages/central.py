"""The Central Agent: turns a validated pipeline into the DAG of stage nodes.

Graph: ``system → data → rom → control → evaluation[<scenario>]`` (one evaluation node per
scenario, so the scenario grid runs in parallel on the executor); with
``evaluation.reference_design: full_order`` also ``data → reference_rom → reference_control →
reference_evaluation[<scenario>]``, the same design on the full-order model (J*). Each ``code.tasks`` entry
is a node ``code[<name>]`` (the Code Agent) upstream of the node whose slot names the
generated plugin (system, data for an excitation, rom, control), feeding it input
``code[<name>]``; a generated controller also feeds the evaluation nodes. Open choices in the
pipeline (``plugin: auto``) are put to the pipeline's ``llm_backend``; its
:class:`~aurora_flow.contracts.Decision` values (choice and rationale) are kept for
run.json. With the built-in ``rule_based`` backend this is the paper's Scripted Pipeline.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from aurora_flow.contracts import Decision, Plugin
from aurora_flow.graph import Node, add_node
from aurora_flow.pipeline import AUTO, Pipeline, generated_names, with_choice
from aurora_flow.registry import Registry, default_registry

if TYPE_CHECKING:
    import networkx as nx


@dataclass(frozen=True)
class Assembly:
    """The graph, the pipeline with every ``auto`` filled, and the decisions taken."""

    graph: nx.DiGraph
    pipeline: Pipeline
    decisions: tuple[Decision, ...]


GENERATED_VERSION = "generated"


def _node(registry: Registry, node_id: str, stage: str, kind: str, plugin_name: str, config: dict[str, Any]) -> Node:
    try:
        info = registry.info(kind, plugin_name)
    except KeyError:  # written by an upstream Code node: identified by that node's fingerprint
        return Node(node_id, stage, registry.stage_module(stage), plugin_name, GENERATED_VERSION, "", config)
    return Node(node_id, stage, registry.stage_module(stage), plugin_name, info.version, info.module, config)


def _ref_config(pipeline: Pipeline, slot: tuple[str, ...]) -> dict[str, Any]:
    ref = pipeline.ref(slot)
    params = pipeline.params[slot].model_dump(mode="json") if slot in pipeline.params else dict(ref.params)
    return {"plugin": ref.plugin, "params": params}


def _code_nodes(graph: nx.DiGraph, pipeline: Pipeline, registry: Registry, runtime: dict[str, Any]) -> None:
    from aurora_flow.stages import code as code_stage  # the Code Agent, judge and sandbox: only for code.tasks

    spec = pipeline.spec
    for i, task in enumerate(spec.code.tasks):
        ref = task.llm or spec.llm
        params = pipeline.params.get(("code", "tasks", i, "llm")) if task.llm else pipeline.params[("llm",)]
        llm_cfg = {"plugin": ref.plugin, "params": params.model_dump(mode="json")}
        cfg = code_stage.node_config(task.model_dump(mode="json"), llm_cfg, spec.code.limits.model_dump(mode="json"))
        info = registry.info("llm_backend", ref.plugin)
        add_node(graph, Node(f"code[{task.name}]", "code", registry.stage_module("code"), ref.plugin, info.version,
                             info.module, cfg, runtime))


def _code_inputs(spec: Any, kind: str, plugin_name: str) -> dict[str, str]:
    return {f"code[{t.name}]": f"code[{t.name}]" for t in spec.code.tasks if (t.kind, t.name) == (kind, plugin_name)}


def assemble(pipeline: Pipeline, registry: Registry | None = None, *, llm_cache_dir: str | None = None,
             transcript: str | None = None) -> Assembly:
    """Build the stage graph of ``pipeline`` (see module docstring).

    ``llm_cache_dir`` and ``transcript`` are where Code nodes keep LLM replies and the
    exchange log (runtime only: not part of any fingerprint).
    """
    import networkx as nx

    registry = registry or default_registry()
    spec = pipeline.spec
    llm = registry.get("llm_backend", spec.llm.plugin)
    llm_params = pipeline.params[("llm",)]
    decisions: list[Decision] = []

    generated_rom = spec.rom.plugin in generated_names(spec, "rom_method")
    rom_plugin: Plugin | None = None if generated_rom else registry.get("rom_method", spec.rom.plugin)
    if spec.data.excitation.plugin == AUTO:
        decision = llm.choose(
            "excitation",
            registry.names("excitation"),
            {"rom_method": spec.rom.plugin, "preferred_excitation": getattr(rom_plugin, "preferred_excitation", None)},
            llm_params,
            cache_dir=llm_cache_dir,
        )
        decisions.append(decision)
        pipeline = with_choice(pipeline, ("data", "excitation"), decision.choice, registry)
        spec = pipeline.spec

    graph = nx.DiGraph()
    runtime = {k: v for k, v in {"llm_cache_dir": llm_cache_dir, "transcript": transcript}.items() if v}
    _code_nodes(graph, pipeline, registry, runtime)
    system_cfg = _ref_config(pipeline, ("system",))
    system_cfg["data_dir"] = pipeline.data_dir()
    if ("system",) in pipeline.params:  # an edited model file is a new node (not a generated plugin's)
        system_cfg["source_digest"] = registry.get("system", spec.system.plugin).source_digest(
            pipeline.params[("system",)], pipeline.data_dir())
    system_cfg["perturbation"] = spec.system.perturbation.model_dump() if spec.system.perturbation else None
    add_node(graph, _node(registry, "system", "system", "system", spec.system.plugin, system_cfg),
             _code_inputs(spec, "system", spec.system.plugin))

    data_cfg = spec.data.model_dump(mode="json", exclude={"excitation"})
    data_cfg["excitation"] = _ref_config(pipeline, ("data", "excitation"))
    data_cfg["sample_time"] = spec.sample_time
    data_cfg["simulation_method"] = spec.simulation
    add_node(graph, _node(registry, "data", "data", "excitation", spec.data.excitation.plugin, data_cfg),
             {"system": "system"} | _code_inputs(spec, "excitation", spec.data.excitation.plugin))

    rom_cfg = _ref_config(pipeline, ("rom",)) | {"validation": spec.rom.validation.model_dump(mode="json")}
    add_node(graph, _node(registry, "rom", "rom", "rom_method", spec.rom.plugin, rom_cfg),
             {"system": "system", "data": "data"} | _code_inputs(spec, "rom_method", spec.rom.plugin))

    control_cfg = _ref_config(pipeline, ("control",)) | {"verification": spec.control.verification.model_dump(mode="json")}
    add_node(graph, _node(registry, "control", "control", "controller", spec.control.plugin, control_cfg),
             {"system": "system", "data": "data", "rom": "rom"} | _code_inputs(spec, "controller", spec.control.plugin))

    evaluation = spec.evaluation.model_dump(mode="json", exclude={"scenarios", "plot", "simulator", "reference_design",
                                                                  "performance_limit"})  # the verdict's, not the loop's
    evaluation["simulation_method"] = spec.evaluation.simulator or spec.simulation
    supervised = _supervision_config(graph, pipeline)
    for scenario in spec.evaluation.scenarios:
        cfg = evaluation | {"scenario": scenario.model_dump(mode="json")}
        inputs = _code_inputs(spec, "controller", spec.control.plugin) | {"system": "system", "control": "control"}
        stage = "evaluation"
        if supervised:  # the supervised loop re-runs subgraphs of these nodes (supervision.responses)
            cfg["supervision"] = supervised
            inputs |= {"rom": "rom", "data": "data"}
            stage = "supervised_evaluation"
        module = registry.stage_module(stage)
        add_node(graph, Node(f"evaluation[{scenario.name}]", "evaluation", module, "", "", "", cfg), inputs)
    if spec.evaluation.reference_design == "full_order":
        _reference_design(graph, pipeline, registry, rom_cfg["validation"], control_cfg, evaluation)
    return Assembly(graph, pipeline, tuple(decisions))


#: node ids of the reference design (J*) start with this
REFERENCE = "reference_"


def is_reference(node_id: str) -> bool:
    """Whether ``node_id`` belongs to the reference design (J*), not to the design itself."""
    return node_id.startswith(REFERENCE)


def _reference_design(graph: nx.DiGraph, pipeline: Pipeline, registry: Registry, rom_validation: dict[str, Any],
                      control_cfg: dict[str, Any], evaluation: dict[str, Any]) -> None:
    """J* (Criterion 3): the pipeline's controller plugin and params designed on the full-order
    model (ROM method ``full_order``) and evaluated, unsupervised, on the same scenarios. Its
    verification keeps the closed-loop spectral radius: the loop *is* the full-order one, and
    the robustness sweep on an N-state loop is the cost the reduction exists to avoid."""
    spec = pipeline.spec
    rom_cfg = {"plugin": "full_order", "params": {}, "validation": rom_validation}
    add_node(graph, _node(registry, f"{REFERENCE}rom", "rom", "rom_method", "full_order", rom_cfg),
             {"system": "system", "data": "data"})
    verification = control_cfg["verification"] | {"full_order": False, "robustness": False, "rom_loop": False}
    code = _code_inputs(spec, "controller", spec.control.plugin)
    add_node(graph, _node(registry, f"{REFERENCE}control", "control", "controller", spec.control.plugin,
                          control_cfg | {"verification": verification}),
             {"system": "system", "data": "data", "rom": f"{REFERENCE}rom"} | code)
    module = registry.stage_module("evaluation")
    for scenario in spec.evaluation.scenarios:
        cfg = evaluation | {"scenario": scenario.model_dump(mode="json")}
        add_node(graph, Node(f"{REFERENCE}evaluation[{scenario.name}]", "evaluation", module, "", "", "", cfg),
                 code | {"system": "system", "control": f"{REFERENCE}control"})


def _supervision_config(graph: nx.DiGraph, pipeline: Pipeline) -> dict[str, Any] | None:
    """``supervision`` config of supervised evaluation nodes: the spec section, the pipeline name
    and the definitions of the nodes a response rebuilds (None when ``mode: none``)."""
    spec = pipeline.spec
    if spec.supervision.mode == "none":
        return None
    from aurora_flow.supervision.responses import BASE_NODES, node_definition

    upstream = {nid: node_definition(graph.nodes[nid]["node"]) for nid in BASE_NODES}
    return spec.supervision.model_dump(mode="json") | {"pipeline": spec.name, "upstream": upstream}
