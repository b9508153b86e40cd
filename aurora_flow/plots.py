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


def plot_supervision(scenarios: Sequence[Any], path: Path, title: str = "") -> None:
    """The four monitored metrics (ē_w, ρ̄_w, s̄_w, ρ̂_w) per window for each supervised scenario,
    with the triggers (red dashed) and deployments (green) marked; τ on the ē_w panel."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = (("e_bar", "ē_w"), ("rho_bar", "ρ̄_w"), ("s_bar", "s̄_w"), ("rho_hat", "ρ̂_w"))
    n = len(scenarios)
    fig, axes = plt.subplots(4, n, figsize=(4.2 * n + 0.6, 7.5), sharex="col", squeeze=False)
    for j, sc in enumerate(scenarios):
        s = sc.series
        t = [k * s["Ts"] for k in s["step"]]
        for i, (key, label) in enumerate(names):
            ax = axes[i, j]
            ax.plot(t, [float("nan") if v is None else v for v in s[key]], lw=1.1)
            for tt in sc.triggers:
                ax.axvline(tt, color="tab:red", ls="--", lw=0.8)
            for tt in sc.deployments:
                ax.axvline(tt, color="tab:green", lw=0.8)
            if key == "e_bar" and s.get("tau"):
                ax.axhline(s["tau"], color="gray", ls=":", lw=0.8)
            ax.set_ylabel(label, fontsize=8)
            ax.grid(alpha=0.3)
        axes[0, j].set_title(sc.name, fontsize=9)
        axes[-1, j].set_xlabel("time [s]")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
