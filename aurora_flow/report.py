"""The HTML run report: ``DIR/report.html`` from ``DIR/run.json`` and the figures beside it.

One self-contained page (figures inline as base64 PNG, styles and the table sorter inline, no
network): the verdict and the failed checks first, then the scenarios, the figures, every
check of every stage, the Central Agent's decisions with their rationale, the nodes with their
status, time and cache state, and the pipeline itself. It is a pure function of the run
directory, so ``aurora report DIR`` rebuilds it at any time.

The page's pieces (style, sorter, tables, inline figures) are :mod:`aurora_flow.htmlpage`'s.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from aurora_flow.htmlpage import cell as _cell
from aurora_flow.htmlpage import figure, page
from aurora_flow.htmlpage import mark as _mark
from aurora_flow.htmlpage import number as _number
from aurora_flow.htmlpage import table as _table
from aurora_flow.verdict import STAGES, passed_summary

REPORT_HTML = "report.html"
RUN_JSON = "run.json"

#: figures in the order a reader wants them, then any other PNG of the run directory
FIGURE_ORDER = ("tracking.png", "supervision.png")


def write_report(directory: str | Path) -> Path:
    """Write ``directory/report.html`` from the run.json and the figures in ``directory``."""
    directory = Path(directory)
    source = directory / RUN_JSON
    if not source.is_file():
        raise FileNotFoundError(f"{source}: no run.json (run `aurora run FILE --out {directory}` first)")
    record = json.loads(source.read_text(encoding="utf-8"))
    path = directory / REPORT_HTML
    path.write_text(render(record, figures(directory)), encoding="utf-8")
    return path


def figures(directory: Path) -> list[Path]:
    """The run's PNG figures, the tracking and supervision figures first."""
    pngs = sorted(directory.glob("*.png"))
    return sorted(pngs, key=lambda p: (FIGURE_ORDER.index(p.name) if p.name in FIGURE_ORDER else len(FIGURE_ORDER)))


def render(record: Mapping[str, Any], figure_paths: Sequence[Path] = ()) -> str:
    """The report page of one run record (run.json) with ``figure_paths`` inlined."""
    name = record["pipeline"]["name"]
    sections = [
        ("verdict", "Verdict", _verdict(record.get("verdict"), record)),
        ("scenarios", "Scenarios", _scenarios(record.get("evaluation") or {})),
        ("figures", "Figures", _figures(figure_paths)),
        ("checks", "Checks", _checks(record)),
        ("decisions", "Decisions", _decisions(record.get("decisions") or [])),
        ("nodes", "Nodes", _nodes(record.get("nodes") or [])),
    ]
    if record.get("design_loop"):
        sections.append(("design-loop", "Design loop", _design_loop(record["design_loop"])))
    sections.append(("pipeline", "Pipeline", _pipeline(record["pipeline"])))
    system = record.get("system") or {}
    subtitle = (f"system {_cell(system.get('name', '?'))} · N = {_cell(system.get('n_states', '?'))} · "
                f"run status {_cell(record.get('status'))} in {_number(record.get('seconds'))} s · "
                f"aurora-flow {_cell(record.get('aurora_flow_version'))}")
    return page(f"aurora run: {name}", name, subtitle, sections)


# --------------------------------------------------------------------------- sections


def _verdict(judged: Mapping[str, Any] | None, record: Mapping[str, Any]) -> str:
    if judged is None:
        return "<p class=\"muted\">no verdict (the run did not evaluate)</p>"
    head = (f'<p class="pass">passed: {_cell(passed_summary(judged))}</p>' if judged["passed"] else
            f'<p class="fail">FAILED: {_cell("; ".join(judged["reasons"]))}</p>')
    criteria = _table(("criterion", "met"), [(k, _mark(v)) for k, v in judged["criteria"].items()], raw=(1,))
    parts = [head, criteria]
    for title, entries in (("Failed checks", judged["failed_checks"]),
                           ("Failed checks accepted on purpose (enforce: false in the pipeline)", judged["accepted"])):
        if entries:
            parts.append(f"<h3>{title}</h3>")
            parts.append(_table(("stage", "check", "value", "required", "meaning"),
                                [(c["stage"], c["name"], _number(c["value"]),
                                  f"{c['comparison']} {_number(c['threshold'])}", c["meaning"]) for c in entries]))
    failed = [n for n in record.get("nodes") or [] if n.get("status") == "failed"]
    if failed:
        parts.append("<h3>Failed nodes</h3>")
        parts.append(_table(("node", "error"), [(n["id"], (n.get("error") or "").split("\n", 1)[0]) for n in failed]))
    return "\n".join(parts)


def _scenarios(evaluation: Mapping[str, Any]) -> str:
    scenarios = evaluation.get("scenarios") or []
    if not scenarios:
        return "<p class=\"muted\">no scenario was evaluated</p>"
    star = any("j_star" in sc for sc in scenarios)
    columns = ["scenario", "perturbation", "J_track [%]", "kind", "stable", "input limits kept",
               "saturated share", "t_trans [s]"] + (["J* [%]", "J/J*"] if star else [])
    rows = []
    for sc in scenarios:
        row = [sc["name"], perturbation_text(sc.get("perturbation") or {}), _number(sc["j_track"]),
               "relative to open loop" if sc.get("j_track_kind") == "relative_to_open_loop" else "paper",
               _mark(sc.get("stable")), _mark(not sc.get("input_constraint_violation", False)),
               _number(sc.get("saturation_fraction")), _number(sc.get("t_trans"))]
        if star:
            row += [_number(sc.get("j_star")), _number(sc.get("j_ratio"))]
        rows.append(row)
    mean = evaluation.get("j_track_mean")
    summary = f"<p>mean J_track = {_number(mean)} %" + (
        f", J* mean = {_number(evaluation.get('j_star_mean'))} %, J/J* = {_number(evaluation.get('j_ratio'))}"
        if star else "") + "</p>"
    return summary + _table(columns, rows, raw=(4, 5))


def _figures(paths: Sequence[Path]) -> str:
    if not paths:
        return "<p class=\"muted\">no figures (evaluation.plot is off, or nothing was evaluated)</p>"
    return "\n".join(figure(path) for path in paths)


def _checks(record: Mapping[str, Any]) -> str:
    parts = []
    for stage, key, _ in STAGES:
        checks = (record.get(stage) or {}).get(key) or []
        if not checks:
            continue
        parts.append(f"<h3>{stage}</h3>")
        rows = [(c["name"], _number(c.get("value")), f"{c.get('comparison', '')} {_number(c.get('threshold'))}",
                 _mark(c.get("passed")), c.get("detail") or "") for c in checks]
        parts.append(_table(("check", "value", "required", "passed", "detail"), rows, raw=(3,)))
    return "\n".join(parts) or "<p class=\"muted\">no stage reported checks</p>"


def _decisions(decisions: Sequence[Mapping[str, Any]]) -> str:
    if not decisions:
        return "<p class=\"muted\">every choice was given in the pipeline file</p>"
    return _table(("question", "choice", "rationale"),
                  [(d["question"], d["choice"], d["rationale"]) for d in decisions])


def _nodes(nodes: Sequence[Mapping[str, Any]]) -> str:
    rows = [(n["id"], n.get("plugin") or "—", n["status"] + (" (early cut-off)" if n.get("early_cutoff") else ""),
             _number(n.get("seconds")), (n.get("fingerprint") or "")[:12]) for n in nodes]
    total = sum(n.get("seconds") or 0.0 for n in nodes)
    cached = sum(n["status"] == "cached" for n in nodes)
    return (f"<p>{len(nodes)} nodes, {cached} from the cache, {_number(total)} s of node time</p>"
            + _table(("node", "plugin", "status", "seconds", "fingerprint"), rows))


def _design_loop(loop: Mapping[str, Any]) -> str:
    rows = []
    for step in loop.get("iterations") or []:
        change = step.get("change")
        what = "initial design" if step.get("iteration") == 0 else (
            "stop" if change is None else f"{change['node']}.{change['parameter']} {change['from']} → {change['to']}")
        rows.append((step.get("iteration"), what, _number(step.get("j_track")), step.get("diagnosis", ""),
                     "kept" if step.get("accepted") else ("—" if change is None else "rejected")))
    return (f"<p>J {_number(loop.get('j0'))} % → {_number(loop.get('j_final'))} %, "
            f"η = {_number(loop.get('eta_final'))}, k90 = {_cell(loop.get('k90'))}</p>"
            + _table(("iteration", "change", "J_track [%]", "diagnosis", "outcome"), rows))


def _pipeline(pipeline: Mapping[str, Any]) -> str:
    spec = json.dumps(pipeline.get("spec"), indent=2, default=str)
    return (f"<p>file: <code>{_cell(pipeline.get('file') or '(in memory)')}</code></p>"
            f"<details><summary>the validated pipeline (every default filled in)</summary><pre>{_cell(spec)}</pre>"
            "</details>")


def perturbation_text(perturbation: Mapping[str, Any]) -> str:
    """A scenario's perturbation as people read it: ``conductivity ×0.8``, ``mass ×1.2 at 15 s``,
    ``mass ×1.2 from 15 s over 10 s``, or "nominal"."""
    text = ", ".join(f"{k} ×{v:g}" if isinstance(v, (int, float)) else f"{k}: {v}"
                     for k, v in perturbation.items() if k not in ("at", "ramp")) or "nominal"
    at, ramp = perturbation.get("at"), perturbation.get("ramp")
    if at is not None:
        text += f" from {at:g} s over {ramp:g} s" if ramp else f" at {at:g} s"
    return text
