"""``aurora bench``: rerun the paper's experiments on the registered benchmarks and write the
answer — ``DIR/report.html`` (one self-contained page), ``DIR/results.json`` (every number with
the command that produced it, the version, seeds and intervals) and the figures as PNG.

Every cell is computed by the public commands (``aurora compare``, ``faults``, ``compare --sweep
--efficiency``, ``run``) through the result cache: a second bench reuses every node whose
fingerprint did not change, an interrupted one resumes from the nodes already stored, and the
report says how many nodes were reused. ``--quick`` runs one seed and magnitude, one swept
parameter and shorter speed measurements on the small systems.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from aurora_flow import __version__
from aurora_flow.bench import catalog, measure, render, tables
from aurora_flow.bench.figures import plot_ours_vs_paper

RESULTS_JSON = "results.json"
#: rough wall times (s) of each measurement on a 2-core machine, only for the estimate printed
#: before a bench starts: under the full protocol, a system's average over the cold runs recorded
#: in docs/notes.md; under --quick, the Building's cold run
ROUGH_SECONDS = {"compare": 400, "expert": 25, "agent": 500, "ablation": 150, "faults": 2400, "efficiency": 1800,
                 "robustness": 1800, "responses": 60, "monitoring": 150, "speedup": 10}
QUICK_SECONDS = {"compare": 90, "expert": 20, "agent": 150, "ablation": 30, "faults": 60, "efficiency": 45,
                 "robustness": 60, "responses": 30, "speedup": 5}
#: the figures of a measurement's run directory the report shows (default: all): the monitored
#: metrics of one C2 trial per system, the responses figure and AURORA's tracking
RUN_FIGURES = {"faults": ("supervision-C2.png",), "responses": ("responses.png", "tracking.png")}


def bench(out: str | Path, *, systems: str | None = None, table_names: Iterable[str] | None = None,
          seeds: int | None = None, quick: bool = False, pipelines: str | Path = "pipelines",
          cache_dir: str | None = None, executor: str | None = None, command: str | None = None,
          agents: dict[str, dict[str, Any]] | None = None,
          say: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the bench and write its report; returns the results.json document. ``agents``: the
    Central Agent backends that design each benchmark from its description, with their LLM
    params (default: the rule-based backend alone)."""
    say = say or (lambda text: print(text, file=sys.stderr, flush=True))
    out, root = Path(out), Path(pipelines)
    if not root.is_dir() or not (root / "expert").is_dir():
        raise FileNotFoundError(f"{root}: no pipelines directory with the benchmarks' files and expert/ "
                                "(run from a clone of aurora-flow, or pass --pipelines DIR)")
    names = list(table_names or tables.TABLES)
    unknown = [t for t in names if t not in tables.TABLES]
    if unknown:
        raise KeyError(f"unknown table {', '.join(map(repr, unknown))} (expected some of {', '.join(tables.TABLES)})")
    executor = executor or "process"  # scenarios and trials in parallel worker processes
    selected = catalog.select(systems, quick)
    settings = measure.Settings.for_run(quick, seeds, agents)
    counter = measure.NodeCounter()
    steps = measure.plan(selected, set(names), settings, root, out, cache_dir, executor, counter)
    say(f"aurora bench: {len(steps.steps)} measurements on {', '.join(b.key for b in selected)}; "
        f"expected about {_expected(steps.names(), out, quick) / 60:.0f} min (first run; the cache makes reruns fast)")
    started = datetime.now(UTC).isoformat(timespec="seconds")
    start = time.perf_counter()
    measurements = measure.measure(steps, out, counter, say)
    reports = _system_reports(root, measurements) if "systems" in names else {}
    built = {t: tables.build(t, selected, measurements, reports) for t in names}
    figures = _figures(built, out, measurements)
    results = {"aurora_flow_version": __version__, "command": command or "aurora_flow.bench.bench(...)",
               "started": started, "seconds": round(time.perf_counter() - start, 1), "quick": quick,
               "systems": [b.key for b in selected], "settings": asdict(settings),
               "cache": dict(counter.counts), "tables": built,
               "figures": [str(p.relative_to(out)) for p, _ in figures],
               "measurements": [m.to_dict() | {"result": None} for m in measurements.values()]}
    out.mkdir(parents=True, exist_ok=True)
    (out / RESULTS_JSON).write_text(json.dumps(results, indent=1, default=str, allow_nan=False) + "\n",
                                    encoding="utf-8")
    (out / render.REPORT_HTML).write_text(render.render(results, figures), encoding="utf-8")
    say(f"aurora bench: {out / render.REPORT_HTML} and {out / RESULTS_JSON} in {results['seconds']:.0f} s")
    return results


def _expected(names: list[str], out: Path, quick: bool) -> float:
    """Seconds the measurements took in the previous bench in ``out``, else the rough figures."""
    total = 0.0
    for name in names:
        previous = out / "measurements" / f"{name}.json"
        if previous.is_file():
            total += json.loads(previous.read_text(encoding="utf-8"))["seconds"]
            continue
        kind = name.split("-", 1)[0]
        total += (QUICK_SECONDS if quick else ROUGH_SECONDS).get(kind, ROUGH_SECONDS[kind])
    return total


def _system_reports(root: Path, measurements: dict[str, measure.Measurement]) -> dict[str, dict[str, Any] | str]:
    """Every benchmark's system report: from its compare run, else its system built alone."""
    from aurora_flow import api

    reports: dict[str, dict[str, Any] | str] = {}
    for b in catalog.BENCHMARKS:
        m = measurements.get(f"compare-{b.key}")
        if m is not None and m.result and m.result.get("system"):
            reports[b.key] = m.result["system"]
            continue
        try:
            reports[b.key] = api.system_report(b.pipeline(root))
        except Exception as exc:  # noqa: BLE001 - a system that cannot be built is a cell that says why
            reports[b.key] = f"not built: {type(exc).__name__}: {exc}".splitlines()[0]
    return reports


def _figures(built: dict[str, dict[str, Any]], out: Path, measurements: dict[str, measure.Measurement]
             ) -> list[tuple[Path, str]]:
    """(PNG, caption): the bench's own bar charts, then the runs' figures."""
    figures: list[tuple[Path, str]] = []
    own = out / "figures"
    own.mkdir(parents=True, exist_ok=True)
    charts = (("j_track", ("expert", "gain_scheduled", "rls", "aurora"), "J_track [%]"),
              ("routing", ("C1", "C2", "C3", "overall"), "accuracy over valid trials [%]"))
    for table_id, keys, ylabel in charts:
        if table_id in built:
            path = own / f"{table_id}.png"
            if plot_ours_vs_paper(built[table_id], keys, path, ylabel):
                figures.append((path, f"{built[table_id]['title']}: ours beside the paper's"))
    for name in measurements:
        shown = RUN_FIGURES.get(name.split("-", 1)[0])
        for png in sorted((out / "runs" / name).glob("*.png")):
            if shown is None or png.name in shown:
                figures.append((png, f"{name}: {png.name}"))
    return figures
