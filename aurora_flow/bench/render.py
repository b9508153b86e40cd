"""``aurora bench``'s report.html: one self-contained page (figures inline, click-to-sort
tables, no network) from results.json and the figures beside it.

Every table has an anchor (``#table-<id>``); each measured column is followed by the paper's
column, whose cells also give the relative difference of ours; a cell without a number says
why. The commands that produced each table and the cache's reuse are listed, so a reader can
rerun any cell.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from aurora_flow.htmlpage import cell, figure, number, page, table

REPORT_HTML = "report.html"


def render(results: Mapping[str, Any], figures: Sequence[tuple[Path, str]]) -> str:
    """The page of ``results`` (results.json) with ``figures`` — (PNG path, caption) — inlined."""
    sections = [("summary", "Summary", _summary(results))]
    for table_id, tab in results["tables"].items():
        sections.append((f"table-{table_id}", tab["title"], _table(tab)))
    sections.append(("figures", "Figures", "\n".join(figure(p, c) for p, c in figures)
                     or '<p class="muted">no figures</p>'))
    sections.append(("measurements", "Measurements", _measurements(results["measurements"])))
    subtitle = (f"aurora-flow {cell(results['aurora_flow_version'])} · {cell(results['started'])} · "
                f"{number(results['seconds'])} s · {'--quick' if results['quick'] else 'full protocol'} · "
                f"systems: {cell(', '.join(results['systems']))}")
    return page("aurora bench", "AURORA, reproduced: the paper's tables beside this implementation's", subtitle,
                sections)


def _summary(results: Mapping[str, Any]) -> str:
    cache = results["cache"]
    reused = cache.get("cached", 0)
    total = reused + cache.get("executed", 0)
    parts = [f"<p><code>{cell(results['command'])}</code></p>",
             f"<p>{total} graph nodes: {cache.get('executed', 0)} executed, {reused} served from the cache"
             + (f" ({100.0 * reused / total:.0f} % reused)" if total else "") + ".</p>",
             ("<p>Each measured column is followed by the paper's; a paper cell gives the relative difference "
             "of ours to it in parentheses. Intervals are 95 % percentile bootstrap (B = 1000). The readings of "
             "the paper this implementation relies on are in docs/readings.md; what the numbers mean and how "
             "they were obtained is in each table's notes.</p>")]
    failed = [m for m in results["measurements"] if m.get("error")]
    if failed:
        parts.append('<p class="fail">failed measurements: '
                     + cell("; ".join(f"{m['name']}: {m['error']}" for m in failed)) + "</p>")
    return "\n".join(parts)


def _table(tab: Mapping[str, Any]) -> str:
    heads: list[str] = []
    for col in tab["columns"]:
        heads.append(col["label"])
        if col["paper"]:
            heads.append(f"{col['label']} (paper)")
    rows = []
    for row in tab["rows"]:
        cells: list[str] = []
        for col in tab["columns"]:
            value = row.get(col["key"])
            if col["paper"]:
                cells.extend(_measured(value))
            else:
                cells.append(cell(number(value) if isinstance(value, (int, float)) else value))
        if "note" in row and not any(isinstance(row.get(c["key"]), dict) for c in tab["columns"]):
            cells[1:] = [f'<span class="muted">{cell(row["note"])}</span>'] + [""] * (len(heads) - 2)
        rows.append(cells)
    notes = "".join(f"<li>{cell(n)}</li>" for n in tab.get("notes", []))
    commands = "".join(f"<li><code>{cell(c)}</code></li>" for c in tab.get("commands", []))
    return (table(heads, rows, raw=range(len(heads)), table_id=tab["id"])
            + (f"<ul class=\"muted\">{notes}</ul>" if notes else "")
            + (f"<details><summary>commands</summary><ul>{commands}</ul></details>" if commands else ""))


def _measured(value: Any) -> list[str]:
    """[ours, paper] HTML of a measured cell."""
    if not isinstance(value, Mapping):
        return [cell(value), ""]
    ours = value.get("ours")
    if ours is None:
        text = f'<span class="muted">{cell(value.get("note") or "—")}</span>'
    else:
        text = cell(number(ours))
        if value.get("ci"):
            lo, hi = value["ci"]
            text += f' <span class="muted">[{cell(number(lo))}, {cell(number(hi))}]</span>'
        if value.get("stable") is False:
            text += ' <span class="fail">✗</span>'
        elif value.get("stable") is True:
            text += ' <span class="pass">✓</span>'
        if value.get("note"):
            text += f' <span class="muted">({cell(value["note"])})</span>'
    paper = value.get("paper")
    ptext = "—" if paper is None else cell(number(paper))
    if value.get("diff") is not None and abs(value["diff"]) >= 0.0005:
        ptext += f' <span class="muted">({value["diff"]:+.0%})</span>'
    return [text, ptext]


def _measurements(measurements: Sequence[Mapping[str, Any]]) -> str:
    rows = [(m["name"], f"<code>{cell(m['command'])}</code>", number(m["seconds"]),
             cell(", ".join(f"{v} {k}" for k, v in sorted((m.get("nodes") or {}).items())) or "—"),
             f'<span class="fail">{cell(m["error"])}</span>' if m.get("error") else '<span class="pass">ok</span>')
            for m in measurements]
    return table(("measurement", "command", "seconds", "nodes", "status"), rows, raw=(1, 3, 4))
