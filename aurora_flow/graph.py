"""The pipeline DAG engine: fingerprints, cache look-ups, execution and invalidation.

A pipeline graph is a :class:`networkx.DiGraph` whose nodes carry a :class:`Node` (stage,
plugin, JSON config) and whose edges name the input an upstream artifact feeds. The engine
knows nodes, fingerprints and serialization, nothing of control theory: executing a node
means calling ``run(config, inputs)`` of the node's module (its stage's declaration) in whatever
process the executor chooses. Independent nodes of one topological generation run together.

Failures are data: a node that raises is reported as ``failed`` (with the error and any
named checks) and its descendants as ``skipped``; nothing of theirs enters the cache.
"""

from __future__ import annotations

import importlib
import time
import traceback
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from aurora_flow.cache import ResultCache
from aurora_flow.contracts import ExecutorPlugin, PluginParams, StageFailure
from aurora_flow.fingerprint import Fingerprint, content_digest, fingerprint

if TYPE_CHECKING:
    import networkx as nx


@dataclass(frozen=True)
class Node:
    """One stage invocation. ``config`` is JSON data: all the node depends on besides its inputs.

    ``stage`` is the node's role (rerun targets and reports group by it); ``module`` names the
    module whose ``run(config, inputs)`` executes it, as a registered stage declares it
    (:class:`~aurora_flow.contracts.StagePlugin`; a supervised evaluation has the role
    ``evaluation`` and the module of stage ``supervised_evaluation``). ``runtime`` holds where
    side stores live (e.g. the Code stage's LLM cache and transcript): merged into the config the
    stage receives, but not fingerprinted.
    """

    id: str
    stage: str
    module: str
    plugin: str
    plugin_version: str
    plugin_module: str
    config: Mapping[str, Any]
    runtime: Mapping[str, Any] = field(default_factory=dict)

    @property
    def code_modules(self) -> tuple[str, ...]:
        return (self.module, self.plugin_module) if self.plugin_module else (self.module,)


@dataclass(frozen=True)
class StageOutput:
    """What a stage returns: the artifact for downstream nodes and a JSON report for run.json."""

    artifact: Any
    report: Mapping[str, Any]


@dataclass
class NodeResult:
    id: str
    stage: str
    plugin: str
    status: str  # executed | cached | failed | skipped
    seconds: float
    fingerprint: Fingerprint
    output: StageOutput | None = None
    error: str | None = None
    checks: list[dict[str, Any]] = field(default_factory=list)
    early_cutoff: bool = False  # cached although a --rerun reached it: its inputs came out unchanged
    #: a cached node's execution time when it was computed (``seconds`` is then the lookup's)
    computed_seconds: float | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "id": self.id,
            "stage": self.stage,
            "plugin": self.plugin,
            "status": self.status,
            "seconds": round(self.seconds, 6),
            "fingerprint": self.fingerprint.digest,
            "cache_key": self.fingerprint.key,
        }
        if self.computed_seconds is not None:
            out["computed_seconds"] = round(self.computed_seconds, 6)
        if self.early_cutoff:
            out["early_cutoff"] = True
        if self.error:
            out["error"] = self.error
        if self.checks:
            out["failed_checks"] = self.checks
        return out


@dataclass(frozen=True)
class PlanEntry:
    id: str
    stage: str
    plugin: str
    fingerprint: Fingerprint
    status: str  # cached | stale | new
    cause: list[str]
    upstream: list[str]

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "stage": self.stage,
            "plugin": self.plugin,
            "fingerprint": self.fingerprint.digest,
            "cache_key": self.fingerprint.key,
            "status": self.status,
            "cause": self.cause,
            "upstream": self.upstream,
        }


def add_node(graph: nx.DiGraph, node: Node, inputs: Mapping[str, str] | None = None) -> None:
    """Add ``node`` with edges from each ``{input_name: upstream_id}``."""
    graph.add_node(node.id, node=node)
    for input_name, upstream in (inputs or {}).items():
        if upstream not in graph:
            raise KeyError(f"node {node.id!r} depends on unknown node {upstream!r}")
        graph.add_edge(upstream, node.id, input=input_name)


def node_of(graph: nx.DiGraph, node_id: str) -> Node:
    return graph.nodes[node_id]["node"]


def fingerprints(graph: nx.DiGraph) -> dict[str, Fingerprint]:
    """Fingerprint of every node, upstream first."""
    import networkx as nx

    out: dict[str, Fingerprint] = {}
    for node_id in nx.topological_sort(graph):
        node = node_of(graph, node_id)
        upstream = {graph.edges[u, node_id]["input"]: out[u].digest for u in graph.predecessors(node_id)}
        out[node_id] = fingerprint(
            node.id, node.stage, node.plugin, node.plugin_version, node.code_modules, node.config, upstream
        )
    return out


def affected(graph: nx.DiGraph, targets: Iterable[str]) -> set[str]:
    """Nodes named by id or by stage in ``targets``, and all their descendants."""
    import networkx as nx

    selected: set[str] = set()
    targets = set(targets)
    for node_id in graph:
        node = node_of(graph, node_id)
        if node_id in targets or node.stage in targets:
            selected.add(node_id)
            selected |= nx.descendants(graph, node_id)
    unknown = targets - {node_of(graph, n).stage for n in graph} - set(graph)
    if unknown:
        raise UnknownNodeError(sorted(unknown), sorted({node_of(graph, n).stage for n in graph}), sorted(graph))
    return selected


class UnknownNodeError(KeyError):
    """``--rerun`` named no stage and no node of the graph."""

    def __init__(self, unknown: list[str], stages: list[str], nodes: list[str]) -> None:
        import difflib

        hints = [repr(close[0]) + (f" for {name!r}" if len(unknown) > 1 else "") for name in unknown
                 if (close := difflib.get_close_matches(name, stages + nodes, n=1))]
        hint = f"; did you mean {', '.join(hints)}?" if hints else ""
        super().__init__(f"no stage or node named {', '.join(map(repr, unknown))}{hint} (stages: {', '.join(stages)})")

    def __str__(self) -> str:  # KeyError quotes its message otherwise
        return str(self.args[0])


def plan(graph: nx.DiGraph, cache: ResultCache | None, pipeline_name: str) -> list[PlanEntry]:
    """For each node: its fingerprint and whether it is cached, stale (and why) or new."""
    import networkx as nx

    fps = fingerprints(graph)
    entries = []
    for node_id in nx.topological_sort(graph):
        node, fp = node_of(graph, node_id), fps[node_id]
        status, cause = "new", []
        if cache is not None and cache.contains(fp):
            status = "cached"
        elif cache is not None:
            last = cache.last_fingerprint(pipeline_name, node_id)
            if last is not None:
                status = "stale"
                if last.get("config_hash") != fp.config_hash:
                    cause.append("params")
                if last.get("code_hash") != fp.code_hash or last.get("version") != fp.version or last.get("plugin") != fp.plugin:
                    cause.append("code")
                if last.get("upstream") != dict(fp.upstream):
                    cause.append("upstream")
        entries.append(PlanEntry(node_id, node.stage, node.plugin, fp, status, cause, sorted(graph.predecessors(node_id))))
    return entries


# --------------------------------------------------------------------------- execution


@dataclass(frozen=True)
class Task:
    """A picklable unit of work for an executor."""

    node_id: str
    module: str  # the module whose ``run(config, inputs)`` executes the node
    config: Mapping[str, Any]
    inputs: Mapping[str, Any]


@dataclass(frozen=True)
class TaskOutcome:
    output: StageOutput | None
    seconds: float
    error: str | None = None
    checks: tuple[dict[str, Any], ...] = ()


def execute_task(task: Task) -> TaskOutcome:
    """Run one stage (in any process). Exceptions become a failed outcome, never escape."""
    start = time.perf_counter()
    try:
        stage = importlib.import_module(task.module)
        output = stage.run(task.config, task.inputs)
        return TaskOutcome(output, time.perf_counter() - start)
    except StageFailure as exc:
        return TaskOutcome(None, time.perf_counter() - start, str(exc), tuple(c.to_dict() for c in exc.checks))
    except Exception as exc:  # noqa: BLE001 - a failing plugin is reported, not raised
        tb = traceback.format_exc(limit=8)
        return TaskOutcome(None, time.perf_counter() - start, f"{type(exc).__name__}: {exc}\n{tb}")


#: (event, node_id, done, total); event: "planned" for every node before the run starts,
#: "running" when a node starts, then its status ("cached", "executed", "failed", "skipped")
ProgressHook = Callable[[str, str, int, int], None]


def run_graph(
    graph: nx.DiGraph,
    *,
    cache: ResultCache | None,
    pipeline_name: str,
    executor: ExecutorPlugin,
    executor_params: PluginParams,
    rerun: Iterable[str] = (),
    progress: ProgressHook | None = None,
) -> dict[str, NodeResult]:
    """Execute the graph: cached nodes are served, the rest run generation by generation.

    ``rerun`` names stages or node ids to recompute together with their descendants. Early
    cut-off (Bazel, Hamilton): a descendant whose re-executed upstream nodes all produced the
    output they had cached (same content digest) is served from the cache, marked
    ``early_cutoff``: recomputing it from the same inputs would give the same result.
    """
    import networkx as nx

    fps = fingerprints(graph)
    forced = affected(graph, rerun) if rerun else set()
    wanted = set(rerun)
    targets = {n for n in forced if n in wanted or node_of(graph, n).stage in wanted}
    changed: set[str] = set()  # executed nodes whose output differs from the one cached before
    results: dict[str, NodeResult] = {}
    total, done = graph.number_of_nodes(), 0
    if progress:
        for node_id in nx.topological_sort(graph):
            progress("planned", node_id, 0, total)
    for generation in nx.topological_generations(graph):
        pending: list[Task] = []
        for node_id in sorted(generation):
            node, fp = node_of(graph, node_id), fps[node_id]
            upstream_ids = list(graph.predecessors(node_id))
            if any(results[u].status in ("failed", "skipped") for u in upstream_ids):
                results[node_id] = NodeResult(node_id, node.stage, node.plugin, "skipped", 0.0, fp,
                                              error="an upstream node failed")
                done += 1
                if progress:
                    progress("skipped", node_id, done, total)
                continue
            cut_off = node_id in forced and node_id not in targets and not changed.intersection(upstream_ids)
            if cache is not None and (node_id not in forced or cut_off):
                start = time.perf_counter()
                found = cache.hit(fp)
                if found is not None:
                    cached, computed = found
                    results[node_id] = NodeResult(node_id, node.stage, node.plugin, "cached",
                                                  time.perf_counter() - start, fp, cached, early_cutoff=cut_off,
                                                  computed_seconds=computed)
                    done += 1
                    if progress:
                        progress("cached", node_id, done, total)
                    continue
            inputs = {graph.edges[u, node_id]["input"]: results[u].output.artifact for u in upstream_ids}
            pending.append(Task(node_id, node.module, {**node.config, **node.runtime}, inputs))
        if not pending:
            continue
        if progress:
            for task in pending:
                progress("running", task.node_id, done, total)
        for index, outcome in executor.run_tasks(execute_task, pending, executor_params):
            task = pending[index]
            node, fp = node_of(graph, task.node_id), fps[task.node_id]
            if outcome.output is None:
                results[task.node_id] = NodeResult(task.node_id, node.stage, node.plugin, "failed", outcome.seconds, fp,
                                                   error=outcome.error, checks=list(outcome.checks))
            else:
                results[task.node_id] = NodeResult(task.node_id, node.stage, node.plugin, "executed", outcome.seconds,
                                                   fp, outcome.output)
                if cache is None:
                    changed.add(task.node_id)
                else:
                    before, content = (cache.content(fp), content_digest(outcome.output))
                    if content is None or content != before:
                        changed.add(task.node_id)
                    cache.put(fp, outcome.output, outcome.seconds, content)
                    cache.remember(pipeline_name, fp)
            done += 1
            if progress:
                progress(results[task.node_id].status, task.node_id, done, total)
    return {node_id: results[node_id] for node_id in nx.topological_sort(graph)}
