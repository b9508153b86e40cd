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


#: the paper's colours of its Figure "Tracking responses": AURORA blue, expert red, RLS-A green
RESPONSE_STYLES = {"expert": ("Expert (static)", "tab:red"), "rls": ("RLS-A", "tab:green"),
                   "aurora": ("AURORA (rule-based)", "tab:blue")}


def plot_responses(runs: Mapping[str, Any], path: Path, title: str) -> None:
    """One scenario under each method of ``runs`` ({method: ScenarioResult}): the first output
    against its reference (top) and the output error norm ‖y − y_ref‖ (bottom, log axis), so
    the reader sees how each method recovers after the perturbation."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, (ax_y, ax_e) = plt.subplots(2, 1, figsize=(7.5, 5.0), sharex=True, layout="constrained")
    first = next(iter(runs.values()))
    ax_y.plot(first.t, first.Y_ref[:, 0], color="black", ls=(0, (4, 2)), lw=1.0, label="reference")
    errors = {m: np.linalg.norm(sc.Y - sc.Y_ref, axis=1) for m, sc in runs.items()}
    finite = [e[np.isfinite(e)] for e in errors.values()]
    floor = 1e-6 * max((float(e.max()) for e in finite if e.size), default=1.0)
    # methods that coincide stay visible: solid, dashed, dotted
    for (method, sc), dash in zip(runs.items(), ("-", (0, (5, 3)), (0, (1, 2)))):
        label, color = RESPONSE_STYLES.get(method, (method, None))
        text = f"{label}: J = {sc.j_track:.3g} %" + ("" if sc.stable else " (unstable)")
        ax_y.plot(sc.t, sc.Y[:, 0], lw=1.3, ls=dash, color=color, label=text)
        ax_e.plot(sc.t, np.maximum(errors[method], floor), lw=1.0, ls=dash, color=color)
    ax_y.set_ylabel("output 1", fontsize=8)
    ax_e.set_ylabel("‖y − y_ref‖", fontsize=8)
    ax_e.set_yscale("log")
    ax_e.set_xlabel("time [s]", fontsize=8)
    for ax in (ax_y, ax_e):
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    ax_y.legend(fontsize=7, loc="best")
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=100)
    plt.close(fig)
