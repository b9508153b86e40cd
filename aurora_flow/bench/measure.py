"""The measurements behind ``aurora bench``'s tables: each one a public command (``aurora
compare``, ``faults``, ``compare --sweep --efficiency``, a design's loop speedup) run through
the result cache, so a second bench reuses every node whose fingerprint did not change and an
interrupted one resumes where it stopped.

Each measurement is stored as it completes in ``DIR/measurements/<name>.json`` with the command a
user would type for it, its seconds and its nodes executed / served from the cache; a failing
one is recorded with its error and the bench goes on (its cells then say so).
"""

from __future__ import annotations

import json
import sys
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from aurora_flow.bench.catalog import (
    ABLATION_SYSTEMS,
    DWELL_SYSTEMS,
    RESPONSE_SYSTEMS,
    ROUTING_SYSTEMS,
    Benchmark,
)
from aurora_flow.robustness import DEFAULT_SIZES

#: static expert, GS, RLS-A, AURORA: the columns of Table "Closed-loop tracking error"
MODES = ("none", "gain_scheduled", "rls", "aurora")
#: what every method of a benchmark shares (its protocol): the plant model, how it is simulated,
#: the scenarios and the supervision settings; a design chooses the rest
PROTOCOL_FIELDS = ("system", "simulation", "data_dir", "evaluation", "supervision")


@dataclass(frozen=True)
class Settings:
    """How much of each experiment a bench runs (``--quick`` or the paper's protocol)."""

    seeds: int
    magnitudes: int
    sweep_sizes: tuple[float, ...] | None
    sweep_parameters: int | None  # the first k declared parameters; None: all
    cycles: int
    speedup_steps: int
    speedup_repeat: int
    #: Central Agent backends designing each benchmark from its description: {name: llm params}
    agents: dict[str, dict[str, Any]]

    @classmethod
    def for_run(cls, quick: bool, seeds: int | None,
                agents: dict[str, dict[str, Any]] | None = None) -> Settings:
        agents = agents if agents is not None else {"rule_based": {}}
        if quick:
            return cls(seeds or 1, 1, (2.0,), 1, 10, 1000, 2, agents)
        return cls(seeds or 5, 2, None, None, 10, 4000, 3, agents)


@dataclass
class Measurement:
    name: str
    command: str
    seconds: float
    result: dict[str, Any] | None = None
    error: str | None = None
    nodes: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "command": self.command, "seconds": round(self.seconds, 3),
                "nodes": self.nodes, "error": self.error, "result": self.result}


class NodeCounter:
    """A progress hook that counts node events (executed / cached / failed) across commands."""

    def __init__(self) -> None:
        self.counts: dict[str, int] = {}

    def __call__(self, event: str, node_id: str, done: int, total: int) -> None:
        if event not in ("planned", "running"):
            self.counts[event] = self.counts.get(event, 0) + 1

    def since(self, before: dict[str, int]) -> dict[str, int]:
        return {k: v - before.get(k, 0) for k, v in self.counts.items() if v - before.get(k, 0)}


@dataclass
class Plan:
    """The measurements one bench makes, in order, with what each is for."""

    steps: list[tuple[str, str, Callable[[], dict[str, Any]]]]

    def names(self) -> list[str]:
        return [name for name, _, _ in self.steps]


def plan(benchmarks: Iterable[Benchmark], tables: set[str], settings: Settings, root: Path, out: Path,
         cache_dir: str | None, executor: str | None, counter: NodeCounter) -> Plan:
    """Which commands the selected ``tables`` need on the selected ``benchmarks``; figures go to
    ``out/runs/<measurement>/``."""
    from aurora_flow import api

    opts = {"cache_dir": cache_dir, "progress": counter}
    cache = f" --cache-dir {cache_dir}" if cache_dir else ""
    ex = f" --executor {executor}" if executor else ""
    steps: list[tuple[str, str, Callable[[], dict[str, Any]]]] = []
    benchmarks = list(benchmarks)
    response_systems = {b.key for b in benchmarks if b.key in RESPONSE_SYSTEMS} or {benchmarks[0].key}
    needs_compare = tables & {"j_track", "performance", "ablation", "cost"}
    for b in benchmarks:
        pipeline, expert = b.pipeline(root), b.expert(root)
        if needs_compare:
            steps.append((f"compare-{b.key}", f"aurora compare {pipeline}{cache}{ex} --json",
                          lambda p=pipeline: api.compare(p, modes=MODES, executor=executor, **opts)))
            if tables & {"j_track", "performance"}:
                steps.append((f"expert-{b.key}", f"aurora compare {expert} --modes none{cache}{ex} --json",
                              lambda p=expert: api.compare(p, modes=("none",), executor=executor, **opts)))
        if "ablation" in tables and b.key in ABLATION_SYSTEMS:
            steps.append((f"ablation-{b.key}", f"aurora compare {pipeline} --modes retrain{cache}{ex} --json",
                          lambda p=pipeline: api.compare(p, modes=("retrain",), executor=executor, **opts)))
        if tables & {"j_track", "performance", "cost"}:
            for backend, llm_params in settings.agents.items():
                steps.append((f"agent-{b.key}-{backend}",
                              (f"aurora design {json.dumps(b.description)} --system {b.key} --backend {backend} "
                               f"--out designed.yaml, with {pipeline}'s {', '.join(PROTOCOL_FIELDS)}; "
                               f"aurora run designed.yaml --out design-loop{cache}{ex}; "
                               f"aurora compare design-loop/design.yaml --modes none,aurora{cache}{ex} --json"),
                              lambda bb=b, p=pipeline, be=backend, lp=llm_params: _agent(
                                  bb, p, be, lp, out / "runs" / f"agent-{bb.key}-{be}", cache_dir, executor,
                                  counter)))
        if tables & {"routing", "dwell"} and b.key in set(ROUTING_SYSTEMS) | set(DWELL_SYSTEMS):
            steps.append((f"faults-{b.key}",
                          (f"aurora faults {pipeline} --category all --seeds {settings.seeds} "
                          f"--magnitudes {settings.magnitudes}{cache}{ex} --json"),
                          lambda p=pipeline, k=b.key: api.faults(
                              p, seeds=settings.seeds, magnitudes=settings.magnitudes, executor=executor,
                              out=out / "runs" / f"faults-{k}", **opts)))
        if "adaptation" in tables:
            parameters = _sweep_parameters(pipeline, settings.sweep_parameters)
            sizes = settings.sweep_sizes
            command = (f"aurora compare {pipeline} --sweep --efficiency --cycles {settings.cycles}"
                       + (f" --sizes {','.join(f'{s:g}' for s in sizes)}" if sizes else "")
                       + (f" --parameters {','.join(parameters)}" if parameters else "") + f"{cache}{ex} --json")
            steps.append((f"efficiency-{b.key}", command,
                          lambda p=pipeline, ps=parameters, sz=sizes, k=b.key: api.adaptation_efficiency(
                              p, cycles=settings.cycles, sweep_sizes=sz or DEFAULT_SIZES, sweep_parameters=ps,
                              executor=executor, out=out / "runs" / f"efficiency-{k}", **opts)))
            steps.append((f"robustness-{b.key}", command.replace(" --efficiency --cycles " + str(settings.cycles), ""),
                          lambda p=pipeline, ps=parameters, sz=sizes, k=b.key: api.robustness_curve(
                              p, sizes=sz, parameters=ps, executor=executor,
                              out=out / "runs" / f"robustness-{k}", **opts)))
            if b.key == "iss1r":  # the paper's Figure "Online monitoring during a C2 event on ISS 1R"
                event = root / "iss1r_mass_event.yaml"
                steps.append(("monitoring-iss1r", f"aurora run {event} --out DIR{cache}",
                              lambda e=event: _figures_of(e, out / "runs" / "monitoring-iss1r", cache_dir, counter)))
        if "j_track" in tables and b.key in response_systems:
            steps.append((f"responses-{b.key}", (f"aurora run {expert}, and {pipeline} under supervision.mode rls "
                                                f"and aurora, --out DIR{cache}"),
                          lambda p=pipeline, e=expert, k=b.key: _responses(p, e, out / "runs" / f"responses-{k}",
                                                                           cache_dir, counter)))
        if "cost" in tables:
            steps.append((f"speedup-{b.key}", f"(Python) aurora_flow.bench.speedup.loop_speedup(api.run({pipeline}))",
                          lambda p=pipeline: _speedup(p, settings, cache_dir, counter)))
    return Plan(steps)


def _sweep_parameters(pipeline: Path, first: int | None) -> list[str] | None:
    """The first ``first`` declared parameters of the pipeline's system (None: all of them)."""
    if first is None:
        return None
    from aurora_flow import api

    return [p["name"] for p in api.system_report(pipeline)["parameters"][:first]]


def _responses(pipeline: Path, expert: Path, out: Path, cache_dir: str | None, counter: NodeCounter
               ) -> dict[str, Any]:
    """The paper's Figure "Tracking responses under ±20 % perturbation" for one system: its first
    perturbed scenario under the expert design, RLS-A and AURORA (runs served from the compare's
    cache), drawn in ``out/responses.png``, with AURORA's own tracking and supervision figures."""
    from aurora_flow import api
    from aurora_flow.bench.figures import plot_responses

    def run(source: Path, mode: str, directory: Path | None = None) -> Any:
        spec = api.validate(source).spec
        spec = spec.model_copy(update={"supervision": spec.supervision.model_copy(update={"mode": mode})})
        return api.run(spec, out=directory, cache_dir=cache_dir, progress=counter)

    outcomes = {"expert": run(expert, "none"), "rls": run(pipeline, "rls"), "aurora": run(pipeline, "aurora", out)}
    scenarios = outcomes["aurora"].result["evaluation"]["scenarios"]
    chosen = next((s for s in scenarios if s["perturbation"]), scenarios[0])["name"]
    runs = {m: o.nodes[f"evaluation[{chosen}]"].output.artifact for m, o in outcomes.items()
            if f"evaluation[{chosen}]" in o.nodes and o.nodes[f"evaluation[{chosen}]"].output is not None}
    plot_responses(runs, out / "responses.png", f"{outcomes['aurora'].result['system']['name']}: {chosen}")
    return {"scenario": chosen, "j_track": {m: sc.j_track for m, sc in runs.items()},
            "figures": sorted(p.name for p in out.glob("*.png"))}


def _agent(b: Benchmark, pipeline: Path, backend: str, llm_params: dict[str, Any], out: Path,
           cache_dir: str | None, executor: str | None, counter: NodeCounter) -> dict[str, Any]:
    """The Central Agent's design of benchmark ``b`` from its description and the evaluation it
    must pass (reference and scenarios; no pipeline file written by people: the paper's full
    autonomy) — its data, ROM and control sections —, on the benchmark pipeline's plant,
    scenarios and supervision settings (:data:`PROTOCOL_FIELDS`), so its J_track compares with
    the other columns'. The design goes through its design loop (Algorithm 1, Phase 1; its run
    in ``out/design-loop``), and the final design is compared; it is written to
    ``out/pipeline.yaml``, and ``aurora run`` of it reproduces the comparison's static run."""
    import yaml

    from aurora_flow import api
    from aurora_flow.spec import PipelineSpec

    protocol = api.validate(pipeline).spec
    start = time.perf_counter()
    designed = api.design(b.description, system=b.key, backend=backend, llm_params=llm_params, cache_dir=cache_dir,
                          evaluation=protocol.evaluation.model_dump(mode="json", exclude_unset=True))
    design_seconds = time.perf_counter() - start
    spec = designed.pipeline.spec.model_copy(update={"name": f"{b.key}-agent-{backend}", **{
        field: getattr(protocol, field) for field in PROTOCOL_FIELDS}})
    record = api.run(spec, out=out / "design-loop", cache_dir=cache_dir, executor=executor,
                     progress=counter).result["design_loop"]  # designed pipelines carry the loop
    spec = PipelineSpec.model_validate(yaml.safe_load(record["final_design_yaml"]))
    loop = {k: record[k] for k in ("j0", "j_final", "eta_final", "k90")} | {
        "iterations": len(record["iterations"]) - 1,
        "changes": [i["change"] for i in record["iterations"] if i.get("accepted") and i.get("change")]}
    header = "".join(f"# {line}\n" for text in (
        f"The Central Agent's design ({backend}) of: {b.description}",
        f"with the {', '.join(PROTOCOL_FIELDS)} sections of {pipeline} (the benchmark's protocol),",
        (f"the final design of its design loop (J_track {_percent(loop['j0'])} → {_percent(loop['j_final'])}, "
         f"{len(loop['changes'])} of {loop['iterations']} redesigns kept)"),
        *designed.notes) for line in text.splitlines())
    (out / "pipeline.yaml").write_text(header + yaml.safe_dump(
        spec.model_dump(mode="json", exclude={"design_loop"}, exclude_unset=True), sort_keys=False,
        allow_unicode=True, width=100), encoding="utf-8")
    result = api.compare(spec, modes=("none", "aurora"), executor=executor, cache_dir=cache_dir, progress=counter)
    info = designed.to_dict()
    result["agent"] = {"backend": backend, "model": info["model"], "fallback": info["fallback"],
                       "choice": info["choice"], "totals": info["totals"], "notes": info["notes"],
                       "seconds": round(design_seconds, 3), "design_loop": loop}
    return result


def _percent(value: Any) -> str:
    return f"{value:.4g} %" if isinstance(value, (int, float)) else str(value)


def _figures_of(pipeline: Path, out: Path, cache_dir: str | None, counter: NodeCounter) -> dict[str, Any]:
    """``aurora run pipeline --out out``: its J_track and the figures it wrote."""
    from aurora_flow import api

    outcome = api.run(pipeline, out=out, cache_dir=cache_dir, progress=counter)
    return {"j_track_mean": outcome.result["evaluation"]["j_track_mean"],
            "figures": sorted(p.name for p in out.glob("*.png"))}


def _speedup(pipeline: Path, settings: Settings, cache_dir: str | None, counter: NodeCounter) -> dict[str, Any]:
    from aurora_flow import api
    from aurora_flow.bench.speedup import loop_speedup

    outcome = api.run(pipeline, cache_dir=cache_dir, progress=counter)
    return loop_speedup(outcome, settings.speedup_steps, settings.speedup_repeat)


def measure(steps: Plan, out: Path, counter: NodeCounter, say: Callable[[str], None] | None = None
            ) -> dict[str, Measurement]:
    """Run every step of ``steps``, storing each measurement in ``out/measurements`` as it ends."""
    say = say or (lambda text: print(text, file=sys.stderr, flush=True))
    store = out / "measurements"
    store.mkdir(parents=True, exist_ok=True)
    done: dict[str, Measurement] = {}
    for i, (name, command, call) in enumerate(steps.steps, 1):
        say(f"[bench {i}/{len(steps.steps)}] {name}: {command}")
        before = dict(counter.counts)
        start = time.perf_counter()
        try:
            m = Measurement(name, command, 0.0, result=call())
        except Exception as exc:  # noqa: BLE001 - one failing experiment is reported, the others still run
            m = Measurement(name, command, 0.0, error=f"{type(exc).__name__}: {exc}".splitlines()[0])
            say(f"[bench {i}/{len(steps.steps)}] {name} FAILED: {m.error}")
            (store / f"{name}.traceback.txt").write_text(traceback.format_exc(), encoding="utf-8")
        m.seconds = time.perf_counter() - start
        m.nodes = counter.since(before)
        (store / f"{name}.json").write_text(json.dumps(m.to_dict(), indent=1, default=str) + "\n", encoding="utf-8")
        nodes = ", ".join(f"{v} {k}" for k, v in sorted(m.nodes.items())) or "no graph nodes"
        say(f"[bench {i}/{len(steps.steps)}] {name}: {m.seconds:.1f} s ({nodes})")
        done[name] = m
    return done
