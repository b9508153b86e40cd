"""Figures written by ``aurora run`` (matplotlib, Agg backend, imported only when plotting).

The tracking figure is a grid with one cell per scenario, nominal scenarios first. A cell shows
the outputs against their reference (labelled, drawn over the outputs), the scored window
t ≥ t_trans shaded (the transient J_track excludes), and the inputs with their actuator limits
and saturated samples marked. When the action ends long before the horizon, the time axis is
zoomed to it (:func:`zoom_end`) and a third panel shows the whole horizon. A mid-run parameter
change is marked where it arrives (its ramp shaded) on every panel. Channel names and
units come from the system's metadata; outputs that are declared rates of others are not drawn
(their angle's curve says the same).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from aurora_flow.report import perturbation_text

#: at most this many outputs / inputs per panel (the first ones; the legend says so)
MAX_CHANNELS = 8
#: scenario cells per row of the grid
MAX_COLUMNS = 4
#: zoom only when the action ends before this fraction of the horizon
ZOOM_FRACTION = 0.6
#: settling is judged on a moving average over 1/SMOOTHING of the run (noise averages out)
SMOOTHING = 100
SCORED_SHADE, ZOOM_SHADE, REFERENCE_DASH, CHANGE_COLOR = "0.93", "tab:blue", (0, (4, 2)), "tab:orange"


def zoom_end(t: np.ndarray, curves: Sequence[np.ndarray], band: float = 0.05) -> float:
    """Where the action ends: the latest settling time over ``curves`` (the last time a channel
    is farther from its final value, the median of its last tenth, than ``band`` of the largest
    range among its curve's channels: the scale its panel is drawn at), padded by a quarter; the
    horizon when that is late in the run.

    A settling time of the curves averaged over a hundredth of the run, not total variation:
    measurement noise moves a curve everywhere but its average stays inside the band, while a
    periodic reference never settles and is never zoomed."""
    horizon = float(t[-1]) if t.size else 0.0
    settle = float(t[0]) if t.size else 0.0
    tail = max(1, t.size // 10)
    width = max(1, t.size // SMOOTHING)
    kernel = np.ones(width) / width
    for curve in curves:
        c = np.asarray(curve, dtype=float).reshape(t.size, -1)
        padded = np.pad(c, ((width // 2, width - 1 - width // 2), (0, 0)), mode="edge")
        c = np.column_stack([np.convolve(col, kernel, mode="valid") for col in padded.T])
        span = float(np.max(np.ptp(c, axis=0))) if c.size else 0.0
        final = np.median(c[-tail:], axis=0)
        outside = np.abs(c - final) > band * (span if span > 0 else np.inf)
        rows = np.flatnonzero(np.any(outside, axis=1))
        if rows.size:
            settle = max(settle, float(t[rows[-1]]))
    end = t[0] + 1.25 * (settle - t[0])
    return horizon if end >= ZOOM_FRACTION * horizon else float(end)


def _label(names: Sequence[str], units: Sequence[str], i: int, prefix: str) -> str:
    name = names[i] if i < len(names) else f"{prefix}{i}"
    unit = units[i] if i < len(units) and units[i] else ""
    return f"{name} [{unit}]" if unit else name


def _axis_label(kind: str, units: Sequence[str], shown: Sequence[int]) -> str:
    common = {units[i] for i in shown if i < len(units)}
    return f"{kind} [{common.pop()}]" if len(common) == 1 and "" not in common and len(units) else kind


def _score_text(sc: Any, record: Mapping[str, Any]) -> str:
    if not sc.stable:
        return "unstable"
    if not (isinstance(sc.j_track, float) and math.isfinite(sc.j_track)):
        return "J_track undefined"
    kind = " of open loop" if record.get("j_track_kind") == "relative_to_open_loop" else ""
    return f"J_track = {sc.j_track:.4g} %{kind}"


def _shown_outputs(system: Mapping[str, Any], p: int) -> list[int]:
    rates = {int(i) for i, _ in system.get("output_rates") or ()}
    return [i for i in range(p) if i not in rates][:MAX_CHANNELS]


@dataclass(frozen=True)
class _Layout:
    """What every cell of one tracking figure shares."""

    shown_y: list[int]
    shown_u: list[int]
    limits: Sequence[Sequence[float]] | None
    end: float
    zoomed: bool
    colors: Sequence[str]


def plot_tracking(scenarios: Sequence[Any], path: Path, *, records: Mapping[str, Mapping[str, Any]] | None = None,
                  system: Mapping[str, Any] | None = None, title: str = "") -> None:
    """The tracking figure (module docstring) of the evaluated ``scenarios``; ``records`` are
    their run.json entries by name (t_trans, perturbation), ``system`` the run.json system
    report (channel names, units, limits, rate outputs)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    records, system = records or {}, system or {}
    ordered = sorted(scenarios, key=lambda sc: bool((records.get(sc.name) or {}).get("perturbation")))
    p, m = ordered[0].Y.shape[1], ordered[0].U.shape[1]
    shown_y, shown_u = _shown_outputs(system, p), list(range(min(m, MAX_CHANNELS)))
    end = max(zoom_end(sc.t, (sc.Y[:, shown_y], sc.Y_ref[:, shown_y], sc.U)) for sc in ordered)
    for sc in ordered:  # a mid-run change stays in view, with a quarter of what follows it
        if getattr(sc, "change", None):
            end = max(end, sc.change[1] + 0.25 * (float(sc.t[-1]) - sc.change[1]))
    layout = _Layout(shown_y, shown_u, system.get("input_limits"), end,
                     end < max(float(sc.t[-1]) for sc in ordered), plt.rcParams["axes.prop_cycle"].by_key()["color"])

    ncols = min(MAX_COLUMNS, len(ordered))
    nrows = math.ceil(len(ordered) / ncols)
    ratios = [3.0, 1.4] + ([1.0] if layout.zoomed else [])
    fig = plt.figure(figsize=(max(9.0, 4.3 * ncols), (sum(ratios) * 0.95 + 0.7) * nrows + 0.9), layout="constrained")
    cells = fig.subfigures(nrows, ncols, squeeze=False)
    saturated = False
    for k, sc in enumerate(ordered):
        axes = cells[k // ncols, k % ncols].subplots(len(ratios), 1, gridspec_kw={"height_ratios": ratios})
        saturated |= _draw_cell(axes, sc, records.get(sc.name) or {}, system, layout)
    hidden_y, hidden_u = p - len(shown_y), m - len(shown_u)
    note = (f"; {hidden_y} rate or further outputs not drawn" if hidden_y else "") + (
        f"; {hidden_u} further inputs not drawn" if hidden_u else "")
    handles = _legend_handles(system, layout, saturated)
    fig.legend(handles=handles, loc="outside lower center", ncol=min(6, len(handles)), fontsize=7, frameon=False)
    fig.suptitle(f"{title}: outputs (top) against the reference, inputs (below); legend: output | input "
                 f"of each colour{note}", fontsize=10)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _draw_cell(axes: Sequence[Any], sc: Any, record: Mapping[str, Any], system: Mapping[str, Any],
               layout: _Layout) -> bool:
    """One scenario's panels: outputs and reference, inputs and limits, the whole run when
    zoomed. Returns whether an input sat at a limit."""
    ax_y, ax_u = axes[0], axes[1]
    t_trans = record.get("t_trans")
    for ax in axes:
        if isinstance(t_trans, (int, float)):
            ax.axvspan(t_trans, sc.t[-1], color=SCORED_SHADE, zorder=0)
        ax.set_xlim(sc.t[0], layout.end)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    for ax in axes:
        mark_change(ax, getattr(sc, "change", None))
    colors = layout.colors
    for n, i in enumerate(layout.shown_y):
        ax_y.plot(sc.t, sc.Y[:, i], lw=1.3, color=colors[n % len(colors)])
        ax_y.plot(sc.t, sc.Y_ref[:, i], lw=1.0, ls=REFERENCE_DASH, color="black", alpha=0.75, zorder=3)
    ax_y.set_ylabel(_axis_label("output", system.get("output_units") or (), layout.shown_y), fontsize=8)
    perturbed = record.get("perturbation")
    condition = f" ({perturbation_text(perturbed)})" if perturbed else ""
    ax_y.set_title(f"{sc.name}{condition}\n{_score_text(sc, record)}", fontsize=9,
                   color="black" if sc.stable else "tab:red")
    saturated = False
    for n, j in enumerate(layout.shown_u):
        ax_u.plot(sc.t, sc.U[:, j], lw=1.0, color=colors[n % len(colors)])
        if layout.limits:
            lo, hi = layout.limits[j]
            width = max(hi - lo, 1e-300)
            at_limit = (np.abs(sc.U[:, j] - hi) < 1e-9 * width) | (np.abs(sc.U[:, j] - lo) < 1e-9 * width)
            if np.any(at_limit):
                saturated = True
                ax_u.plot(sc.t[at_limit], sc.U[at_limit, j], ls="none", marker="|", ms=5, color="tab:red")
    if layout.limits:
        _draw_limits(ax_u, sc.U[:, layout.shown_u], sorted({v for j in layout.shown_u for v in layout.limits[j]}))
    ax_u.set_ylabel(_axis_label("input", system.get("input_units") or (), layout.shown_u), fontsize=8)
    if layout.zoomed:
        ax_full = axes[2]
        for n, i in enumerate(layout.shown_y):
            ax_full.plot(sc.t, sc.Y[:, i], lw=0.8, color=colors[n % len(colors)])
        ax_full.axvspan(sc.t[0], layout.end, color=ZOOM_SHADE, alpha=0.12)
        ax_full.set_xlim(sc.t[0], sc.t[-1])
        ax_full.set_ylabel("whole run", fontsize=8)
    axes[-1].set_xlabel("time [s]", fontsize=8)
    return saturated


def _draw_limits(ax: Any, U: np.ndarray, limits: Sequence[float]) -> None:
    """Dotted lines at the limits that lie within one data range of the inputs drawn; a limit
    farther off would squash the inputs to a flat line (TIAGo: a ±2000 N torso beside arm
    torques of a few N·m), so it is written in the corner instead."""
    lo, hi = float(np.nanmin(U)), float(np.nanmax(U))
    span = max(hi - lo, 1e-12 * max(abs(lo), abs(hi), 1.0))
    near = [v for v in limits if lo - span <= v <= hi + span]
    for value in near:
        ax.axhline(value, color="tab:red", lw=0.8, ls=":")
    far = [v for v in limits if v not in near]
    if far:
        ax.set_ylim(min([lo - 0.1 * span, *near]), max([hi + 0.1 * span, *near]))
        ax.text(0.99, 0.04, f"{len(far)} limit(s) off scale, up to {max(abs(v) for v in far):.3g}",
                transform=ax.transAxes, ha="right", va="bottom", fontsize=6, color="tab:red", clip_on=True)


def _legend_handles(system: Mapping[str, Any], layout: _Layout, saturated: bool) -> list[Any]:
    """One entry per colour (output | input of that index), then the reference, the shadings,
    the limits and the saturation marks that the figure shows."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    out_names, out_units = system.get("output_names") or (), system.get("output_units") or ()
    in_names, in_units = system.get("input_names") or (), system.get("input_units") or ()
    colors, shown_u = layout.colors, layout.shown_u
    handles: list[Any] = []
    for n, i in enumerate(layout.shown_y):
        label = _label(out_names, out_units, i, "y")
        if n < len(shown_u):
            label += " | " + _label(in_names, in_units, shown_u[n], "u")
        handles.append(Line2D([], [], color=colors[n % len(colors)], lw=1.3, label=label))
    handles += [Line2D([], [], color=colors[n % len(colors)], lw=1.0, label=_label(in_names, in_units, j, "u"))
                for n, j in enumerate(shown_u) if n >= len(layout.shown_y)]
    handles += [Line2D([], [], color="black", ls=REFERENCE_DASH, lw=1.0, label="reference"),
                Patch(color=SCORED_SHADE, label="scored window (t ≥ t_trans)")]
    if layout.limits:
        handles.append(Line2D([], [], color="tab:red", ls=":", lw=0.8, label="input limits"))
    if saturated:
        handles.append(Line2D([], [], color="tab:red", ls="none", marker="|", label="saturated"))
    if layout.zoomed:
        handles.append(Patch(color=ZOOM_SHADE, alpha=0.15, label="zoomed interval"))
    return handles


def mark_change(ax: Any, change: tuple[float, float] | None) -> None:
    """A mid-run parameter change on a time axis: a line at its arrival, its ramp shaded."""
    if change is None:
        return
    start, end = change
    ax.axvline(start, color=CHANGE_COLOR, lw=1.0, zorder=1)
    if end > start:
        ax.axvspan(start, end, color=CHANGE_COLOR, alpha=0.12, zorder=0)


def plot_supervision(scenarios: Sequence[Any], path: Path, title: str = "") -> None:
    """The four monitored metrics (ē_w, ρ̄_w, s̄_w, ρ̂_w) per window for each supervised scenario:
    τ on the ē_w panel, each trigger (red dashed; its diagnosis written on the ē_w panel unless it
    repeats the previous one) and each deployment of a response (green; the design it brought
    written on the ρ̄_w panel)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    names = (("e_bar", "ē_w (tracking error)"), ("rho_bar", "ρ̄_w (ROM residual)"),
             ("s_bar", "s̄_w (saturation index)"), ("rho_hat", "ρ̂_w (closed-loop radius)"))
    n = len(scenarios)
    fig, axes = plt.subplots(4, n, figsize=(max(6.5, 4.4 * n + 0.6), 7.8), sharex="col", squeeze=False,
                             layout="constrained")
    for j, sc in enumerate(scenarios):
        s = sc.series
        t = [k * s["Ts"] for k in s["step"]]
        for i, (key, label) in enumerate(names):
            ax = axes[i, j]
            mark_change(ax, getattr(sc, "change", None))
            values = [float("nan") if v is None else v for v in s[key]]
            ax.plot(t, values, lw=1.1)
            if key == "rho_hat" and values and not np.isfinite(values).any():
                ax.text(0.5, 0.5, "not estimated in any window: the reference moved\nevery sample, or the loop too little to fit a rate",
                        transform=ax.transAxes, ha="center", va="center", fontsize=7, color="0.4")
            labels = sc.trigger_labels
            for k, tt in enumerate(sc.triggers):
                ax.axvline(tt, color="tab:red", ls="--", lw=0.8)
                if i == 0 and k < len(labels) and (k == 0 or labels[k] != labels[k - 1]):
                    ax.annotate(labels[k], (tt, 1.0), xycoords=("data", "axes fraction"), fontsize=7,
                                color="tab:red", rotation=90, va="top", ha="right")
            for k, tt in enumerate(sc.deployments):
                ax.axvline(tt, color="tab:green", lw=0.9)
                if i == 1 and k < len(sc.deployment_labels):
                    ax.annotate(sc.deployment_labels[k], (tt, 1.0), xycoords=("data", "axes fraction"), fontsize=7,
                                color="tab:green", rotation=90, va="top", ha="left")
            if key == "e_bar" and s.get("tau"):
                ax.axhline(s["tau"], color="gray", ls=":", lw=0.9)
                ax.annotate("τ", (t[0] if t else 0.0, s["tau"]), fontsize=8, color="gray",
                            xytext=(2, 2), textcoords="offset points")
            ax.set_ylabel(label, fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
        events = f"{len(sc.triggers)} trigger(s), {len(sc.deployments)} deployment(s)"
        axes[0, j].set_title(f"{sc.name}: {events}", fontsize=9)
        axes[-1, j].set_xlabel("time [s]", fontsize=8)
    handles = [Line2D([], [], color="gray", ls=":", label="τ (degradation threshold)"),
               Line2D([], [], color="tab:red", ls="--", label="trigger (its diagnosis; repeats unnamed)"),
               Line2D([], [], color="tab:green", label="deployment (the design it brought)")]
    if any(getattr(sc, "change", None) for sc in scenarios):
        handles.append(Line2D([], [], color=CHANGE_COLOR, label="the plant's parameter change (its ramp shaded)"))
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4) if n > 1 else 1, fontsize=7,
               frameon=False)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=100)
    plt.close(fig)


#: the comparison tables' names of the supervision modes
MODE_LABELS = {"none": "static", "gain_scheduled": "GS", "rls": "RLS-A", "aurora": "AURORA", "retrain": "B: retrain"}
#: line styles of the modes on the robustness curve (drawn in this order, AURORA on top)
MODE_STYLES = {"none": {"color": "black", "ls": "-", "marker": "s"},
               "gain_scheduled": {"color": "tab:blue", "ls": "--", "marker": "^"},
               "rls": {"color": "tab:green", "ls": ":", "marker": "v"},
               "aurora": {"color": "tab:red", "ls": "-", "marker": "o", "lw": 1.8}}


def plot_robustness(rows: Sequence[Mapping[str, Any]], modes: Sequence[str], path: Path,
                    crossing: Mapping[str, Mapping[str, float | None]], title: str = "") -> None:
    """The robustness curve (:mod:`aurora_flow.robustness`): one panel per changed parameter,
    J_track after the change against its size s (log axes), one line per supervision mode;
    points where AURORA's ē_w crossed τ circled, the smallest crossing changes dotted. An
    unstable run (J = ∞) is drawn as a cross on the panel's upper edge."""
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    parameters = list(dict.fromkeys(r["parameter"] for r in rows))
    fig, axes = plt.subplots(1, len(parameters), figsize=(4.6 * len(parameters) + 0.6, 4.0), squeeze=False,
                             layout="constrained")
    for ax, parameter in zip(axes[0], parameters):
        sel = [r for r in rows if r["parameter"] == parameter]
        finite = [r[m] for r in sel for m in modes if isinstance(r.get(m), float) and math.isfinite(r[m])]
        top = max(finite) * 2.0 if finite else 1.0
        x = [r["scale"] for r in sel]
        for mode in modes:
            y = [r.get(mode) if isinstance(r.get(mode), float) else math.nan for r in sel]
            style = {"lw": 1.2} | MODE_STYLES.get(mode, {"marker": "o"})
            line, = ax.plot(x, [v if math.isfinite(v) else math.nan for v in y], ms=3.5,
                            label=MODE_LABELS.get(mode, mode), **style)
            blown = [(xi, top) for xi, v in zip(x, y) if math.isinf(v)]
            if blown:
                ax.plot(*zip(*blown), ls="none", marker="x", ms=7, color=line.get_color())
        crossed = [(r["scale"], r["aurora"]) for r in sel if r.get("crossed") and isinstance(r.get("aurora"), float)
                   and math.isfinite(r["aurora"])]
        if crossed:
            ax.plot(*zip(*crossed), ls="none", marker="o", ms=10, mfc="none", mec="black", mew=0.8,
                    label="AURORA's ē_w crossed τ")
        for s in (crossing.get(parameter) or {}).values():
            if s is not None:
                ax.axvline(s, color="0.5", ls=":", lw=0.9)
        ax.axvline(1.0, color="0.8", lw=0.8)
        ax.set_xscale("log")
        if finite and max(finite) > 3.0 * min(finite) > 0:  # a wide range reads on log axes
            ax.set_yscale("log")
            ax.yaxis.set_major_locator(matplotlib.ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
            ax.yaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
            ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xticks(x, [f"{v:.2g}" for v in x], rotation=45)
        ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        ax.set_xlabel(f"{parameter}: θ/θ₀ after the change", fontsize=8)
        ax.set_ylabel("J_track after the change [%]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3, which="both")
    legend: dict[str, Any] = {}
    for ax in axes[0]:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            legend.setdefault(label, handle)
    fig.legend(list(legend.values()), list(legend), loc="outside lower center", ncol=len(legend), fontsize=7,
               frameon=False)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_efficiency(rows: Sequence[Mapping[str, Any]], path: Path, title: str = "") -> None:
    """Online adaptation efficiency (:mod:`aurora_flow.online_efficiency`): left, per mid-run
    scenario, J_track after the change of the static design (J⁽⁰⁾), of AURORA after the last
    cycle and the yardstick J* (log axis; an unstable run is a cross on the upper edge); right,
    η(k) against the supervisory cycles k where it is defined, with the 0.9 of k90."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(rows)
    fig, (left, right) = plt.subplots(1, 2, figsize=(max(10.0, 4.5 + 0.32 * n), 4.2), layout="constrained",
                                      gridspec_kw={"width_ratios": [max(1.0, n / 8.0), 1.0]})
    finite = [v for r in rows for v in (r["j0"], r["j"][-1], r["j_star"]) if isinstance(v, float) and math.isfinite(v)]
    top = max(finite) * 2.0 if finite else 1.0
    x = list(range(n))
    cycles = len(rows[0]["j"]) - 1 if rows else 0
    for key, label, style in (("j0", "static, J⁽⁰⁾", {"color": "black", "marker": "s"}),
                              ("last", f"AURORA after {cycles} cycles", {"color": "tab:red", "marker": "o"}),
                              ("j_star", "J* (full-order designs switched at the change)",
                               {"color": "0.45", "marker": "v"})):
        values = [r["j"][-1] if key == "last" else r[key] for r in rows]
        y = [v if isinstance(v, float) and math.isfinite(v) else math.nan for v in values]
        left.plot(x, y, ls="none", ms=5, label=label, **style)
        blown = [(xi, top) for xi, v in zip(x, values) if isinstance(v, float) and math.isinf(v)]
        if blown:
            left.plot(*zip(*blown), ls="none", marker="x", ms=7, color=style["color"])
    for xi, r in zip(x, rows):  # what the cycles moved
        a, b = r["j0"], r["j"][-1]
        if all(isinstance(v, float) and math.isfinite(v) for v in (a, b)) and a != b:
            left.annotate("", (xi, b), (xi, a), arrowprops={"arrowstyle": "->", "color": "tab:red", "lw": 0.8})
    if finite and max(finite) > 3.0 * min(finite) > 0:
        left.set_yscale("log")
    left.set_xticks(x, [r["name"] for r in rows], rotation=60, ha="right", fontsize=7)
    left.set_ylabel("J_track after the change [%]", fontsize=8)
    left.legend(fontsize=7)
    defined = [r for r in rows if r["eta"] is not None]
    for i, r in enumerate(defined):
        eta = [v if math.isfinite(v) else math.nan for v in r["eta"]]
        right.step(range(len(eta)), eta, where="post", color=f"C{i % 10}", marker="o", ms=3, label=r["name"])
    right.axhline(0.9, color="0.5", ls=":", lw=0.9)
    right.axhline(0.0, color="0.8", lw=0.8)
    right.set_xlabel("supervisory cycles k", fontsize=8)
    right.set_ylabel("η(k) = (J⁽⁰⁾ − J⁽ᵏ⁾) / (J⁽⁰⁾ − J*)", fontsize=8)
    if not defined:
        right.text(0.5, 0.5, "η undefined: J* ≥ J⁽⁰⁾ on every scenario", ha="center", va="center",
                   transform=right.transAxes, fontsize=8)
    elif len(defined) <= 10:
        right.legend(fontsize=7)
    else:
        right.set_title(f"{len(defined)} scenarios with J* < J⁽⁰⁾", fontsize=8)
    for ax in (left, right):
        ax.tick_params(axis="y", labelsize=7)
        ax.grid(alpha=0.3, which="both")
    right.tick_params(axis="x", labelsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)
