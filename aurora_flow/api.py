"""The Python API behind every CLI command: validate, plan, run, plugins, schema, cache.

The CLI only parses arguments and prints; each command is one call here, so the Python API
and the CLI cannot disagree. ``run`` validates and assembles everything before it writes
anything: a bad pipeline changes nothing on disk.
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from aurora_flow import __version__
from aurora_flow.cache import ResultCache, default_cache_dir
from aurora_flow.graph import NodeResult, PlanEntry, ProgressHook, plan as plan_graph, run_graph
from aurora_flow.pipeline import Pipeline, from_mapping, from_spec, load_pipeline, outline_issues, parse_pipeline
from aurora_flow.registry import Registry, default_registry
from aurora_flow.spec import PipelineSpec, SpecError, SpecIssue
from aurora_flow.stages.central import REFERENCE, Assembly, assemble, is_reference
from aurora_flow.supervision.categories import FAULT_TRIALS, single_trials, truth
from aurora_flow.report import REPORT_HTML, RUN_JSON, write_report
from aurora_flow.verdict import rom_accuracy_check, verdict

LLM_TRANSCRIPT = "llm-transcript.jsonl"  # Code nodes' LLM exchanges (replay backend input)
GENERATED_STORE = "generated"  # validated generated modules, <cache dir>/generated/<sha256>.py (a record only)
TRACKING_PNG = "tracking.png"
DESIGN_YAML = "design.yaml"  # a design loop's final design
SUPERVISION_PNG = "supervision.png"


#: what the API reads a pipeline from: a file path or shipped name, YAML text (a string with a
#: newline), a dict (as the YAML parses to) or a :class:`PipelineSpec`
PipelineSource = str | Path | Mapping[str, Any] | PipelineSpec


def _load(source: PipelineSource, registry: Registry) -> Pipeline:
    if isinstance(source, PipelineSpec):
        return from_spec(source, registry)
    if isinstance(source, str) and "\n" in source:
        return parse_pipeline(source, "<string>", registry)
    if isinstance(source, (str, Path)):
        return load_pipeline(source, registry)
    return from_mapping(dict(source) if isinstance(source, Mapping) else source, registry)


def validate(source: PipelineSource, registry: Registry | None = None, *,
             download: bool = False) -> Pipeline:
    """Load and validate a pipeline (:data:`PipelineSource`: a file path or shipped name, YAML
    text, a dict, or a spec) and preflight its system plugin.

    Raises ``SpecError`` for an invalid pipeline and ``FileNotFoundError`` (naming the file,
    where it was looked for and where to get it) when the system's data is missing and cannot
    be had. Without ``download`` (``aurora validate``, ``plan``) nothing touches the network:
    data a run would download is a note in ``pipeline.notes``; with it (a run) the data is
    fetched now, so a run without its data fails before anything executes.
    """
    from aurora_flow.datasets import DataNotLocal, without_downloads

    registry = registry or default_registry()
    pipeline = _load(source, registry)
    if ("system",) in pipeline.params:  # a generated system (code.tasks) has nothing to preflight yet
        system = registry.get("system", pipeline.spec.system.plugin)
        guard = contextlib.nullcontext() if download else without_downloads()
        params = pipeline.params[("system",)]
        try:
            with guard:
                system.preflight(params, data_dir=pipeline.data_dir())
        except DataNotLocal as exc:
            pipeline.notes.append(str(exc).splitlines()[0])
        else:
            try:
                outline = system.outline(params, data_dir=pipeline.data_dir())
            except ValueError as exc:  # the plugin's own description of what cannot be built
                line, col = pipeline.source.locate(("system", "params"))
                raise SpecError([SpecIssue(pipeline.filename, line, col, "system.params", str(exc))]) from None
            issues = outline_issues(pipeline, outline)
            if issues:
                raise SpecError(issues)
    return pipeline


def _cache_directory(pipeline: Pipeline, cache_dir: str | Path | None, no_cache: bool) -> Path | None:
    if no_cache or not pipeline.spec.cache.enabled:
        return None
    return Path(cache_dir or pipeline.spec.cache.dir or default_cache_dir())


def _cache(pipeline: Pipeline, cache_dir: str | Path | None, no_cache: bool) -> ResultCache | None:
    directory = _cache_directory(pipeline, cache_dir, no_cache)
    return None if directory is None else ResultCache(directory, max_size=pipeline.spec.cache.max_size)


def plan(source: PipelineSource, *, cache_dir: str | Path | None = None,
         registry: Registry | None = None) -> tuple[Assembly, list[PlanEntry]]:
    """The graph and, per node, cached / stale (with cause) / new."""
    pipeline = validate(source, registry)
    assembly = assemble(pipeline, registry)
    directory = _cache_directory(pipeline, cache_dir, False)
    cache = ResultCache(directory, max_size=None) if directory is not None and directory.is_dir() else None  # creates nothing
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
    source: PipelineSource,
    *,
    out: str | Path | None = None,
    cache_dir: str | Path | None = None,
    no_cache: bool = False,
    rerun: Iterable[str] = (),
    executor: str | None = None,
    progress: ProgressHook | bool | None = None,
    registry: Registry | None = None,
) -> RunOutcome:
    """Run a pipeline — through its design loop when it has a ``design_loop`` section — and write
    ``run.json``, the figures and ``report.html`` (a design loop adds its final ``design.yaml``)
    into ``out`` if given. ``progress=True`` prints a line per node to stderr as it starts and ends."""
    progress = print_progress if progress is True else (progress or None)
    registry = registry or default_registry()
    pipeline = validate(source, registry, download=True)
    rerun = list(rerun)
    if pipeline.spec.design_loop is not None:
        outcome = design_loop(pipeline, out=out, cache_dir=cache_dir, no_cache=no_cache, rerun=rerun,
                              executor=executor, progress=progress, registry=registry)
    else:
        outcome = _execute(pipeline, registry, out=out, cache_dir=cache_dir, no_cache=no_cache, rerun=rerun,
                           executor=executor, progress=progress)
    if out is not None:
        _write(Path(out), outcome)
    return outcome


def print_progress(event: str, node_id: str, done: int, total: int) -> None:
    """The Python API's progress (``progress=True``): one line per node event on stderr."""
    if event == "planned":
        return
    print(f"[{done}/{total}] {node_id}: {event}", file=sys.stderr, flush=True)


def _execute(pipeline: Pipeline, registry: Registry, *, out: str | Path | None, cache_dir: str | Path | None,
             no_cache: bool, rerun: list[str], executor: str | None, progress: ProgressHook | None) -> RunOutcome:
    """Assemble and run the graph of ``pipeline`` once; the run record, nothing written."""
    directory = _cache_directory(pipeline, cache_dir, no_cache)
    transcript = str(Path(out).resolve() / LLM_TRANSCRIPT) if out is not None and pipeline.spec.code.tasks else None
    assembly = assemble(pipeline, registry, llm_cache_dir=str(directory) if directory else None,
                        transcript=transcript)
    from aurora_flow.graph import affected

    affected(assembly.graph, rerun)  # unknown stage names fail before any work
    executor_name = executor or pipeline.spec.executor.plugin
    executor_plugin = registry.get("executor", executor_name)
    executor_params = (
        pipeline.params[("executor",)] if executor_name == pipeline.spec.executor.plugin else executor_plugin.Params()
    )
    cache = _cache(pipeline, cache_dir, no_cache)
    attach_supervision_cache(assembly.graph, directory)
    start = time.perf_counter()
    try:
        nodes = run_graph(assembly.graph, cache=cache, pipeline_name=pipeline.spec.name, executor=executor_plugin,
                          executor_params=executor_params, rerun=rerun, progress=progress)
    finally:
        if cache is not None:
            cache.close()
    if directory is not None:  # the validated modules, by content hash, beside the cache (never imported)
        from aurora_flow.code_agent import store_module
        from aurora_flow.generated import GeneratedModule

        for node in nodes.values():
            if node.output is not None and isinstance(node.output.artifact, GeneratedModule):
                store_module(node.output.artifact.source, directory / GENERATED_STORE)
    return RunOutcome(run_record(assembly, nodes, time.perf_counter() - start, executor_name), nodes, assembly)


def _write(out: Path, outcome: RunOutcome) -> None:
    """run.json, the figures, and a design loop's final design.yaml, into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    for stale in (TRACKING_PNG, SUPERVISION_PNG, DESIGN_YAML, REPORT_HTML):  # no previous run's file sits beside this one's
        (out / stale).unlink(missing_ok=True)
    result, nodes, spec = outcome.result, outcome.nodes, outcome.assembly.pipeline.spec
    (out / RUN_JSON).write_text(json.dumps(result, indent=2, allow_nan=False, default=_json_default) + "\n")
    if "design_loop" in result:
        (out / DESIGN_YAML).write_text(result["design_loop"]["final_design_yaml"])
    if spec.evaluation.plot:
        scenarios = [n.output.artifact for n in nodes.values()
                     if n.stage == "evaluation" and n.output is not None and not is_reference(n.id)]
        if scenarios:
            from aurora_flow.plots import plot_tracking

            records = {sc["name"]: sc for sc in result["evaluation"]["scenarios"]}
            plot_tracking(scenarios, out / TRACKING_PNG, records=records, system=result.get("system"), title=spec.name)
        supervised = [sc for sc in scenarios if getattr(sc, "series", None)]
        if supervised:
            from aurora_flow.plots import plot_supervision

            plot_supervision(supervised, out / SUPERVISION_PNG, title=f"{spec.name}: supervision")
    write_report(out)


def report(directory: str | Path) -> Path:
    """Rebuild ``directory/report.html`` from the run.json and figures in ``directory``."""
    return write_report(directory)


def design_loop(pipeline: Pipeline, *, out: str | Path | None = None, cache_dir: str | Path | None = None,
                no_cache: bool = False, rerun: Iterable[str] = (), executor: str | None = None,
                progress: ProgressHook | None = None, registry: Registry | None = None) -> RunOutcome:
    """Algorithm 1's Phase-1 loop (:mod:`aurora_flow.design_loop`): design, evaluate, let the LLM
    backend route the evidence to one node's redesign, keep it if it fails fewer named checks or
    lowers the mean J_track (:func:`_improves`); every run goes through the cached DAG, so only
    the redesigned node and what follows re-execute.
    The outcome is the best design's, its record extended by ``design_loop``."""
    from aurora_flow import design_loop as loop_rules

    registry = registry or default_registry()
    spec = pipeline.spec.model_copy(update={"design_loop": None})
    settings = pipeline.spec.design_loop
    assert settings is not None
    current = from_spec(spec, registry, name=pipeline.filename)
    llm = registry.get("llm_backend", spec.llm.plugin)
    directory = _cache_directory(pipeline, cache_dir, no_cache)

    def execute(p: Pipeline, again: list[str]) -> RunOutcome:
        return _execute(p, registry, out=out, cache_dir=cache_dir, no_cache=no_cache, rerun=again,
                        executor=executor, progress=progress)

    best = execute(current, list(rerun))
    iterations = [_loop_entry(0, "initial design", None, True, best)]
    rejected: set[str] = set()
    control = current.params.get(("control",))
    search = loop_rules.RhoSearch(float(control.rho), settings.rho_factor) if hasattr(control, "rho") else None
    for k in range(1, settings.iterations + 1):
        changes = {c.label: c for c in loop_rules.candidates(current, best.result, registry, settings, search)
                   if c.label not in rejected}
        facts = loop_rules.evidence(best.result, current, settings) | {
            "rejected": sorted(rejected), "bracketed": search.bracketed() if search is not None else []}
        decision = llm.choose("redesign", [*changes, loop_rules.STOP], facts, current.params[("llm",)],
                              cache_dir=str(directory) if directory else None)
        if decision.choice not in changes:
            iterations.append({"iteration": k, "diagnosis": decision.rationale, "change": None})
            break
        change = changes[decision.choice]
        try:
            trial_pipeline = loop_rules.apply(current, change, registry)
        except SpecError as exc:  # the plugin refuses the value: a rejected redesign, said so
            iterations.append({"iteration": k, "diagnosis": decision.rationale, "change": change.to_dict(),
                               "accepted": False, "error": str(exc).splitlines()[0]})
            rejected.add(change.label)
            continue
        trial = execute(trial_pipeline, [])
        accepted = _improves(trial.result, best.result, settings.min_improvement)
        iterations.append(_loop_entry(k, decision.rationale, change, accepted, trial))
        if search is not None:
            search.observe(change, _outcome(trial.result, best.result, settings.min_improvement, accepted))
        if accepted:
            best, current = trial, trial_pipeline
        else:
            rejected.add(change.label)
    j_values, kept = [], math.inf  # the kept design's J after each iteration
    for entry in iterations:
        if entry.get("accepted") and isinstance(entry.get("j_track"), float):
            kept = entry["j_track"]
        j_values.append(kept)
    j_star = iterations[0].get("j_star")
    etas, k90 = loop_rules.efficiency(j_values, j_star if isinstance(j_star, float) else None)
    final_yaml = _design_yaml(current)
    best.result["design_loop"] = {
        "iterations": iterations, "j0": iterations[0]["j_track"], "j_final": best.result["evaluation"]["j_track_mean"],
        "j_star": j_star, "eta": etas, "eta_final": etas[-1] if etas else None, "k90": k90,
        "final_design_yaml": final_yaml,
    }
    return best


def _improves(trial: dict[str, Any], best: dict[str, Any], fraction: float) -> bool:
    """A redesign is kept when it scores lower (:func:`_design_score`), the last entry by at least
    ``fraction``."""
    (*rank, score), (*best_rank, best_score) = _design_score(trial), _design_score(best)
    return rank < best_rank or (rank == best_rank and score < (1.0 - fraction) * best_score)


def _outcome(trial: dict[str, Any], best: dict[str, Any], fraction: float, accepted: bool) -> str:
    """How a redesign compares with the kept design, for the ρ search
    (:class:`~aurora_flow.design_loop.RhoSearch`): "kept"; "overshoot" (it ranks worse, i.e. fails
    more checks, but its J is lower by ``fraction``); "fragile" (it ranks worse otherwise);
    "worse" (it ranks the same with J higher by ``fraction``, while the kept design passes every
    check: one that fails some is after the checks first, so a J that rises on the way is
    "flat"); "flat" otherwise."""
    if accepted:
        return "kept"
    (*rank, j), (*best_rank, j_best) = _design_score(trial), _design_score(best)
    if rank > best_rank:
        return "overshoot" if rank[0] == best_rank[0] == 0 and j < (1.0 - fraction) * j_best else "fragile"
    if best_rank[0] == 0 and best_rank[2] > 0:
        return "flat"
    return "worse" if j_best < (1.0 - fraction) * j else "flat"


def _design_score(record: dict[str, Any]) -> tuple[int, int, int, float]:
    """(0, 0 if it performs else 1, failed checks, mean J_track) for a design that ran with every
    scenario stable: a loop that performs (the verdict's Criterion 2: it tracks better than doing
    nothing) first, then fewer failed named checks, then J; otherwise (1, 0, 0, its ROM error): a
    design that does not run yet improves when its ROM gets more accurate."""
    j = record["evaluation"]["j_track_mean"]
    stable = all(s.get("stable", False) for s in record["evaluation"]["scenarios"])
    if record["status"] == "ok" and stable and isinstance(j, float):
        verdict = record["verdict"]
        performs = bool(verdict.get("criteria", {}).get("performs", False))
        return 0, 0 if performs else 1, len(verdict["failed_checks"]) + len(verdict["accepted"]), j
    check = rom_accuracy_check(record)
    error = math.inf if check is None else check["value"]
    return 1, 0, 0, error if isinstance(error, float) else math.inf


def _loop_entry(k: int, diagnosis: str, change: Any, accepted: bool, outcome: RunOutcome) -> dict[str, Any]:
    statuses = {n.id: n.status for n in outcome.nodes.values()}
    evaluation = outcome.result["evaluation"]
    return {
        "iteration": k, "diagnosis": diagnosis, "change": None if change is None else change.to_dict(),
        "accepted": accepted,
        "executed": [i for i, st in statuses.items() if st == "executed"],
        "cached": [i for i, st in statuses.items() if st == "cached"],
        "failed": [i for i, st in statuses.items() if st in ("failed", "skipped")],
        "j_track": evaluation["j_track_mean"], "j_star": evaluation.get("j_star_mean"),
        "j_ratio": evaluation.get("j_ratio"),
        "failed_checks": [f"{c['stage']}:{c['name']}" for key in ("failed_checks", "accepted")
                          for c in outcome.result["verdict"][key]],
    }


def _design_yaml(pipeline: Pipeline) -> str:
    """The final design as a pipeline file: ``aurora run`` of it reproduces it."""
    import yaml

    body = pipeline.spec.model_dump(mode="json", exclude={"design_loop"}, exclude_unset=True)
    header = f"# Final design of the design loop of {pipeline.spec.name!r} (aurora run reproduces it).\n"
    return header + yaml.safe_dump(body, sort_keys=False, allow_unicode=True, width=100)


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
    evaluated = [n for n in nodes.values() if n.stage == "evaluation" and n.output is not None]
    scenarios = [dict(n.output.report) for n in evaluated if not is_reference(n.id)]
    record["evaluation"] = {"scenarios": scenarios, "j_track_mean": _mean_score([s["j_track"] for s in scenarios])}
    if spec.evaluation.reference_design != "none":
        record["evaluation"] |= reference_scores(scenarios, nodes)
        record["reference_design"] = {stage: dict(node.output.report) if node.output is not None else
                                      {"status": node.status, "error": node.error}
                                      for stage in ("rom", "control") if (node := nodes.get(REFERENCE + stage))}
    if spec.supervision.mode != "none":
        record["supervision"] = {"mode": spec.supervision.mode, "settings": spec.supervision.model_dump(mode="json"),
                                 "scenarios": {s["name"]: s.get("supervision") for s in scenarios}}
    if spec.code.tasks:
        record["code"] = code_record(nodes)
    record["verdict"] = verdict(record, spec)
    return _finite(record)


def _mean_score(scores: list[Any]) -> float | str | None:
    """Mean of the scores; "inf" when any is not finite, None when there are none."""
    finite = [s for s in scores if isinstance(s, float)]
    return sum(finite) / len(finite) if finite and len(finite) == len(scores) else ("inf" if scores else None)


def reference_scores(scenarios: list[dict[str, Any]], nodes: dict[str, NodeResult]) -> dict[str, Any]:
    """J* per scenario (``j_star``, the full-order design's J_track, "failed" when its node did
    not run) and ``j_ratio`` = J / J*; their means ``j_star_mean`` and ``j_ratio`` (mean J over
    mean J*, Criterion 3's ratio for the design)."""
    stars = []
    for sc in scenarios:
        node = nodes.get(f"{REFERENCE}evaluation[{sc['name']}]")
        star = node.output.report["j_track"] if node is not None and node.output is not None else "failed"
        sc["j_star"] = star
        sc["j_ratio"] = _ratio(sc["j_track"], star)
        stars.append(star)
    star_mean = None if "failed" in stars else _mean_score(stars)
    ratio = None if star_mean is None else _ratio(_mean_score([s["j_track"] for s in scenarios]), star_mean)
    return {"j_star_mean": star_mean, "j_ratio": ratio}


def _ratio(j: Any, j_star: Any) -> float | None:
    ok = isinstance(j, float) and isinstance(j_star, float) and j_star > 0
    return j / j_star if ok else None


def code_record(nodes: dict[str, NodeResult]) -> dict[str, Any]:
    """run.json ``code``: per Code node its status and every iteration (the paper's cost table), and totals."""
    tasks = []
    for n in nodes.values():
        if n.stage != "code":
            continue
        entry: dict[str, Any] = {"node": n.id, "node_status": n.status}  # executed | cached | failed | skipped
        if n.output is not None:
            entry |= {k: v for k, v in n.output.report.items() if k != "calls"}  # status: validated
        else:
            entry |= {"status": "failed", "error": n.error, "failed_checks": n.checks}
        tasks.append(entry)
    keys = ("calls", "cache_hits", "prompt_tokens", "completion_tokens", "total_tokens")
    totals = {k: sum(t.get("totals", {}).get(k, 0) for t in tasks) for k in keys}
    totals["iterations"] = sum(len(t.get("iterations", [])) for t in tasks)
    totals["seconds"] = round(sum(t.get("seconds", 0.0) for t in tasks), 4)
    return {"tasks": tasks, "totals": totals}


def design(description: str, *, model: Any = None, model_path: str | Path | None = None, **options: Any) -> Any:
    """The Central Agent (:func:`aurora_flow.design.design`; ``options`` are its keywords).
    ``model``: the user's own linear model as the system: a file path, a continuous-time
    ``control.StateSpace``, or matrices ``(A, B, C)`` / ``(A, B, C, D)``; an in-memory model is
    written to ``model_path`` (``.npz``), the file the designed pipeline reads. ``system=`` takes
    the same in-memory models (a string there names a registered system plugin)."""
    from aurora_flow.design import design as central_agent
    from aurora_flow.errors import UsageError

    if model is None and options.get("system") is not None and not isinstance(options["system"], str):
        model = options.pop("system")

    if model is not None and not isinstance(model, (str, Path)):
        if model_path is None:
            raise UsageError("an in-memory model needs model_path: the .npz file the designed pipeline will read")
        model = _write_model(model, Path(model_path))
    return central_agent(description, model=model, **options)


def _write_model(model: Any, path: Path) -> Path:
    """Save (A, B, C[, D]) of a continuous-time model as ``path`` (.npz)."""
    import numpy as np

    from aurora_flow.errors import UsageError

    if hasattr(model, "A") and hasattr(model, "dt"):  # python-control's StateSpace
        if model.dt not in (0, None):
            raise UsageError(f"the model is discrete-time (dt = {model.dt}); give the continuous-time system")
        matrices = {"A": model.A, "B": model.B, "C": model.C, "D": model.D}
    elif isinstance(model, (tuple, list)) and len(model) in (3, 4):
        matrices = dict(zip("ABCD", model))
    else:
        raise UsageError(f"model: expected a file path, a control.StateSpace or (A, B, C[, D]); got {type(model).__name__}")
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **{k: np.atleast_2d(np.asarray(v, dtype=float)) for k, v in matrices.items()})
    return path


def system_report(source: PipelineSource, registry: Registry | None = None) -> dict[str, Any]:
    """The system stage's report of a pipeline's system (N, m, p, origin, objective, declared
    parameters, …), built alone: nothing else of the pipeline runs and nothing is cached."""
    from aurora_flow.stages.system import describe

    registry = registry or default_registry()
    pipeline = validate(source, registry, download=True)
    plugin = registry.get("system", pipeline.spec.system.plugin)
    return describe(plugin.build(pipeline.params[("system",)], data_dir=pipeline.data_dir()))


def plugin_table(registry: Registry | None = None) -> list[dict[str, str]]:
    """Kind, name, version, distribution and module of every registered plugin."""
    registry = registry or default_registry()
    return [info.to_dict() | {"description": info.plugin.description} for info in registry.infos()]


def plugin_params(name: str, registry: Registry | None = None) -> list[dict[str, Any]]:
    """The params of every plugin registered as ``name`` (one per kind): per field its type,
    default (None when required) and description, and the Params' JSON Schema. Raises
    :class:`UnknownPluginError` (with a did-you-mean) when no kind has that name."""
    from aurora_flow.registry import UnknownPluginError

    registry = registry or default_registry()
    found = []
    for info in registry.infos():
        if info.name != name:
            continue
        fields = []
        for field, spec in info.plugin.Params.model_fields.items():
            annotation = spec.annotation
            type_name = getattr(annotation, "__name__", None) if isinstance(annotation, type) else None
            fields.append({"name": field, "type": type_name or str(annotation).replace("typing.", ""),
                           "required": spec.is_required(),
                           "default": None if spec.is_required() else spec.get_default(call_default_factory=True),
                           "description": spec.description or ""})
        found.append({"kind": info.kind, "name": name, "fields": fields,
                      "schema": info.plugin.Params.model_json_schema()})
    if not found:
        raise UnknownPluginError("", name, sorted({info.name for info in registry.infos()}))
    return found


def json_schema(registry: Registry | None = None) -> dict[str, Any]:
    """JSON Schema of a pipeline file (for editor completion), with every registered plugin's
    params: each plugin slot (``system``, ``data.excitation``, ``rom``, ``control``, ``llm``,
    ``executor``) says, per plugin name, which params that plugin takes (``if plugin is …
    then params is …``)."""
    from aurora_flow.pipeline import PLUGIN_SLOTS

    registry = registry or default_registry()
    schema = PipelineSpec.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "aurora-flow pipeline"
    defs = schema.setdefault("$defs", {})
    for slot, kind in PLUGIN_SLOTS:
        variants = []
        for name in registry.names(kind):
            params = registry.get(kind, name).Params.model_json_schema(ref_template=f"#/$defs/{kind}.{name}.{{model}}")
            for key, sub in params.pop("$defs", {}).items():
                defs[f"{kind}.{name}.{key}"] = sub
            defs[f"{kind}.{name}.params"] = params
            variants.append({"if": {"properties": {"plugin": {"const": name}}, "required": ["plugin"]},
                             "then": {"properties": {"params": {"$ref": f"#/$defs/{kind}.{name}.params"}}}})
        parent = schema
        for part in slot[:-1]:  # the slot's section definition (data → DataSpec)
            parent = defs[parent["properties"][part]["$ref"].rsplit("/", 1)[1]]
        prop = parent["properties"][slot[-1]]
        parent["properties"][slot[-1]] = {"allOf": [prop, *variants]}
    return schema


def cache_info(cache_dir: str | Path | None = None) -> dict[str, Any]:
    """What the result store holds: entries and bytes, its size limit, counts by node, and per
    pipeline its latest run's nodes still stored and their bytes."""
    with ResultCache(cache_dir or default_cache_dir(), max_size=None) as cache:
        info = cache.info()
    return {"directory": info.directory, "entries": info.entries, "size_bytes": info.size_bytes,
            "max_size_bytes": info.max_size_bytes, "nodes": info.nodes, "pipelines": info.pipelines}


def cache_clear(cache_dir: str | Path | None = None) -> int:
    with ResultCache(cache_dir or default_cache_dir(), max_size=None) as cache:
        return cache.clear()


# --------------------------------------------------------------------------- supervision (issue 6)


def attach_supervision_cache(graph: Any, directory: Path | None) -> None:
    """Tell supervised evaluation nodes where the pipeline cache is (runtime config, not
    fingerprinted): their responses re-run subgraphs with it."""
    from dataclasses import replace

    if directory is None:
        return
    for node_id in graph:
        node = graph.nodes[node_id]["node"]
        if node.stage == "evaluation" and "supervision" in node.config:
            graph.nodes[node_id]["node"] = replace(node, runtime={**node.runtime, "supervision_cache_dir": str(directory)})


#: The fault trials of ``aurora faults`` (the table in :mod:`aurora_flow.supervision.categories`).
FAULT_CATEGORIES = tuple(FAULT_TRIALS)


def faults(
    source: PipelineSource,
    *,
    categories: Iterable[str] = FAULT_CATEGORIES,
    seeds: int = 5,
    magnitudes: int = 2,
    thresholds: dict[str, Any] | None = None,
    options: dict[str, Any] | None = None,
    cache_dir: str | Path | None = None,
    no_cache: bool = False,
    executor: str | None = None,
    progress: ProgressHook | None = None,
    registry: Registry | None = None,
    out: str | Path | None = None,
) -> dict[str, Any]:
    """The routing experiment: every (category, seed, magnitude) trial is an evaluation node with
    a ``fault`` config, supervised in ``aurora`` mode, run in parallel by the executor.

    ``thresholds`` override the pipeline's SupervisorThresholds (threshold sweep); ``options``
    are extra fault keys (``post_windows``, ``ramp_every``, ``settle_time_constants``, ``ramp_per_window``,
    ``parameter``, ``respond``…).
    Returns ``{pipeline, trials[], accuracy{C1, C2, C3, overall[, mixed]}, recovery, dwell}``.
    ``out``: a directory for ``faults.json`` and, per category, ``supervision-<category>.png``
    (the monitored metrics of its first trial, triggers and deployments marked).
    """
    cats = list(categories)
    name, sup, nodes, seconds = _fault_trials(source, cats, seeds, magnitudes, thresholds, options, cache_dir,
                                              no_cache, executor, progress, registry)
    summary = _finite(fault_summary(name, nodes, seconds, sup.threshold_overrides()))
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "faults.json").write_text(json.dumps(summary, indent=2, allow_nan=False, default=_json_default) + "\n")
        from aurora_flow.plots import plot_supervision

        for cat in cats:
            first = next((n for n in nodes.values() if n.id.startswith(f"fault[{cat}:") and n.output is not None), None)
            if first is not None:
                f = first.output.report["fault"]
                plot_supervision([first.output.artifact], out / f"supervision-{cat}.png",
                                 title=f"{name}: {cat} injected at t = {f['onset']:.4g} s, diagnosed {f['predicted']}")
    return summary


def _fault_trials(source: PipelineSource, cats: list[str], seeds: int, magnitudes: int,
                  thresholds: dict[str, Any] | None, options: dict[str, Any] | None, cache_dir: str | Path | None,
                  no_cache: bool, executor: str | None, progress: ProgressHook | None,
                  registry: Registry | None) -> tuple[str, Any, dict[str, NodeResult], float]:
    """Build and run the trial graph; (pipeline name, supervision spec, nodes, seconds)."""
    from aurora_flow.graph import Node, add_node

    registry = registry or default_registry()
    pipeline = validate(source, registry, download=True)
    sup = pipeline.spec.supervision.model_copy(update={"mode": "aurora",
                                                       "thresholds": {**pipeline.spec.supervision.thresholds,
                                                                      **(thresholds or {})}})
    evaluation = pipeline.spec.evaluation.model_copy(update={"reference_design": "none"})  # trials only
    spec = pipeline.spec.model_copy(update={"supervision": sup, "evaluation": evaluation})
    pipeline = from_spec(spec, registry, name=pipeline.filename)
    assembly = assemble(pipeline, registry)
    graph = assembly.graph
    template = next(n for n in graph if graph.nodes[n]["node"].stage == "evaluation")
    base_cfg = dict(graph.nodes[template]["node"].config)
    inputs = {graph.edges[u, template]["input"]: u for u in graph.predecessors(template)}
    for node_id in [n for n in graph if graph.nodes[n]["node"].stage == "evaluation"]:
        graph.remove_node(node_id)
    for cat in cats:
        if cat not in FAULT_CATEGORIES:
            raise KeyError(f"unknown fault category {cat!r} (expected one of {', '.join(FAULT_CATEGORIES)})")
        for seed in range(seeds):
            for mag in range(1, magnitudes + 1):
                nid = f"fault[{cat}:seed{seed}:mag{mag}]"
                fault = {"category": cat, "seed": seed, "magnitude": mag, **(options or {})}
                cfg = base_cfg | {"scenario": {"name": nid, "perturbation": {}, "reference": None, "seed": seed,
                                               "disturbance": None}, "fault": fault}
                add_node(graph, Node(nid, "evaluation", registry.stage_module("supervised_evaluation"), "", "", "", cfg),
                         inputs)
    directory = _cache_directory(pipeline, cache_dir, no_cache)
    attach_supervision_cache(graph, directory)
    executor_name = executor or pipeline.spec.executor.plugin
    executor_plugin = registry.get("executor", executor_name)
    executor_params = (pipeline.params[("executor",)] if executor_name == pipeline.spec.executor.plugin
                       else executor_plugin.Params())
    cache = _cache(pipeline, cache_dir, no_cache)
    start = time.perf_counter()
    try:
        nodes = run_graph(graph, cache=cache, pipeline_name=f"{pipeline.spec.name}/faults", executor=executor_plugin,
                          executor_params=executor_params, progress=progress)
    finally:
        if cache is not None:
            cache.close()
    return pipeline.spec.name, sup, nodes, time.perf_counter() - start


def fault_summary(name: str, nodes: dict[str, NodeResult], seconds: float, thresholds: dict[str, Any]) -> dict[str, Any]:
    """Trials, accuracy per category and overall (fractions) over all trials and over the valid
    ones (their injection met the protocol, :mod:`aurora_flow.supervision.protocol`), the
    escalations, recovery and dwell statistics."""
    trials, failed = [], []
    for n in nodes.values():
        if not n.id.startswith("fault["):
            continue
        if n.output is None:
            failed.append({"id": n.id, "error": (n.error or "").splitlines()[0] if n.error else n.status})
            continue
        rep = n.output.report
        f = rep["fault"]
        deployed = [s for e in rep["supervision"]["events"] for s in e["switch"] if s.get("kind") == "deployed"]
        trials.append({"id": n.id, "category": f["category"], "seed": f["seed"], "magnitude": f["magnitude"],
                       "truth": f["truth"], "predicted": f["predicted"], "correct": f["truth"] == f["predicted"],
                       "valid": f.get("valid"), "invalid_reason": f.get("invalid_reason"),
                       "degraded": f.get("degraded"), "peak_e_bar_over_tau": f.get("peak_e_bar_over_tau"),
                       "detected_after_windows": f["detected_after_windows"], "sequence": f["decisive_sequence"],
                       "recovered": f["recovered"], "recovery_windows": f["recovery_windows"],
                       "j_track": rep["j_track"], "status": n.status,
                       "deployed": [s.get("label") for s in deployed],
                       "dwell": [s["dwell"] for s in deployed if s.get("dwell")],
                       "withheld": sum(s.get("kind") == "withheld" for e in rep["supervision"]["events"]
                                       for s in e["switch"]),
                       "window_steps": rep["supervision"].get("window_steps"),
                       # the graph work of each response (redesign through the DAG), seconds
                       "response_seconds": [e["nodes"]["seconds"] for e in rep["supervision"]["events"]
                                            if (e.get("nodes") or {}).get("seconds") is not None],
                       "ramp": None if not f.get("ramp") else {k: f["ramp"].get(k) for k in
                                                               ("parameter", "end_scale", "degrades", "in_span",
                                                                "theta_deg")},
                       "c3_injection": f.get("c3_injection"),
                       "reference_shift": None if not f.get("reference_shift") else {
                           k: f["reference_shift"].get(k) for k in ("omega", "omega0", "target", "degrades")}})
    accuracy = _accuracy(trials)
    # the same over the trials whose injection pushed ē_w above τ at least once: a trial that never
    # degraded the loop has nothing to route (Definition 1 starts at ē_w > τ), whatever was injected
    degraded = [t for t in trials if t["degraded"]]
    valid = [t for t in trials if t["valid"]]
    routed = [t for t in trials if t["correct"]]
    rec = [t for t in routed if t["recovered"]]
    dwell = [d for t in trials for d in t["dwell"]]
    mixed = [t for t in trials if len(FAULT_TRIALS[t["category"]]) > 1]
    return {
        "pipeline": name,
        "seconds": round(seconds, 3),
        "nodes": node_tally(nodes.values()),
        "thresholds": thresholds,
        "tau": thresholds.get("tau") or "calibrated",  # which τ the table used (a specification or calibrated)
        "trials": trials,
        "failed": failed,
        "accuracy": accuracy,
        "degraded": {"trials": {c: sum(t["category"] == c for t in degraded) for c in FAULT_CATEGORIES},
                     "accuracy": _accuracy(degraded)},
        # the headline: trials whose injection met its category's protocol premise
        "valid": {"trials": {c: sum(t["category"] == c for t in valid) for c in FAULT_CATEGORIES},
                  "accuracy": _accuracy(valid),
                  "invalid": [{"id": t["id"], "reason": t["invalid_reason"]} for t in trials if not t["valid"]]},
        "escalations": {c: sum(t["category"] == c and t["predicted"] == "escalate" for t in trials)
                        for c in FAULT_CATEGORIES},
        # C2 trials whose drift met the protocol (degraded the loop with θ_prin ≤ θ_thr on the probe)
        "c2_in_span": _in_span([t for t in trials if t["category"] == "C2"]),
        "recovery": {"routed": len(routed), "recovered": len(rec),
                     "median_windows": float(sorted(t["recovery_windows"] for t in rec)[len(rec) // 2]) if rec else None},
        "mixed": {"trials": len(mixed), "primary_C1": sum(t["predicted"] == "C1" for t in mixed),
                  "then_C2": sum(t["predicted"] == "C1" and "C2" in t["sequence"][1:] for t in mixed)} if mixed else None,
        "dwell": {"switches": len(dwell),
                  "lambda_bar": _median([d["lambda_bar"] for d in dwell]), "mu": _median([d["mu"] for d in dwell]),
                  "tau_d": _median([d["tau_d"] for d in dwell]), "steps": _median([d["steps"] for d in dwell]),
                  "window_steps": _median([t["window_steps"] for t in trials if t["window_steps"]]),
                  # the same switches under the Lyapunov matrices of AᵀPA − P = −I (λ̄ = max ρ)
                  "baseline": {k: _median([d.get(f"baseline_{k}") for d in dwell])
                               for k in ("lambda_bar", "mu", "tau_d", "steps")},
                  "certificates": {c: sum(d.get("certificate") == c for d in dwell)
                                   for c in sorted({d.get("certificate", "lyapunov") for d in dwell})},
                  "withheld": sum(t["withheld"] for t in trials)},
    }


def _in_span(c2: list[dict[str, Any]]) -> dict[str, Any] | None:
    """How many C2 trials met the protocol's "trajectory stays in span(Φ)" and their accuracy."""
    if not c2:
        return None
    ok = [t for t in c2 if t["ramp"] and t["ramp"].get("degrades") and t["ramp"].get("in_span")]
    return {"trials": len(c2), "in_span": len(ok),
            "accuracy": sum(t["correct"] for t in ok) / len(ok) if ok else None}


def _accuracy(trials: list[dict[str, Any]]) -> dict[str, Any]:
    """Fraction correct per trial category present, and ``overall`` over the single-category
    trials (C1–C3; a composite trial such as mixed is excluded)."""
    accuracy: dict[str, Any] = {}
    for cat in FAULT_CATEGORIES:
        sel = [t for t in trials if t["category"] == cat]
        if sel:
            accuracy[cat] = sum(t["correct"] for t in sel) / len(sel)
    single = [t for t in trials if len(FAULT_TRIALS[t["category"]]) == 1]
    accuracy["overall"] = sum(t["correct"] for t in single) / len(single) if single else None
    return accuracy


def _median(values: list[float]) -> float | None:
    vals = sorted(v for v in values if isinstance(v, (int, float)) and math.isfinite(v))
    return float(vals[len(vals) // 2]) if vals else None


def threshold_sweep(source: PipelineSource, *, rho_hi: Iterable[float] = (0.10, 0.15, 0.20),
                    theta_thr_deg: Iterable[float] = (10.0, 15.0, 20.0), categories: Iterable[str] = single_trials("rom_inadequate"),
                    seeds: int = 5, magnitudes: int = 2, options: dict[str, Any] | None = None,
                    cache_dir: str | Path | None = None, no_cache: bool = False, executor: str | None = None,
                    progress: ProgressHook | None = None, registry: Registry | None = None) -> list[dict[str, Any]]:
    """Routing accuracy when one threshold moves (the other at its default), paper Sec. 5.

    Exact and cheap: the trials run once diagnosing only (``respond: false``, so no response
    changes the loop), and the Definition-1 classifier is replayed on the recorded windows for
    every threshold value — the metrics do not depend on the thresholds until a response acts.
    """
    from aurora_flow.supervision.classifier import DegradationClassifier, SupervisorThresholds
    from aurora_flow.supervision.monitor import windows_per_length

    cats = list(categories)
    _, sup, nodes, _ = _fault_trials(source, cats, seeds, magnitudes, None, {**(options or {}), "respond": False},
                                     cache_dir, no_cache, executor, progress, registry)
    trials = [(n.output.report["fault"], _window_metrics(n.output.artifact.series)) for n in nodes.values()
              if n.id.startswith("fault[") and n.output is not None]
    rows = []
    for key, values in (("rho_hi", rho_hi), ("theta_thr_deg", theta_thr_deg)):
        for v in values:
            thr = SupervisorThresholds.model_validate({**sup.thresholds, key: v})
            hits: dict[str, list[bool]] = {}
            for fault, metrics in trials:
                clf = DegradationClassifier(thr, windows_per_length=windows_per_length(sup.window, sup.overlap))
                first = next((d for d in (clf.update(m, margins_ok=fault.get("margins_ok")) for m in metrics)
                              if d.step >= fault["onset_step"] and d.decisive), None)
                hits.setdefault(fault["category"], []).append((first.category if first else "none") == truth(fault["category"]))
            acc = {c: sum(h) / len(h) for c, h in hits.items()}
            single = [x for c, h in hits.items() if len(FAULT_TRIALS[c]) == 1 for x in h]
            acc["overall"] = sum(single) / len(single) if single else None
            rows.append({"parameter": key, "value": v, "accuracy": acc})
    return rows


def _window_metrics(series: dict[str, Any]) -> list[Any]:
    """WindowMetrics back from a scenario's JSON-ready window series (None → NaN / no snapshots)."""
    from aurora_flow.supervision.monitor import WindowMetrics

    def num(v: Any) -> float:
        return math.nan if v is None else float(v)

    return [WindowMetrics(index=i, step=int(series["step"][i]), order=int(series["order"][i]),
                          e_bar=num(series["e_bar"][i]), rho_bar=num(series["rho_bar"][i]), s_bar=num(series["s_bar"][i]),
                          rho_hat=num(series["rho_hat"][i]), rank=series["rank"][i],
                          theta_max=None if series["theta_deg"][i] is None else math.radians(series["theta_deg"][i]))
            for i in range(len(series["step"]))]


SUPERVISION_MODES = ("none", "gain_scheduled", "rls", "aurora")
#: compare columns that are a supervision setting rather than a mode: ``retrain`` is AURORA
#: without diagnostic routing (the paper's Ablation B)
ABLATION_MODES: dict[str, dict[str, str]] = {"retrain": {"mode": "aurora", "routing": "retrain"}}


def compare(
    source: PipelineSource,
    *,
    modes: Iterable[str] = SUPERVISION_MODES,
    cache_dir: str | Path | None = None,
    no_cache: bool = False,
    executor: str | None = None,
    progress: ProgressHook | None = None,
    registry: Registry | None = None,
) -> dict[str, Any]:
    """The baselines side by side (issue 5/6): the pipeline's scenarios run once per
    ``supervision.mode`` — ``none`` is the static expert design, ``gain_scheduled`` GS,
    ``rls`` RLS-A, ``aurora`` the diagnostic supervisor — or ``retrain`` (:data:`ABLATION_MODES`),
    everything upstream of the evaluation shared through the cache.

    Returns ``{pipeline, modes, tau, scenarios: [{name, perturbation, <mode>: {j_track, stable}}],
    mean: {<mode>: {all, nominal, perturbed, unstable, stable_mean}}, failed: [...], warnings:
    [{mode, scenario, warning}], system: <the system node's report>, runs: {<mode>: {verdict,
    nodes: {executed, cached, …}, design_seconds, code_iterations}}}`` (a mean is None when a scenario in it is unstable; ``unstable``
    counts those, ``stable_mean`` averages the others),
    with a column ``j_star`` (the full-order design's J*) beside the modes under
    ``evaluation.reference_design: full_order``;
    a mode whose run fails is reported in ``failed`` with its first error line, the others still
    run; ``warnings`` carries the scenarios' supervision warnings (an AURORA run whose horizon
    ended before τ was calibrated could not act, so it equals the static design by construction).
    """
    registry = registry or default_registry()
    pipeline = validate(source, registry, download=True)
    modes = list(modes)
    for mode in modes:
        if mode not in SUPERVISION_MODES and mode not in ABLATION_MODES:
            raise KeyError(f"unknown supervision mode {mode!r} (expected one of "
                           f"{', '.join((*SUPERVISION_MODES, *ABLATION_MODES))})")
    rows: dict[str, dict[str, Any]] = {}
    runs: dict[str, dict[str, Any]] = {}
    system: dict[str, Any] | None = None
    failed: list[dict[str, str]] = []
    warnings: list[dict[str, str]] = []
    start = time.perf_counter()
    for mode in modes:
        setting = ABLATION_MODES.get(mode, {"mode": mode})
        spec = pipeline.spec.model_copy(update={"supervision": pipeline.spec.supervision.model_copy(update=setting)})
        outcome = run(spec, cache_dir=cache_dir, no_cache=no_cache, executor=executor, progress=progress,
                      registry=registry)
        errors = [n.error.splitlines()[0] for n in outcome.nodes.values() if n.error]
        if errors:
            failed.append({"mode": mode, "error": errors[0]})
        system = system or outcome.result.get("system")
        runs[mode] = {"verdict": (outcome.result.get("verdict") or {}).get("passed"),
                      "nodes": node_tally(outcome.nodes.values()), "design_seconds": design_seconds(outcome.nodes),
                      "code_iterations": (outcome.result.get("code") or {}).get("totals", {}).get("iterations", 0)}
        for sc in outcome.result["evaluation"]["scenarios"]:
            row = rows.setdefault(sc["name"], {"name": sc["name"], "perturbation": sc["perturbation"],
                                               "j_track_kind": sc.get("j_track_kind", "paper")})
            row[mode] = {"j_track": sc["j_track"], "stable": sc["stable"]}
            if sc.get("change"):  # a mid-run change: J_track from its arrival on, and whether it crossed τ
                row[mode] |= {k: sc["change"][k] for k in ("j_track_after", "peak_e_bar_over_tau") if k in sc["change"]}
            if "j_star" in sc:  # the same reference design in every mode (shared through the cache)
                row["j_star"] = {"j_track": sc["j_star"], "stable": isinstance(sc["j_star"], float)}
            if (sc.get("supervision") or {}).get("warning"):  # e.g. a horizon too short to calibrate τ
                warnings.append({"mode": mode, "scenario": sc["name"], "warning": sc["supervision"]["warning"]})
    columns = [*modes, "j_star"] if pipeline.spec.evaluation.reference_design != "none" else modes
    mean = {mode: mode_means(list(rows.values()), mode) for mode in columns}
    return _finite({"pipeline": pipeline.spec.name, "modes": modes, "seconds": round(time.perf_counter() - start, 3),
                    "tau": pipeline.spec.supervision.threshold_overrides().get("tau") or "calibrated",
                    "scenarios": list(rows.values()), "mean": mean, "failed": failed, "warnings": warnings,
                    "system": system, "runs": runs})


def node_tally(nodes: Iterable[NodeResult]) -> dict[str, int]:
    """How many of a run's nodes were executed, served from the cache, failed or skipped."""
    tally = dict.fromkeys(("executed", "cached", "failed", "skipped"), 0)
    for node in nodes:
        tally[node.status] = tally.get(node.status, 0) + 1
    return tally


def design_seconds(nodes: Mapping[str, NodeResult]) -> float | None:
    """Phase 1's cost: the data, ROM and control nodes' execution seconds (for a node served from
    the cache, the seconds it took when it was computed); None when one of them has no time."""
    times = [n.seconds if n.status == "executed" else n.computed_seconds
             for stage in ("data", "rom", "control") if (n := nodes.get(stage)) is not None]
    return None if not times or any(t is None for t in times) else round(sum(times), 3)


def mode_means(rows: list[dict[str, Any]], mode: str) -> dict[str, Any]:
    """One mode's means of J_track over :func:`compare`'s rows: all, nominal and perturbed
    scenarios (None when one of them is unstable: the paper marks the method ✗), how many are
    unstable, and the mean over the stable ones (how far the method got)."""
    def avg(sel: list[dict[str, Any]]) -> float | None:
        vals = [r[mode]["j_track"] for r in sel if mode in r]
        return sum(vals) / len(vals) if vals and all(isinstance(v, float) for v in vals) else None
    scored = [r[mode] for r in rows if mode in r]
    stable = [e["j_track"] for e in scored if e["stable"] and isinstance(e["j_track"], float)]
    return {"all": avg(rows), "nominal": avg([r for r in rows if not r["perturbation"]]),
            "perturbed": avg([r for r in rows if r["perturbation"]]), "unstable": sum(not e["stable"] for e in scored),
            "stable_mean": sum(stable) / len(stable) if stable else None}


ROBUSTNESS_JSON, ROBUSTNESS_PNG = "robustness.json", "robustness.png"


def sweep_pipeline(
    source: PipelineSource,
    *,
    sizes: Iterable[float] | None = None,
    parameters: Iterable[str] | None = None,
    cache_dir: str | Path | None = None,
    no_cache: bool = False,
    executor: str | None = None,
    progress: ProgressHook | None = None,
    registry: Registry | None = None,
) -> tuple[PipelineSpec, dict[str, Any]]:
    """The robustness curve's pipeline (:mod:`aurora_flow.robustness`): the probe run that says
    when τ is set, then one mid-run change scenario per parameter and size, arriving one window
    later; ``parameters`` restricts the sweep to some of the declared ones (default: all).
    Returns (the sweep's spec, ``{spec, supervision, change_at}`` of the probe)."""
    from aurora_flow import robustness
    from aurora_flow.spec import ScenarioSpec

    registry = registry or default_registry()
    pipeline = validate(source, registry, download=True)
    spec = pipeline.spec.model_copy(update={"design_loop": None})
    nominal = next((sc for sc in spec.evaluation.scenarios if not sc.perturbation), None)
    if nominal is None:
        raise SpecError([SpecIssue(pipeline.source.filename, 0, 0, "evaluation.scenarios",
                                   "the robustness curve starts from a nominal scenario (one without perturbation)")])
    probe_spec = spec.model_copy(update={
        "supervision": spec.supervision.model_copy(update={"mode": "aurora"}),
        "evaluation": spec.evaluation.model_copy(update={"scenarios": [nominal], "reference_design": "none"})})

    def nominal_run(spec_: PipelineSpec) -> tuple[RunOutcome, dict[str, Any]]:
        outcome = run(spec_, cache_dir=cache_dir, no_cache=no_cache, executor=executor, progress=progress,
                      registry=registry)
        if not outcome.ok:
            errors = [n.error.splitlines()[0] for n in outcome.nodes.values() if n.error]
            raise RuntimeError(f"the nominal AURORA run failed: {errors[0] if errors else outcome.result['status']}")
        return outcome, outcome.result["evaluation"]["scenarios"][0]

    probe, record = nominal_run(probe_spec)
    horizon = float(record["duration"])  # the pipeline's own: the sweep runs this long after the change
    needed = record["supervision"].get("calibration_duration")
    if needed is not None:  # the pipeline's horizon ends before τ is set: probe the shortest one that sets it
        longer = probe_spec.evaluation.model_copy(update={"duration": math.ceil(needed * 1.001)})
        probe, record = nominal_run(probe_spec.model_copy(update={"evaluation": longer}))
    sup = record["supervision"]
    if sup.get("tau_set_at") is None:
        raise RuntimeError(f"the nominal AURORA run of {spec.name!r} never set τ, so no change could be watched: "
                           f"{sup.get('warning', 'lengthen evaluation.duration')}")
    at = float(sup["tau_set_at"]) + float(sup["window_seconds"])
    declared = [p["name"] for p in probe.result["system"].get("parameters") or []]
    if not declared:
        raise RuntimeError(f"system {probe.result['system']['name']!r} declares no physical parameter to change")
    parameters = declared if parameters is None else list(parameters)
    unknown = [p for p in parameters if p not in declared]
    if unknown or not parameters:
        raise ValueError(f"system {probe.result['system']['name']!r}: cannot sweep {unknown or 'no parameter'} "
                         f"(declared: {', '.join(declared)})")
    reference = None if nominal.reference is None else nominal.reference.model_dump()
    scenarios = robustness.sweep_scenarios(parameters, sizes or robustness.DEFAULT_SIZES, at, reference)
    sweep_spec = spec.model_copy(update={
        "name": f"{spec.name}-robustness",
        "supervision": spec.supervision.model_copy(update={"monitor_start": float(sup["monitor_start"])}),
        "evaluation": spec.evaluation.model_copy(update={
            "duration": at + horizon, "reference_design": "none",
            "scenarios": [ScenarioSpec.model_validate(sc) for sc in scenarios]})})
    return sweep_spec, {"spec": spec, "supervision": sup, "change_at": at}


def robustness_curve(
    source: PipelineSource,
    *,
    sizes: Iterable[float] | None = None,
    parameters: Iterable[str] | None = None,
    modes: Iterable[str] = SUPERVISION_MODES,
    out: str | Path | None = None,
    cache_dir: str | Path | None = None,
    no_cache: bool = False,
    executor: str | None = None,
    progress: ProgressHook | None = None,
    registry: Registry | None = None,
) -> dict[str, Any]:
    """The robustness curve (:mod:`aurora_flow.robustness`): J_track after a mid-run change of
    each declared parameter (or of ``parameters``) by each size (default 1.2, 1.5, 2, 3, 5 and
    their inverses) and a 40 % actuator-gain loss, per supervision mode, in one :func:`compare` run.

    The pipeline's design is evaluated as written (a ``design_loop`` section is not iterated
    here, nor is a full-order reference design computed). Returns ``{pipeline, change_at,
    duration, monitor_start, tau, tau_source, rows[], crossing{parameter: {up, down}}, goals,
    failed, warnings, seconds}``; ``out``: ``robustness.json`` and ``robustness.png``.
    """
    from aurora_flow import robustness

    registry = registry or default_registry()
    modes = list(modes)
    start = time.perf_counter()
    sweep_spec, probe = sweep_pipeline(source, sizes=sizes, parameters=parameters, cache_dir=cache_dir, no_cache=no_cache,
                                       executor=executor, progress=progress, registry=registry)
    spec, sup, at = probe["spec"], probe["supervision"], probe["change_at"]
    compared = compare(sweep_spec, modes=modes, cache_dir=cache_dir, no_cache=no_cache, executor=executor,
                       progress=progress, registry=registry)
    rows = robustness.table(compared, modes)
    result = _finite({
        "pipeline": spec.name, "modes": modes, "change_at": at, "duration": sweep_spec.evaluation.duration,
        "monitor_start": sup["monitor_start"], "tau": sup["tau"], "tau_source": sup.get("tau_source"),
        "rows": rows, "crossing": robustness.crossing_points(rows), "goals": robustness.goals(rows),
        "failed": compared["failed"], "warnings": compared["warnings"],
        "seconds": round(time.perf_counter() - start, 3)})
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / ROBUSTNESS_JSON).write_text(json.dumps(result, indent=2, allow_nan=False, default=_json_default) + "\n")
        from aurora_flow.plots import plot_robustness

        plot_robustness(rows, modes, out / ROBUSTNESS_PNG, result["crossing"],
                        title=f"{spec.name}: J_track after a mid-run change at {at:.4g} s")
    return result


EFFICIENCY_JSON, EFFICIENCY_PNG = "efficiency.json", "efficiency.png"


def _switched_full_order(spec: PipelineSpec, evaluation: Any, parameter: str, scale: float,
                         scenarios: list[Any]) -> PipelineSpec:
    """J*'s pipeline for a change of ``parameter`` to ``scale``: the full-order design at θ₀,
    switched to the one at scale·θ₀ by gain scheduling on the measured parameter with the full
    model as its ROM. GS selects at window boundaries; stride 1 puts one every W·(1 − overlap)
    control steps, and the full-order loop's checks skip the robustness sweep as J*'s do."""
    verification = spec.control.verification.model_copy(update={"full_order": False, "robustness": False,
                                                                 "rom_loop": False})
    return spec.model_copy(update={
        "rom": spec.rom.model_copy(update={"plugin": "full_order", "params": {}}),
        "control": spec.control.model_copy(update={"verification": verification}),
        "supervision": spec.supervision.model_copy(update={
            "mode": "gain_scheduled", "gs_parameter": parameter, "gs_scales": [1.0, scale], "dwell": "none",
            "stride": 1}),
        "evaluation": evaluation.model_copy(update={"scenarios": scenarios})})


def _scheduled_at(record: Mapping[str, Any] | None) -> float | None:
    """When a gain-scheduled run deployed its first scheduled design (seconds; None: never)."""
    sup = (record or {}).get("supervision") or {}
    steps = [e["step"] for e in sup.get("events", []) if e.get("response") == "gain_schedule"
             and any(s.get("kind") == "deployed" for s in e.get("switch", []))]
    return steps[0] * sup["window_seconds"] / sup["window_steps"] if steps else None


def adaptation_efficiency(
    source: PipelineSource,
    *,
    cycles: int | None = None,
    sweep_sizes: Iterable[float] | None = None,
    sweep_parameters: Iterable[str] | None = None,
    out: str | Path | None = None,
    cache_dir: str | Path | None = None,
    no_cache: bool = False,
    executor: str | None = None,
    progress: ProgressHook | None = None,
    registry: Registry | None = None,
) -> dict[str, Any]:
    """Online adaptation efficiency (:mod:`aurora_flow.online_efficiency`): for each scenario
    of the pipeline with a mid-run change, J⁽⁰⁾ (static), J⁽ᵏ⁾ (AURORA with at most k responses,
    k = 1 … ``cycles``, default 10), J* (the full-order design switched to the changed plant's
    when the change arrives), η(k) and k90; beside them the changed plant from the start under
    the full-order design (``j_star_settled``) and under the pipeline's own procedure
    (``j_redesigned``).

    Returns ``{pipeline, cycles, scenarios: [{name, perturbation, parameter, scale, j0, j, eta,
    eta_final, k90, j_star, j_star_switched_at, j_star_settled, j_redesigned, responses, budget_runs,
    peak_e_bar_over_tau}], summary, failed, seconds}``; ``out``: ``efficiency.json`` and
    ``efficiency.png``. With ``sweep_sizes`` the scenarios are the robustness curve's
    (:func:`sweep_pipeline`, over ``sweep_parameters`` or every declared one) instead of the
    pipeline's.
    """
    from aurora_flow import online_efficiency as eff
    from aurora_flow.spec import Perturbation
    from aurora_flow.stages.changes import is_mid_run

    registry = registry or default_registry()
    cycles = eff.DEFAULT_CYCLES if cycles is None else int(cycles)
    if cycles < 1:
        raise ValueError(f"cycles must be ≥ 1, got {cycles}")
    if sweep_sizes is not None:
        source, _ = sweep_pipeline(source, sizes=sweep_sizes, parameters=sweep_parameters, cache_dir=cache_dir,
                                   no_cache=no_cache, executor=executor, progress=progress, registry=registry)
    pipeline = validate(source, registry, download=True)
    spec = pipeline.spec.model_copy(update={"design_loop": None})
    where = pipeline.source.filename

    def spec_error(field: str, message: str) -> SpecError:
        return SpecError([SpecIssue(where, 0, 0, field, message)])

    if spec.system.perturbation is not None:
        raise spec_error("system.perturbation", "adaptation efficiency changes the plant mid-run from the nominal "
                                                "system; remove system.perturbation")
    changes = [sc for sc in spec.evaluation.scenarios if is_mid_run(sc.perturbation)]
    if not changes:
        raise spec_error("evaluation.scenarios", "adaptation efficiency needs a scenario with a mid-run change "
                                                 "(perturbation: {<parameter>: <scale>, at: <seconds>})")
    try:
        changed = {sc.name: eff.changed_parameter(sc.name, sc.perturbation) for sc in changes}
    except ValueError as exc:
        raise spec_error("evaluation.scenarios", str(exc)) from None
    start = time.perf_counter()
    failed: list[dict[str, str]] = []
    evaluation = spec.evaluation.model_copy(update={"reference_design": "none"})

    def execute(run_spec: PipelineSpec, label: str) -> RunOutcome:
        outcome = run(run_spec, cache_dir=cache_dir, no_cache=no_cache, executor=executor, progress=progress,
                      registry=registry)
        errors = [n.error.splitlines()[0] for n in outcome.nodes.values() if n.error]
        if errors:
            failed.append({"run": label, "error": errors[0]})
        return outcome

    def supervised(mode: str, scenarios: list[Any], budget: int | None = None) -> dict[str, dict[str, Any]]:
        sup = spec.supervision.model_copy(update={"mode": mode, "max_responses": budget})
        run_spec = spec.model_copy(update={"supervision": sup,
                                           "evaluation": evaluation.model_copy(update={"scenarios": scenarios})})
        outcome = execute(run_spec, mode if budget is None else f"{mode} (max_responses {budget})")
        return {sc["name"]: sc for sc in outcome.result["evaluation"]["scenarios"]}

    def after(record: dict[str, Any] | None) -> float:
        value = ((record or {}).get("change") or {}).get("j_track_after")
        return value if isinstance(value, float) else math.inf if value == "inf" else math.nan

    static, aurora = supervised("none", changes), supervised("aurora", changes)
    responses = {name: int(((aurora.get(name) or {}).get("supervision") or {}).get("responses", 0)) for name in changed}
    budgeted: dict[str, dict[int, float]] = {name: {} for name in changed}
    for k in range(1, cycles + 1):
        need = [sc for sc in changes if k in eff.budgets(responses[sc.name], cycles)]
        if need:
            for name, record in supervised("aurora", need, budget=k).items():
                budgeted[name][k] = after(record)
    stars: dict[str, tuple[float, float, float, float | None]] = {}
    for parameter, scale in dict.fromkeys(changed.values()):
        group = [sc for sc in changes if changed[sc.name] == (parameter, scale)]
        label = f"{parameter} x{scale:g}"
        switched = execute(_switched_full_order(spec, evaluation, parameter, scale, group),
                           f"J* (switched) at {label}").result["evaluation"]["scenarios"]
        # the changed plant from the start: the full-order design and the pipeline's own procedure there
        settled = spec.model_copy(update={
            "system": spec.system.model_copy(update={"perturbation": Perturbation(parameter=parameter, scale=scale)}),
            "supervision": spec.supervision.model_copy(update={"mode": "none"}),
            "evaluation": evaluation.model_copy(update={"scenarios": group, "reference_design": "full_order"})})
        nodes = execute(settled, f"J* (settled) at {label}").nodes
        for sc in group:
            ref, own = (nodes.get(f"{prefix}evaluation[{sc.name}]") for prefix in (REFERENCE, ""))
            settled_j, redesigned = (after(n.output.report if n is not None and n.output is not None else None)
                                     for n in (ref, own))
            record = next((r for r in switched if r["name"] == sc.name), None)
            stars[sc.name] = (after(record), settled_j, redesigned, _scheduled_at(record))
    rows = []
    for sc in changes:
        name = sc.name
        j = eff.j_series(after(static.get(name)), after(aurora.get(name)), responses[name], budgeted[name], cycles)
        j_star, j_star_settled, j_redesigned, switched_at = stars.get(name, (math.nan, math.nan, math.nan, None))
        etas, k90 = eff.capture(j, j_star if math.isfinite(j_star) else None)
        rows.append({"name": name, "perturbation": dict(sc.perturbation), "parameter": changed[name][0],
                     "scale": changed[name][1], "j0": j[0], "j": j, "eta": etas,
                     "eta_final": None if etas is None else etas[-1], "k90": k90, "j_star": j_star,
                     "j_star_switched_at": switched_at, "j_star_settled": j_star_settled,
                     "j_redesigned": j_redesigned, "responses": responses[name],
                     "budget_runs": sorted(budgeted[name]),
                     "peak_e_bar_over_tau": ((aurora.get(name) or {}).get("change") or {}).get("peak_e_bar_over_tau")})
    result = _finite({"pipeline": spec.name, "cycles": cycles, "scenarios": rows, "summary": eff.summary(rows),
                      "failed": failed, "seconds": round(time.perf_counter() - start, 3)})
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / EFFICIENCY_JSON).write_text(json.dumps(result, indent=2, allow_nan=False, default=_json_default) + "\n")
        from aurora_flow.plots import plot_efficiency

        plot_efficiency(rows, out / EFFICIENCY_PNG, title=f"{spec.name}: adaptation after a mid-run change")
    return result
