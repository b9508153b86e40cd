"""The Python API behind every CLI command: validate, plan, run, plugins, schema, cache.

The CLI only parses arguments and prints; each command is one call here, so the Python API
and the CLI cannot disagree. ``run`` validates and assembles everything before it writes
anything: a bad pipeline changes nothing on disk.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from aurora_flow import __version__
from aurora_flow.cache import ResultCache, default_cache_dir
from aurora_flow.graph import NodeResult, PlanEntry, ProgressHook, plan as plan_graph, run_graph
from aurora_flow.pipeline import Pipeline, from_spec, load_pipeline
from aurora_flow.registry import Registry, default_registry
from aurora_flow.spec import PipelineSpec
from aurora_flow.stages.central import Assembly, assemble

RUN_JSON = "run.json"
TRACKING_PNG = "tracking.png"


def validate(source: str | Path | PipelineSpec, registry: Registry | None = None) -> Pipeline:
    """Load and validate a pipeline (file path or spec) and preflight its system plugin.

    Raises ``SpecError`` for an invalid pipeline and ``FileNotFoundError`` (naming the file,
    where it was looked for and where to get it) when the system's data is missing.
    """
    registry = registry or default_registry()
    pipeline = from_spec(source, registry) if isinstance(source, PipelineSpec) else load_pipeline(source, registry)
    system = registry.get("system", pipeline.spec.system.plugin)
    system.preflight(pipeline.params[("system",)], data_dir=pipeline.data_dir())
    return pipeline


def _cache(pipeline: Pipeline, cache_dir: str | Path | None, no_cache: bool) -> ResultCache | None:
    if no_cache or not pipeline.spec.cache.enabled:
        return None
    directory = cache_dir or pipeline.spec.cache.dir or default_cache_dir()
    return ResultCache(directory)


def plan(source: str | Path | PipelineSpec, *, cache_dir: str | Path | None = None,
         registry: Registry | None = None) -> tuple[Assembly, list[PlanEntry]]:
    """The graph and, per node, cached / stale (with cause) / new."""
    pipeline = validate(source, registry)
    assembly = assemble(pipeline, registry)
    cache = _cache(pipeline, cache_dir, False)
    try:
        return assembly, plan_graph(assembly.graph, cache, pipeline.spec.name)
    finally:
        if cache is not None:
            cache.close()


@dataclass(frozen=True)
class RunOutcome:
    result: dict[str, Any]
    nodes: dict[str, NodeResult]
    assembly: Assembly

    @property
    def ok(self) -> bool:
        return self.result["status"] == "ok"


def run(
    source: str | Path | PipelineSpec,
    *,
    out: str | Path | None = None,
    cache_dir: str | Path | None = None,
    no_cache: bool = False,
    rerun: Iterable[str] = (),
    executor: str | None = None,
    progress: ProgressHook | None = None,
    registry: Registry | None = None,
) -> RunOutcome:
    """Run a pipeline; write ``run.json`` (and ``tracking.png``) into ``out`` if given."""
    registry = registry or default_registry()
    pipeline = validate(source, registry)
    assembly = assemble(pipeline, registry)
    rerun = list(rerun)
    from aurora_flow.graph import affected

    affected(assembly.graph, rerun)  # unknown stage names fail before any work
    executor_name = executor or pipeline.spec.executor.plugin
    executor_plugin = registry.get("executor", executor_name)
    executor_params = (
        pipeline.params[("executor",)] if executor_name == pipeline.spec.executor.plugin else executor_plugin.Params()
    )
    cache = _cache(pipeline, cache_dir, no_cache)
    start = time.perf_counter()
    try:
        nodes = run_graph(assembly.graph, cache=cache, pipeline_name=pipeline.spec.name, executor=executor_plugin,
                          executor_params=executor_params, rerun=rerun, progress=progress)
    finally:
        if cache is not None:
            cache.close()
    result = run_record(assembly, nodes, time.perf_counter() - start, executor_name)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / RUN_JSON).write_text(json.dumps(result, indent=2, allow_nan=False, default=_json_default) + "\n")
        if pipeline.spec.evaluation.plot:
            scenarios = [n.output.artifact for n in nodes.values() if n.stage == "evaluation" and n.output is not None]
            if scenarios:
                from aurora_flow.plots import plot_tracking

                plot_tracking(scenarios, out / TRACKING_PNG, title=pipeline.spec.name)
    return RunOutcome(result, nodes, assembly)


def _json_default(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    return str(value)


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


def run_record(assembly: Assembly, nodes: dict[str, NodeResult], seconds: float, executor: str) -> dict[str, Any]:
    """The run.json document (schema in the README)."""
    spec = assembly.pipeline.spec
    record: dict[str, Any] = {
        "aurora_flow_version": __version__,
        "pipeline": {"name": spec.name, "file": assembly.pipeline.filename,
                     "spec": spec.model_dump(mode="json")},
        "executor": executor,
        "decisions": [{"question": d.question, "choice": d.choice, "rationale": d.rationale} for d in assembly.decisions],
        "nodes": [n.to_dict() for n in nodes.values()],
        "status": "ok" if all(n.status in ("executed", "cached") for n in nodes.values()) else "failed",
        "seconds": round(seconds, 6),
    }
    for stage in ("system", "data", "rom", "control"):
        node = nodes.get(stage)
        record[stage] = dict(node.output.report) if node is not None and node.output is not None else None
    scenarios = [dict(n.output.report) for n in nodes.values() if n.stage == "evaluation" and n.output is not None]
    scores = [s["j_track"] for s in scenarios]
    finite = [s for s in scores if isinstance(s, float)]
    mean = sum(finite) / len(finite) if finite and len(finite) == len(scores) else ("inf" if scores else None)
    record["evaluation"] = {"scenarios": scenarios, "j_track_mean": mean}
    return _finite(record)


def plugin_table(registry: Registry | None = None) -> list[dict[str, str]]:
    """Kind, name, version, distribution and module of every registered plugin."""
    registry = registry or default_registry()
    return [info.to_dict() | {"description": info.plugin.description} for info in registry.infos()]


def json_schema() -> dict[str, Any]:
    """JSON Schema of a pipeline file (for editor completion)."""
    schema = PipelineSpec.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "aurora-flow pipeline"
    return schema


def cache_info(cache_dir: str | Path | None = None) -> dict[str, Any]:
    with ResultCache(cache_dir or default_cache_dir()) as cache:
        info = cache.info()
    return {"directory": info.directory, "entries": info.entries, "size_bytes": info.size_bytes, "nodes": info.nodes}


def cache_clear(cache_dir: str | Path | None = None) -> int:
    with ResultCache(cache_dir or default_cache_dir()) as cache:
        return cache.clear()
