"""Amortized cost per step of ``WindowMonitor.update`` (W = 50, 80 % overlap, N = 2000).

Usage: ``python benchmarks/bench_monitor.py [--steps 2000] [--N 2000] [--repeat 3] [--seed 0]``.
Prints one JSON object: for r = 10, 20, 40, 80 (m = p = 3), each without snapshots (the O(r²)
monitoring work: ē, ρ̄ open-loop predictions, s̄, and the ρ̂ fit at window boundaries) and with
full-state snapshots (adds one GEMV of the (W + r)×N block per step — Gram row O(N W),
projection O(N r) — and at boundaries the W×W eigendecomposition for rank/angle, O(W³ + W r²)):

* ``amortized_us``: mean over steps (window boundaries included, so the every-hop work is
  amortized) of the per-step wall time, each step's time the minimum over ``repeat`` runs on the
  same data (removes preemption spikes on a loaded machine, as ``timeit`` takes the minimum);
* ``amortized_cpu_us``: thread CPU time of the whole run / steps, minimum over the runs;
* ``median_plain_step_us`` / ``mean_boundary_step_us``: steps that close no window / that do;
* ``rho_hat_fitted``: windows with a finite ρ̂ — the fit needs r + p + 2 steady pairs among
  W − L = 40, so for r ≥ 36 it reports NaN early and the boundary work shrinks (visible in the
  exponent; ``exponent_plain_step_vs_r`` isolates the per-step O(r²) part).

``stride10_r20`` repeats r = 20 with a supervisory stride M = 10 (a sample every 10 control
steps, so a window spans 500 steps and closes every 100): ``update`` still runs every step
(ē, s̄ terms; the ρ̄ predictions, O(r²)), the sample, snapshot GEMV and window work run once per
block, so with snapshots the amortized cost drops by about M while without them it stays near
the O(r²) plain step. (The window count is then ``(steps − 500) / 100 + 1``.)

``nonlinear_rom`` times the nonlinear-ROM path (:meth:`WindowMonitor.for_rom` of a ROM that is
not a ``LinearROM``: each of the ⌈W/hop⌉ = 5 window predictions is advanced by ``rom.step`` and
scored by ``rom.output`` every control step), without snapshots, on the ROM's own trajectory
(so no prediction diverges, every step does the full work and the nonlinear ``max_rho_bar``
is round-off, while the linearization's is its model error), beside the linear path on the
same data with the ROM's linearization at the origin (``linearized``); ``rom_step_us`` is one
``rom.step`` call alone. ROMs: the POD-DEIM ROM (r = 20, 20 DEIM points, RK4 substeps) of the
Burgers plugin (N = 200, built from a multisine data set in ~2 s), and a synthetic order-20 map
r_{k+1} = A r + B u − γ r³ (the loop's own overhead: its step costs a few µs).

The exponent p of time ∝ r^p is a least-squares fit in log–log. The issue's target
(≤ 50 µs amortized at r = 20) is about the O(r²) monitoring work, i.e. ``without_snapshots``;
with snapshots at N = 2000 the O(N W) Gram row and the O(W³) eigendecomposition dominate.
BLAS runs single-threaded (set before numpy is imported, unless already set).
"""

from __future__ import annotations

import argparse
import json
import os
import time

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np

from aurora_flow.contracts import LinearROM
from aurora_flow.supervision import WindowMonitor

M = P = 3
ORDERS = (10, 20, 40, 80)
WARMUP = 100
TARGET_US_R20 = 50.0


def run(r: int, N: int, steps: int, repeat: int, snapshots: bool, rng: np.random.Generator,
        stride: int = 1) -> dict[str, float]:
    A = 0.95 * np.linalg.qr(rng.standard_normal((r, r)))[0]
    B, C = rng.standard_normal((r, M)), rng.standard_normal((P, r))
    Phi = np.linalg.qr(rng.standard_normal((N, r)))[0]
    X = rng.standard_normal((steps, N)) if snapshots else None
    Y, U, R = rng.standard_normal((steps, P)), rng.uniform(-1, 1, (steps, M)), rng.standard_normal((steps, r))
    yref = np.ones(P)
    t = np.empty((repeat, steps))
    cpu = np.empty(repeat)
    boundary = np.zeros(steps, dtype=bool)
    fitted = 0
    for rep in range(repeat):
        mon = WindowMonitor(A, B, C, Phi if snapshots else None, u_max=np.ones(M), stride=stride)
        c0 = time.thread_time()
        for k in range(steps):
            x = X[k] if snapshots else None
            t0 = time.perf_counter()
            out = mon.update(k, x, Y[k], U[k], yref, R[k])
            t[rep, k] = time.perf_counter() - t0
            if rep == 0 and out is not None:
                boundary[k] = True
                fitted += bool(np.isfinite(out.rho_hat))
        cpu[rep] = time.thread_time() - c0
    tk, bk = t.min(axis=0)[WARMUP:], boundary[WARMUP:]
    return {
        "amortized_us": float(tk.mean() * 1e6),
        "amortized_cpu_us": float(cpu.min() / steps * 1e6),
        "median_plain_step_us": float(np.median(tk[~bk]) * 1e6),
        "mean_boundary_step_us": float(tk[bk].mean() * 1e6),
        "windows": int(boundary.sum()),
        "rho_hat_fitted": fitted,
    }


class CubicROM:
    """A synthetic nonlinear ROM r_{k+1} = A r + B u − γ r³ (elementwise), y = C r."""

    method, sample_time, info = "cubic", 1.0, {}
    basis = left_basis = None

    def __init__(self, r: int, rng: np.random.Generator, gamma: float = 0.2) -> None:
        self.A = np.diag(rng.uniform(0.3, 0.9, r))
        self.B, self.C, self.gamma = 0.3 * rng.standard_normal((r, M)), rng.standard_normal((P, r)), gamma

    @property
    def order(self) -> int:
        return self.A.shape[0]

    def step(self, r: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.A @ r + self.B @ u - self.gamma * r**3

    def output(self, r: np.ndarray) -> np.ndarray:
        return self.C @ r

    def linearize(self, r0: np.ndarray, u0: np.ndarray) -> LinearROM:
        m, p = self.B.shape[1], self.C.shape[0]
        Ad = self.A - np.diag(3 * self.gamma * np.asarray(r0) ** 2)
        return LinearROM("cubic (linearized)", None, None, np.zeros((0, 0)), np.zeros((0, m)), self.C,
                         np.zeros((p, m)), Ad, self.B, self.sample_time)


def burgers_pod_deim_rom(order: int = 20):
    """POD-DEIM ROM of the Burgers plugin (N = 200) from a multisine data set."""
    from aurora_flow.registry import default_registry
    from aurora_flow.spec import DataSpec
    from aurora_flow.stages import data as data_stage

    reg = default_registry()
    plugin = reg.get("system", "burgers")
    system = plugin.build(plugin.Params(n=200))
    cfg = DataSpec().model_dump(mode="json", exclude={"excitation"})
    cfg.update(excitation={"plugin": "multisine", "params": {}}, sample_time=None, amplitude=0.5,
               validation_experiments=1)
    data = data_stage.run(cfg, {"system": system}).artifact
    method = reg.get("rom_method", "pod_deim")
    return method.reduce(system, data, method.Params(order=order, deim_order=order), data.sample_time)


def run_rom(rom, steps: int, repeat: int, rng: np.random.Generator, u_amp: float) -> dict[str, object]:
    """Per-step cost of the nonlinear-ROM monitor and of the linear one (linearization at 0) on
    the ROM's own trajectory under a random input held 10 steps (W = 50, 80 % overlap)."""
    r, m = rom.order, (rom.B if isinstance(rom, CubicROM) else rom.Br).shape[1]
    U = np.repeat(rng.uniform(-u_amp, u_amp, (steps // 10 + 1, m)), 10, axis=0)[:steps]
    R = np.empty((steps, r))
    x = np.zeros(r)
    for k in range(steps):
        R[k] = x
        x = np.asarray(rom.step(x, U[k]), dtype=float)
    Y = np.array([rom.output(rk) for rk in R])  # exact: the nonlinear max_rho_bar is round-off
    yref = np.ones(Y.shape[1])
    lin = rom.linearize(np.zeros(r), np.zeros(m))
    out: dict[str, object] = {"order": r, "inputs": m, "outputs": Y.shape[1]}
    for label, model in (("nonlinear", rom), ("linearized", lin)):
        t = np.empty((repeat, steps))
        rho = []
        for rep in range(repeat):
            mon = WindowMonitor.for_rom(model, u_max=np.ones(m))
            for k in range(steps):
                t0 = time.perf_counter()
                met = mon.update(k, None, Y[k], U[k], yref, R[k])
                t[rep, k] = time.perf_counter() - t0
                if rep == 0 and met is not None:
                    rho.append(met.rho_bar)
        tk = t.min(axis=0)[WARMUP:]
        out[label] = {"amortized_us": float(tk.mean() * 1e6), "median_step_us": float(np.median(tk) * 1e6),
                      "max_rho_bar": float(np.max(rho)), "windows": len(rho)}
    x, u = R[steps // 2], U[steps // 2]
    t = []
    for _ in range(max(200, steps // 4)):
        t0 = time.perf_counter()
        rom.step(x, u)
        t.append(time.perf_counter() - t0)
    out["rom_step_us"] = float(np.median(t) * 1e6)
    out["predictions"] = -(-mon.window // mon.hop)
    return out


def _exponent(orders: tuple[int, ...], values: list[float]) -> float:
    return float(np.polyfit(np.log(orders), np.log(values), 1)[0])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--N", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    res: dict[str, object] = {"N": args.N, "window": 50, "overlap": 0.8, "steps": args.steps,
                              "repeat": args.repeat, "target_us_r20": TARGET_US_R20,
                              "load_average_1min": os.getloadavg()[0], "cpus": os.cpu_count()}
    for label, snap in (("without_snapshots", False), ("with_snapshots", True)):
        rows = {str(r): run(r, args.N, args.steps, args.repeat, snap, rng) for r in ORDERS}
        res[label] = {
            "per_order": rows,
            "exponent_amortized_vs_r": _exponent(ORDERS, [rows[str(r)]["amortized_us"] for r in ORDERS]),
            "exponent_plain_step_vs_r": _exponent(ORDERS, [rows[str(r)]["median_plain_step_us"] for r in ORDERS]),
        }
    res["stride10_r20"] = {label: run(20, args.N, args.steps, args.repeat, snap, rng, stride=10)
                           for label, snap in (("without_snapshots", False), ("with_snapshots", True))}
    t0 = time.perf_counter()
    burgers = burgers_pod_deim_rom(20)
    res["nonlinear_rom"] = {
        "burgers_pod_deim_r20": run_rom(burgers, args.steps, args.repeat, rng, u_amp=0.5)
        | {"build_s": time.perf_counter() - t0, "rk4_substeps": burgers.substeps},
        "cubic_r20": run_rom(CubicROM(20, rng), args.steps, args.repeat, rng, u_amp=1.0),
    }
    no_snap = res["without_snapshots"]["per_order"]["20"]  # type: ignore[index]
    res["r20_without_snapshots_within_target"] = bool(no_snap["amortized_us"] <= TARGET_US_R20)
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
