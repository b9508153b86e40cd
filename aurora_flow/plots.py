"""Figures written by ``aurora run`` (matplotlib, Agg backend, imported only when plotting)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any


def plot_tracking(scenarios: Sequence[Any], path: Path, title: str = "") -> None:
    """Outputs vs reference for each scenario (one panel per scenario, every output)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(scenarios)
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.4 * n + 0.6), sharex=True, squeeze=False)
    for ax, sc in zip(axes[:, 0], scenarios):
        for j in range(sc.Y.shape[1]):
            line, = ax.plot(sc.t, sc.Y[:, j], lw=1.2, label=f"y{j}")
            ax.plot(sc.t, sc.Y_ref[:, j], lw=0.9, ls="--", color=line.get_color())
        score = f"{sc.j_track:.2f} %" if sc.stable else "unstable"
        ax.set_title(f"{sc.name}: J_track = {score}", fontsize=9)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=7, ncol=min(6, scenarios[0].Y.shape[1]), loc="lower right")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
