"""``aurora bench``'s own figures: a table's measured cells beside the paper's as grouped bars
(matplotlib, Agg backend, imported only when plotting). The runs' figures (tracking, the
monitored metrics of a fault trial, the efficiency and robustness curves) are the commands' own.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any


def plot_ours_vs_paper(table: Mapping[str, Any], keys: Sequence[str], path: Path, ylabel: str) -> bool:
    """One panel per row of ``table`` (its first column names it), a pair of bars per column
    in ``keys``: ours (solid, with its 95 % interval) and the paper's (hatched). Returns False,
    writing nothing, when no cell of those columns has a number of ours."""
    rows = [r for r in table["rows"] if any(_num((r.get(k) or {}).get("ours")) is not None for k in keys)]
    if not rows:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = {c["key"]: c["label"] for c in table["columns"]}
    name = table["columns"][0]["key"]
    fig, axes = plt.subplots(1, len(rows), figsize=(1.2 + 2.6 * len(rows) * max(1, len(keys) / 3), 3.4),
                             squeeze=False, layout="constrained")
    for ax, row in zip(axes[0], rows):
        for i, key in enumerate(keys):
            c = row.get(key) or {}
            ours, paper = _num(c.get("ours")), _num(c.get("paper"))
            if ours is not None:
                err = None
                if c.get("ci"):
                    lo, hi = c["ci"]
                    err = [[max(ours - lo, 0.0)], [max(hi - ours, 0.0)]]
                ax.bar(i - 0.2, ours, 0.4, color="tab:blue", yerr=err, capsize=3,
                       label="this implementation" if i == 0 else None)
            if paper is not None:
                ax.bar(i + 0.2, paper, 0.4, color="white", edgecolor="tab:gray", hatch="///",
                       label="paper" if i == 0 else None)
        ax.set_xticks(range(len(keys)), [labels.get(k, k) for k in keys], fontsize=7, rotation=20)
        ax.set_title(str(row[name]), fontsize=9)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3, axis="y")
    axes[0][0].set_ylabel(ylabel, fontsize=8)
    handles, names = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside lower center", ncol=2, fontsize=7, frameon=False)
    fig.suptitle(table["title"], fontsize=10)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def _num(value: Any) -> float | None:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) \
        and math.isfinite(value) else None
