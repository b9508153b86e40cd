"""The pieces of aurora-flow's self-contained HTML pages (``aurora run``'s report.html and
``aurora bench``'s report.html): one style sheet, a click-to-sort script, tables, inline figures.

Written with the standard library's :func:`html.escape` rather than a template engine: a page
is a handful of tables, and every value that reaches one is escaped at one place (:func:`cell`).
Nothing is fetched: figures are inlined as base64 PNG, so a page reads offline.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

STYLE = """
body{font:14px/1.45 system-ui,sans-serif;margin:2em auto;max-width:1200px;padding:0 1em;color:#222}
h1{font-size:1.6em;margin-bottom:.2em}h2{border-bottom:1px solid #ddd;padding-bottom:.2em;margin-top:1.8em}
table{border-collapse:collapse;margin:.6em 0;font-size:13px}th,td{border:1px solid #ddd;padding:3px 8px;text-align:left;
vertical-align:top}th{background:#f4f4f4;cursor:pointer}td.num{text-align:right;font-variant-numeric:tabular-nums}
.pass{color:#176b2c;font-weight:600}.fail{color:#b00020;font-weight:600}.muted{color:#777}
img{max-width:100%;border:1px solid #eee}pre{background:#f7f7f7;padding:.8em;overflow:auto;font-size:12px}
nav a{margin-right:1em}
"""

SORTER = """
document.querySelectorAll('table').forEach(t=>t.querySelectorAll('th').forEach((h,i)=>h.addEventListener('click',()=>{
const b=t.tBodies[0],rows=[...b.rows],dir=h.dataset.dir=h.dataset.dir==='asc'?'desc':'asc';
const key=r=>{const v=r.cells[i].dataset.sort??r.cells[i].textContent;const n=parseFloat(v);return isNaN(n)?v:n};
rows.sort((x,y)=>{const a=key(x),c=key(y);return (a>c?1:a<c?-1:0)*(dir==='asc'?1:-1)});
rows.forEach(r=>b.appendChild(r))})));
"""


def page(title: str, heading: str, subtitle: str, sections: Sequence[tuple[str, str, str]]) -> str:
    """A whole page: ``title`` in the browser's tab, ``heading`` above ``subtitle`` (HTML), then
    ``sections`` — (anchor, heading, HTML body) — linked from a navigation bar."""
    nav = " ".join(f'<a href="#{anchor}">{cell(heading)}</a>' for anchor, heading, _ in sections)
    body = "\n".join(f'<h2 id="{anchor}">{cell(heading)}</h2>\n{content}' for anchor, heading, content in sections)
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{cell(title)}</title><style>{STYLE}</style></head><body>\n"
            f"<h1>{cell(heading)}</h1><p class=\"muted\">{subtitle}</p><nav>{nav}</nav>\n{body}\n"
            f"<script>{SORTER}</script></body></html>\n")


def table(columns: Sequence[str], rows: Iterable[Sequence[Any]], raw: Sequence[int] = (),
          table_id: str | None = None) -> str:
    """An HTML table; cells are escaped except the columns in ``raw`` (already HTML)."""
    head = "".join(f"<th>{cell(c)}</th>" for c in columns)
    body = []
    for row in rows:
        cells = []
        for i, value in enumerate(row):
            text = str(value) if i in raw else cell(value)
            numeric = isinstance(value, str) and is_number(value)
            cells.append(f'<td class="num">{text}</td>' if numeric else f"<td>{text}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    ident = f' id="{cell(table_id)}"' if table_id else ""
    return f"<table{ident}><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def figure(path: Path, caption: str | None = None) -> str:
    """``path`` (a PNG) inlined as base64, with ``caption`` (default: the file name)."""
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (f'<figure><img alt="{cell(path.stem)}" src="data:image/png;base64,{data}">'
            f"<figcaption class=\"muted\">{cell(caption or path.name)}</figcaption></figure>")


def cell(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        value = ", ".join(map(str, value))
    return html.escape("" if value is None else str(value))


def number(value: Any) -> str:
    """4 significant digits, as the CLI prints; "—" when absent."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, (int, float)):
        return f"{value:.4g}" if math.isfinite(value) else str(value)
    return str(value)


def is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def mark(value: Any) -> str:
    if value is None:
        return '<span class="muted">—</span>'
    return '<span class="pass">yes</span>' if value else '<span class="fail">no</span>'
