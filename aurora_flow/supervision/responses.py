"""Responses: a diagnosis becomes graph work (paper Sec. 4.4 "Condition 1/2/3 Response").

The supervisor never calls a plugin. Each response builds a small graph: the pipeline's own
``system``, ``data``, ``rom`` and ``control`` nodes (same configs, hence the same
fingerprints) plus the new nodes the response needs, and runs it with
:func:`aurora_flow.graph.run_graph` and the pipeline cache:

- C1 (subspace): ``rom@enrich[<hash>]`` (stage ``adaptation``, ``enrichment`` of the current
  ROM with the recent snapshots — the data collected under current operating conditions) →
  ``control@…`` (the pipeline's controller, redesigned on the enriched ROM; a new order needs
  new gains and a new estimator anyway, and the pole shift is reported);
- C2 (drift): ``rom@rls[<hash>]`` (``rls_update`` with the RLS estimate of [A_d B_d]) →
  ``control@…`` (certainty equivalence);
- C3 (controller): ``control@rho=<value>[…]`` on the current ROM node with ρ ← 0.7ρ
  (saturation) or ρ ← 1.3ρ (margins);
- gain scheduling: ``rom@<param>=<s>`` (``reproject``) → ``control@…`` for every scheduled s
  (a linear ROM of a linear model), else ``system@…`` → ``data@…`` → ``rom@…`` → ``control@…``
  (the ROM re-identified on the plant at θ);
- RLS-A: the C2 pair, every window the estimate moved;
- Ablation B (``routing: retrain``): ``system@retrain@<param>=<s>`` → ``data@…`` → ``rom@…`` →
  ``control@…``, the design procedure repeated on the plant at its current θ, whatever the
  diagnosis.

Node ids carry a content hash, so the new data decides the fingerprint: a repeated identical
redesign is served from the cache. Nodes already known in this run (the pipeline's artifacts,
and every node computed by an earlier response) sit in an in-memory layer above the disk
cache, so their status is ``cached``; per event the runtime records which nodes executed and
which were cached. Redesigned controllers are verified on the ROM (the Theorem-1 quantities
are ROM closed loops); the full-order check of the control stage is switched off for them.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import networkx as nx
import numpy as np

from aurora_flow.cache import ResultCache
from aurora_flow.contracts import Controller, LinearROM, LinearSystem, NoParams
from aurora_flow.executors import SerialExecutor
from aurora_flow.fingerprint import Fingerprint
from aurora_flow.graph import Node, NodeResult, StageOutput, add_node, fingerprints, run_graph
from aurora_flow.registry import default_registry
from aurora_flow.stages.adaptation import encode_array
from aurora_flow.stages.plant import trim_shift

BASE_NODES = ("system", "data", "rom", "control")
MARGIN_CHECKS = frozenset({"gain_margin_db", "phase_margin_deg", "sigma_min_return_difference"})


def node_definition(node: Node) -> dict[str, Any]:
    """JSON form of a pipeline node (stored in supervised evaluation configs)."""
    return {"id": node.id, "stage": node.stage, "module": node.module, "plugin": node.plugin,
            "plugin_version": node.plugin_version, "plugin_module": node.plugin_module, "config": dict(node.config)}


def _node(d: Mapping[str, Any]) -> Node:
    return Node(d["id"], d["stage"], d["module"], d["plugin"], d["plugin_version"], d["plugin_module"], d["config"])


def _tag(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:10]


@dataclass(frozen=True)
class Design:
    """A ROM + controller pair the runtime can deploy, and where it came from."""

    label: str
    rom: LinearROM
    controller: Controller
    rom_node: str
    control_params: Mapping[str, Any]
    margins_ok: bool | None = None
    verification: tuple[dict[str, Any], ...] = ()
    #: added to the policy's input: the trim of a design identified on the model at θ, in the
    #: nominal input coordinates (its system's ``trim_shift()``); None for designs on the nominal trim
    input_offset: np.ndarray | None = None


@dataclass(frozen=True)
class GraphWork:
    """What one response asked of the graph."""

    executed: tuple[str, ...]
    cached: tuple[str, ...]
    failed: tuple[str, ...]
    seconds: float
    error: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"executed": list(self.executed), "cached": list(self.cached), "failed": list(self.failed),
                "seconds": round(self.seconds, 6), **({"error": self.error} if self.error else {})}


class _LayeredCache:
    """In-memory outputs of this run above the (optional) disk cache; the part of the ResultCache
    interface that :func:`~aurora_flow.graph.run_graph` uses."""

    def __init__(self, disk: ResultCache | None) -> None:
        self.memory: dict[str, StageOutput] = {}
        self.contents: dict[str, str | None] = {}
        self.times: dict[str, float | None] = {}
        self.disk = disk

    def hit(self, fp: Fingerprint) -> tuple[Any, float | None] | None:
        if fp.key in self.memory:
            return self.memory[fp.key], self.times.get(fp.key)
        found = self.disk.hit(fp) if self.disk is not None else None
        if found is not None:
            self.memory[fp.key], self.times[fp.key] = found
        return found

    def put(self, fp: Fingerprint, output: Any, seconds: float, content: str | None = None) -> None:
        self.memory[fp.key] = output
        self.contents[fp.key] = content
        self.times[fp.key] = seconds
        if self.disk is not None:
            self.disk.put(fp, output, seconds, content)

    def content(self, fp: Fingerprint) -> str | None:
        if fp.key in self.contents:
            return self.contents[fp.key]
        return self.disk.content(fp) if self.disk is not None else None

    def contains(self, fp: Fingerprint) -> bool:
        return fp.key in self.memory or (self.disk is not None and self.disk.contains(fp))

    def remember(self, pipeline: str, fp: Fingerprint) -> None:
        if self.disk is not None:
            self.disk.remember(pipeline, fp)


def margins_ok(checks: Any) -> bool | None:
    """False when a robustness-margin check failed, True when all passed, None without any."""
    found = [c for c in checks if c["name"] in MARGIN_CHECKS]
    return None if not found else all(c["passed"] for c in found)


class Redesigner:
    """Runs response subgraphs for one supervised scenario (see the module docstring).

    Args:
        upstream: node definitions (:func:`node_definition`) of the pipeline's system, data,
            rom and control nodes.
        artifacts: their artifacts, as the evaluation node received them.
        cache_dir: the pipeline's result cache (None: in-memory only).
        pipeline_name: index namespace of the nested runs.
    """

    def __init__(self, upstream: Mapping[str, Mapping[str, Any]], artifacts: Mapping[str, Any], *,
                 cache_dir: str | None = None, pipeline_name: str = "pipeline") -> None:
        self._defs: dict[str, tuple[Node, dict[str, str]]] = {}
        base_inputs = {"system": {}, "data": {"system": "system"}, "rom": {"system": "system", "data": "data"},
                       "control": {"system": "system", "data": "data", "rom": "rom"}}
        for nid in BASE_NODES:
            self._defs[nid] = (_node(upstream[nid]), base_inputs[nid])
        self._cache = _LayeredCache(ResultCache(cache_dir, max_size=None) if cache_dir else None)
        self._pipeline = f"{pipeline_name}/supervision"
        fps = fingerprints(self._graph(BASE_NODES))
        self._deployed_control = fps["control"]
        for nid in BASE_NODES:
            self._cache.memory[fps[nid].key] = StageOutput(artifacts[nid], {})
        self._artifacts = dict(artifacts)
        ctrl_cfg = self._defs["control"][0].config
        self._control_plugin = ctrl_cfg["plugin"]
        self._control_params = dict(ctrl_cfg.get("params", {}))
        verification = dict(ctrl_cfg.get("verification", {}))
        # a redesign in the loop skips the checks that simulate (the full-order loop, the ROM loop)
        verification.update({key: False for key in ("full_order", "rom_loop") if key in verification})
        self._verification = verification

    def close(self) -> None:
        if self._cache.disk is not None:
            self._cache.disk.close()

    # ------------------------------------------------------------------ graph plumbing
    def _graph(self, targets: Any) -> nx.DiGraph:
        needed: set[str] = set()
        stack = list(targets)
        while stack:
            nid = stack.pop()
            if nid in needed:
                continue
            needed.add(nid)
            stack.extend(self._defs[nid][1].values())
        g = nx.DiGraph()
        for nid in nx.topological_sort(self._dependency_graph(needed)):
            node, inputs = self._defs[nid]
            add_node(g, node, inputs)
        return g

    def _dependency_graph(self, ids: set[str]) -> nx.DiGraph:
        d = nx.DiGraph()
        d.add_nodes_from(ids)
        for nid in ids:
            for up in self._defs[nid][1].values():
                d.add_edge(up, nid)
        return d

    def _run(self, new: list[tuple[Node, dict[str, str]]]) -> tuple[dict[str, NodeResult], GraphWork]:
        for node, inputs in new:
            self._defs[node.id] = (node, inputs)
        graph = self._graph([n.id for n, _ in new])
        start = time.perf_counter()
        results = run_graph(graph, cache=self._cache, pipeline_name=self._pipeline, executor=SerialExecutor(),
                            executor_params=NoParams())
        by = {s: tuple(r.id for r in results.values() if r.status == s) for s in ("executed", "cached", "failed", "skipped")}
        errors = [r.error.splitlines()[0] for r in results.values() if r.error and r.status == "failed"]
        work = GraphWork(by["executed"], by["cached"], by["failed"] + by["skipped"], time.perf_counter() - start,
                         "; ".join(errors) or None)
        return results, work

    def _control_node(self, rom_node: str, params: Mapping[str, Any], label: str) -> Node:
        base = self._defs["control"][0]
        cfg = {"plugin": self._control_plugin, "params": dict(params), "verification": self._verification}
        nid = f"control@{label}[{_tag([rom_node, cfg])}]"
        return Node(nid, "control", base.module, base.plugin, base.plugin_version, base.plugin_module, cfg)

    def _adaptation_node(self, label: str, config: dict[str, Any], base_rom: str) -> Node:
        return Node(f"rom@{label}[{_tag([base_rom, config])}]", "adaptation", default_registry().stage_module("adaptation"),
                    "", "", "", config)

    def _design_from(self, results: dict[str, NodeResult], rom_node: str, control_node: str, params: Mapping[str, Any],
                     label: str) -> Design | None:
        ctrl = results.get(control_node)
        rom = results.get(rom_node)
        if ctrl is None or ctrl.output is None or rom is None or rom.output is None:
            return None
        checks = tuple(ctrl.output.report.get("verification", ()))
        return Design(label, rom.output.artifact, ctrl.output.artifact, rom_node, dict(params), margins_ok(checks), checks)

    def _rom_and_control(self, label: str, config: dict[str, Any], base: Design) -> tuple[Design | None, GraphWork]:
        rom_node = self._adaptation_node(label, config, base.rom_node)
        ctrl_node = self._control_node(rom_node.id, base.control_params, label)
        results, work = self._run([(rom_node, {"system": "system", "rom": base.rom_node}),
                                   (ctrl_node, {"system": "system", "data": "data", "rom": rom_node.id})])
        return self._design_from(results, rom_node.id, ctrl_node.id, base.control_params, label), work

    def deployed_checks(self) -> tuple[dict[str, Any], ...] | None:
        """The control stage's verification of the deployed design as the pipeline run stored it
        (the disk cache), or None when it is not there; saves re-computing the margins per trial."""
        if self._cache.disk is None:
            return None
        out = self._cache.disk.get(self._deployed_control)
        return None if out is None else tuple(out.report.get("verification", ()))

    # ------------------------------------------------------------------ responses
    def initial(self, margins: bool | None) -> Design:
        """The deployed pipeline design."""
        return Design("initial", self._artifacts["rom"], self._artifacts["control"], "rom", self._control_params, margins)

    def rls_update(self, base: Design, estimate: Mapping[str, Any], samples: int) -> tuple[Design | None, GraphWork]:
        """C2 / RLS-A: ROM at the RLS estimate (``estimate``: the adaptation config's encoded
        ``Ad``, ``Bd`` or its ``parameters``), controller recomputed."""
        cfg = {"operation": "rls_update", **estimate, "samples": int(samples)}
        return self._rom_and_control("rls", cfg, base)

    def enrich(self, base: Design, snapshots: np.ndarray, energy: float, max_new: int | None) -> tuple[Design | None, GraphWork]:
        """C1: basis enrichment with recent snapshots (N × K), controller redesigned."""
        cfg = {"operation": "enrichment", "snapshots": encode_array(snapshots), "energy": energy, "max_new": max_new}
        return self._rom_and_control("enrich", cfg, base)

    def retune(self, base: Design, factor: float) -> tuple[Design | None, GraphWork]:
        """C3: the same ROM, input weight ρ ← factor·ρ (None design if the controller has no ρ)."""
        if "rho" not in base.control_params:
            return None, GraphWork((), (), (), 0.0, f"controller {self._control_plugin!r} has no 'rho' to retune")
        params = dict(base.control_params) | {"rho": float(base.control_params["rho"]) * factor}
        label = f"rho={params['rho']:.4g}"
        node = self._control_node(base.rom_node, params, label)
        results, work = self._run([(node, {"system": "system", "data": "data", "rom": base.rom_node})])
        return self._design_from(results, base.rom_node, node.id, params, label), work

    def schedule(self, parameter: str, scales: list[float]) -> tuple[list[tuple[float, Design]], GraphWork]:
        """Gain scheduling: a design at every θ = s·θ₀, one graph run. A linear ROM of a linear
        model is re-projected on A(θ) (its own bases, ``rom@<param>=<s>``); any other ROM is
        re-identified: the pipeline's data, rom and control nodes on the system at θ
        (``system@…``, ``data@…``, ``rom@…``), the design procedure applied to the plant at each
        scheduled point, since a data-driven or nonlinear ROM has no operator to re-project."""
        base = self.initial(None)
        reproject = isinstance(self._artifacts["system"], LinearSystem) and isinstance(base.rom, LinearROM)
        new, pairs = [], []
        for s in scales:
            label = f"{parameter}={s:g}"
            system_id = None
            if reproject:
                rom_node = self._adaptation_node(label, {"operation": "reproject", "scales": {parameter: float(s)}}, "rom")
                ctrl_node = self._control_node(rom_node.id, base.control_params, label)
                new += [(rom_node, {"system": "system", "rom": "rom"}),
                        (ctrl_node, {"system": "system", "data": "data", "rom": rom_node.id})]
            elif s == 1.0 and not self._defs["system"][0].config.get("perturbation"):  # the pipeline's own ROM
                rom_node = self._defs["rom"][0]
                ctrl_node = self._control_node(rom_node.id, base.control_params, label)
                new.append((ctrl_node, {"system": "system", "data": "data", "rom": rom_node.id}))
            else:
                system_node, data_node, rom_node = self._identification_nodes(label, parameter, float(s))
                system_id = system_node.id
                ctrl_node = self._control_node(rom_node.id, base.control_params, label)
                new += [(system_node, {}), (data_node, {"system": system_node.id}),
                        (rom_node, {"system": system_node.id, "data": data_node.id}),
                        (ctrl_node, {"system": system_node.id, "data": data_node.id, "rom": rom_node.id})]
            pairs.append((s, rom_node.id, ctrl_node.id, label, system_id))
        results, work = self._run(new)
        designs = []
        for s, rom_id, ctrl_id, label, system_id in pairs:
            d = self._design_from(results, rom_id, ctrl_id, base.control_params, label)
            if d is not None and system_id is not None and system_id in results:
                d = replace(d, input_offset=trim_shift(results[system_id].output.artifact))
            if d is not None:
                designs.append((float(s), d))
        return designs, work

    def retrain(self, scales: Mapping[str, float]) -> tuple[Design | None, GraphWork]:
        """Ablation B (no diagnostic routing): the pipeline's data, rom and control nodes again on
        the system at the plant's current parameters (``scales``: θ/θ₀ per physical parameter) —
        the whole design procedure repeated, whatever was diagnosed. With no parameter moved it
        is the pipeline's own data and ROM (cached) and its controller recomputed: retraining
        cannot see a change the system's parameters do not describe."""
        base = self.initial(None)
        moved = {p: float(v) for p, v in scales.items() if not math.isclose(float(v), 1.0)}
        if len(moved) > 1:
            return None, GraphWork((), (), (), 0.0, f"retraining at {len(moved)} moved parameters "
                                                    f"({', '.join(sorted(moved))}): the system stage perturbs one")
        if not moved:
            node = self._control_node("rom", base.control_params, "retrain")
            results, work = self._run([(node, {"system": "system", "data": "data", "rom": "rom"})])
            return self._design_from(results, "rom", node.id, base.control_params, "retrain"), work
        ((parameter, scale),) = moved.items()
        label = f"retrain@{parameter}={scale:.6g}"
        try:
            system_node, data_node, rom_node = self._identification_nodes(label, parameter, scale)
        except ValueError as exc:
            return None, GraphWork((), (), (), 0.0, str(exc))
        ctrl_node = self._control_node(rom_node.id, base.control_params, label)
        results, work = self._run([(system_node, {}), (data_node, {"system": system_node.id}),
                                   (rom_node, {"system": system_node.id, "data": data_node.id}),
                                   (ctrl_node, {"system": system_node.id, "data": data_node.id, "rom": rom_node.id})])
        design = self._design_from(results, rom_node.id, ctrl_node.id, base.control_params, label)
        if design is not None and system_node.id in results and results[system_node.id].output is not None:
            design = replace(design, input_offset=trim_shift(results[system_node.id].output.artifact))
        return design, work

    def _identification_nodes(self, label: str, parameter: str, scale: float) -> tuple[Node, Node, Node]:
        """Copies of the pipeline's system (perturbed: θ = scale·θ₀ of ``parameter``), data and
        rom nodes; their configs otherwise unchanged, so they differ by their inputs only."""
        system = self._defs["system"][0]
        config = dict(system.config)
        present = config.get("perturbation")
        if present and present["parameter"] != parameter:
            raise ValueError(f"gain scheduling of {parameter!r} on a pipeline whose system is already perturbed in "
                             f"{present['parameter']!r}: the system stage perturbs one parameter")
        config["perturbation"] = {"parameter": parameter, "scale": scale * (present["scale"] if present else 1.0)}
        copies = []
        for stage, cfg in (("system", config), ("data", self._defs["data"][0].config), ("rom", self._defs["rom"][0].config)):
            node = self._defs[stage][0]
            copies.append(Node(f"{stage}@{label}", stage, node.module, node.plugin, node.plugin_version,
                               node.plugin_module, cfg, node.runtime))
        return copies[0], copies[1], copies[2]


@dataclass
class Event:
    """One supervisory event for run.json."""

    window: int
    step: int
    diagnosis: str
    response: str
    evidence: dict[str, Any] = field(default_factory=dict)
    graph: dict[str, Any] | None = None
    switch: list[dict[str, Any]] = field(default_factory=list)
    pole_shift: float | None = None

    def to_dict(self) -> dict[str, Any]:
        ev = {k: v for k, v in self.evidence.items() if isinstance(v, (int, float, str, bool)) or v is None}
        out = {"window": self.window, "step": self.step, "diagnosis": self.diagnosis, "response": self.response,
               "evidence": {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in ev.items()},
               "nodes": self.graph, "switch": self.switch}
        if self.pole_shift is not None:
            out["pole_shift"] = self.pole_shift
        return out
