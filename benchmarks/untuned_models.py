"""Untuned models: how often does the default design pass every check on LTI models nobody tuned a pipeline for?

The question is whether aurora-flow's defaults carry over to linear models outside the curated
benchmarks. A set of stable LTI models E ẋ = A x + B u, y = C x (N = 2…80) is generated
deterministically from fixed seeds and written as ``.npz`` files into a temporary directory.
There are five families with two or three models each:

- ``nonsquare``: random stable A (a random matrix shifted so that max Re λ = −margin), with
  p > m (1 → 3, 2 → 5) and p < m (3 → 1);
- ``lightly_damped``: 2×2 (m = p = 2) sums of second-order modes with ζ ∈ [0.002, 0.01] in real
  modal form, and a spring-mass chain with modal damping ζ = 0.005 in physical coordinates;
- ``stiff``: an orthogonally rotated (normal) spectrum spread over 4 decades whose fast modes are
  as visible in the input-output map as the slow ones, and a non-normal one spread over 6 decades;
- ``descriptor``: E ≠ I; a second-order FE bar in first-order form with E = blkdiag(I, M)
  (consistent mass matrix M), and a dense SPD E with A + Aᵀ ≺ 0;
- ``textbook``: a mass-spring-damper chain, a DC motor (2 states: current and speed; the one
  model below N = 6), and a pinned-pinned Euler–Bernoulli beam in modal form (5 modes, ζ = 0.02).

Every model is checked to be asymptotically stable (max Re λ(A, E) < 0, asserted on generation).

Each model gets one pipeline file: ``system: matrix_file`` with the model's path (nothing else
declared: time constants come from the poles, the sample time from them, no input limits), the
default design ``data: {excitation: {plugin: auto}}``, ``rom: {plugin: balanced_truncation}`` and
``control: {plugin: lqr}`` with empty params, ``evaluation: {plot: false}`` with the default
scenarios (``nominal`` only: the files declare no physical parameters) and, for N ≤ 2000,
``reference_design: full_order`` (J*, so J/J* is reported). It runs twice, each time in a fresh
cache directory: designed once, and with ``design_loop: {iterations: 10}`` (the rule-based LLM
backend routes each redesign).

Rule ("every check passing"): status ``ok`` (every node executed) AND no failed check in
``data.checks``, ``rom.validation`` and ``control.verification`` (whether or not the check is
enforced) AND every evaluation scenario ``stable`` with a finite J_track. Why: a design that runs
but fails a check it reports (a margin, the ROM's H∞ error, the data's SNR) is not a design one
would deploy without tuning; the count says how far "no params" goes.

Per model and run the record has: status, the failed node and the first line of its error, the
failed checks (``stage:name``), whether every scenario is stable, the J_track mean, J/J*, seconds,
and for the loop: redesigns tried, J⁽⁰⁾ → J_final, η_final, k90, the changes and the diagnoses.
A crash of ``api.run`` itself (an exception out of the framework, not a failed node) is recorded
with its traceback tail. Prints one JSON document to stdout (progress goes to stderr).

Usage: python benchmarks/untuned_models.py [--quick] [--families nonsquare,stiff]
       [--models name,...] [--no-loop] [--iterations 10] [--keep DIR]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import tempfile
import time
import traceback
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg as sla

FAMILIES = ("nonsquare", "lightly_damped", "stiff", "descriptor", "textbook")
DENSE_LIMIT = 2000  # matrix_file computes time constants from the poles up to this N; so does J*


@dataclass(frozen=True)
class Model:
    name: str
    family: str
    description: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    E: np.ndarray | None = None

    @property
    def n(self) -> int:
        return self.A.shape[0]

    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A) if self.E is None else sla.eigvals(self.A, self.E)

    def max_real_pole(self) -> float:
        return float(np.max(self.poles().real))

    def save(self, path: Path) -> None:
        arrays = {"A": self.A, "B": self.B, "C": self.C}
        if self.E is not None:
            arrays["E"] = self.E
        np.savez(path, **arrays)


# --------------------------------------------------------------------------- model families


def _shifted_random(rng: np.random.Generator, n: int, margin: float = 0.1) -> np.ndarray:
    """A random (non-normal) matrix, spectrum shifted so that max Re λ = −margin."""
    R = rng.standard_normal((n, n)) / math.sqrt(n)
    return R - (np.max(np.linalg.eigvals(R).real) + margin) * np.eye(n)


def _nonsquare(name: str, seed: int, n: int, m: int, p: int) -> Model:
    rng = np.random.default_rng(seed)
    A = _shifted_random(rng, n)
    return Model(name, "nonsquare", f"random stable N={n}, m={m}, p={p}", A,
                 rng.standard_normal((n, m)), rng.standard_normal((p, n)))


def _modal_form(omega: np.ndarray, zeta: np.ndarray) -> np.ndarray:
    """Real modal form: per mode the 2×2 block [[−ζω, ω_d], [−ω_d, −ζω]] (poles −ζω ± jω_d)."""
    blocks = [np.array([[-z * w, w * math.sqrt(1 - z * z)], [-w * math.sqrt(1 - z * z), -z * w]])
              for w, z in zip(omega, zeta)]
    return sla.block_diag(*blocks)


def _modal_sum(name: str, seed: int, modes: int, zeta_range: tuple[float, float]) -> Model:
    rng = np.random.default_rng(seed)
    omega = np.sort(rng.uniform(1.0, 6.0, modes))
    zeta = rng.uniform(*zeta_range, modes)
    A = _modal_form(omega, zeta)
    n = 2 * modes
    return Model(name, "lightly_damped", f"sum of {modes} modes, ω ∈ [1, 6] rad/s, ζ ∈ "
                 f"[{zeta_range[0]}, {zeta_range[1]}], 2×2", A,
                 rng.standard_normal((n, 2)), rng.standard_normal((2, n)))


def _chain_matrices(k: int, mass: float, stiffness: float) -> tuple[np.ndarray, np.ndarray]:
    """Masses and a fixed-free spring chain's stiffness matrix (k masses)."""
    K = np.zeros((k, k))
    for i in range(k):
        K[i, i] = 2.0 * stiffness if i < k - 1 else stiffness
        if i + 1 < k:
            K[i, i + 1] = K[i + 1, i] = -stiffness
    return mass * np.eye(k), K


def _modal_damping(M: np.ndarray, K: np.ndarray, zeta: float) -> np.ndarray:
    """D with every mode damped by ζ: D = M Φ diag(2ζω) Φᵀ M, Φᵀ M Φ = I."""
    w2, Phi = sla.eigh(K, M)
    return M @ Phi @ np.diag(2.0 * zeta * np.sqrt(w2)) @ Phi.T @ M


def _first_order(M: np.ndarray, K: np.ndarray, D: np.ndarray, F: np.ndarray, Cq: np.ndarray,
                 descriptor: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """x = [q; q̇]: A = [[0, I], [−K, −D]], E = blkdiag(I, M) (descriptor) or M⁻¹ folded into A, B."""
    k = M.shape[0]
    Z, I = np.zeros((k, k)), np.eye(k)
    if descriptor:
        A = np.block([[Z, I], [-K, -D]])
        B = np.vstack([np.zeros_like(F), F])
        E = sla.block_diag(I, M)
    else:
        Minv = np.linalg.inv(M)
        A = np.block([[Z, I], [-Minv @ K, -Minv @ D]])
        B = np.vstack([np.zeros_like(F), Minv @ F])
        E = None
    C = np.hstack([Cq, np.zeros_like(Cq)])
    return A, B, C, E


def _lightly_chain(name: str, masses: int) -> Model:
    M, K = _chain_matrices(masses, 1.0, 4.0)
    D = _modal_damping(M, K, 0.005)
    F = np.zeros((masses, 2))
    F[0, 0], F[masses // 2, 1] = 1.0, 1.0
    Cq = np.zeros((2, masses))
    Cq[0, masses - 1], Cq[1, masses // 3] = 1.0, 1.0
    A, B, C, _ = _first_order(M, K, D, F, Cq, descriptor=False)
    return Model(name, "lightly_damped", f"spring-mass chain of {masses}, modal damping ζ = 0.005, 2×2", A, B, C)


def _stiff_visible(name: str, seed: int, n: int, decades: float) -> Model:
    """Q diag(λ) Qᵀ with λ = −logspace(0, decades); the residues scale with |λ| so that every
    pole has the same relevance weight ‖Rᵢ‖/|Re λᵢ| (the fast ones set the sample time)."""
    rng = np.random.default_rng(seed)
    lam = -np.logspace(0.0, decades, n)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    A = Q @ np.diag(lam) @ Q.T
    scale = np.sqrt(np.abs(lam))
    B = Q @ (scale[:, None] * rng.standard_normal((n, 1)))
    C = (rng.standard_normal((1, n)) * scale[None, :]) @ Q.T
    return Model(name, "stiff", f"normal, λ = −logspace(0, {decades:g}), N={n}, every pole relevant, SISO", A, B, C)


def _stiff_nonnormal(name: str, seed: int, n: int, decades: float) -> Model:
    """Upper-triangular: diag(−logspace(−decades/2, decades/2)) plus a random strictly upper part,
    rotated by a random orthogonal matrix; plain random B, C (the fast poles barely show)."""
    rng = np.random.default_rng(seed)
    lam = -np.logspace(-decades / 2, decades / 2, n)
    T = np.diag(lam) + np.triu(rng.standard_normal((n, n)), 1) * np.sqrt(np.abs(lam))[None, :] * 0.3
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    A = Q @ T @ Q.T
    return Model(name, "stiff", f"non-normal, λ = −logspace({-decades / 2:g}, {decades / 2:g}), N={n}, 2×2", A,
                 rng.standard_normal((n, 2)), rng.standard_normal((2, n)))


def _fe_bar(name: str, elements: int) -> Model:
    """Fixed-free bar, linear elements: consistent mass M = h/6 tridiag(1, 4, 1), K = 1/h tridiag(−1, 2, −1),
    Rayleigh damping D = 0.05 M + 0.002 K; force at the tip, tip and mid displacement measured."""
    h = 1.0 / elements
    k = elements
    M = np.zeros((k, k))
    K = np.zeros((k, k))
    for e in range(elements):  # element e joins nodes e (fixed for e = 0) and e + 1
        for a, i in enumerate((e - 1, e)):
            for b, j in enumerate((e - 1, e)):
                if i >= 0 and j >= 0:
                    M[i, j] += h / 6.0 * (2.0 if a == b else 1.0)
                    K[i, j] += (1.0 if a == b else -1.0) / h
    D = 0.05 * M + 0.002 * K
    F = np.zeros((k, 1))
    F[-1, 0] = 1.0
    Cq = np.zeros((2, k))
    Cq[0, -1], Cq[1, k // 2] = 1.0, 1.0
    A, B, C, E = _first_order(M, K, D, F, Cq, descriptor=True)
    return Model(name, "descriptor", f"FE bar, {elements} elements, E = blkdiag(I, M), Rayleigh damping, 1→2",
                 A, B, C, E)


def _descriptor_dense(name: str, seed: int, n: int) -> Model:
    """E = G Gᵀ + I/2 (dense SPD), A = −(S Sᵀ + 0.05 I) + (W − Wᵀ): A + Aᵀ ≺ 0, so E⁻¹A is stable."""
    rng = np.random.default_rng(seed)
    G = rng.standard_normal((n, n)) / math.sqrt(n)
    S = rng.standard_normal((n, n)) / math.sqrt(n)
    W = rng.standard_normal((n, n)) / math.sqrt(n)
    E = G @ G.T + 0.5 * np.eye(n)
    A = -(S @ S.T + 0.05 * np.eye(n)) + (W - W.T)
    return Model(name, "descriptor", f"dense SPD E, dissipative A, N={n}, 2×2", A,
                 rng.standard_normal((n, 2)), rng.standard_normal((2, n)), E)


def _msd_chain(name: str, masses: int) -> Model:
    M, K = _chain_matrices(masses, 1.0, 1.0)
    D = 0.5 * K + 0.1 * M
    F = np.zeros((masses, 1))
    F[-1, 0] = 1.0
    Cq = np.zeros((1, masses))
    Cq[0, 0] = 1.0
    A, B, C, _ = _first_order(M, K, D, F, Cq, descriptor=False)
    return Model(name, "textbook", f"mass-spring-damper chain of {masses}, force at the free end, "
                 "first mass's position", A, B, C)


def _dc_motor(name: str) -> Model:
    """x = [i, ω]: L di/dt = −R i − K_e ω + v, J dω/dt = K_t i − b ω; y = ω."""
    R, L, Ke, Kt, J, b = 1.0, 0.5, 0.01, 0.01, 0.01, 0.1
    A = np.array([[-R / L, -Ke / L], [Kt / J, -b / J]])
    return Model(name, "textbook", "DC motor (current, speed), voltage → speed, N = 2", A,
                 np.array([[1.0 / L], [0.0]]), np.array([[0.0, 1.0]]))


def _beam_modal(name: str, modes: int, zeta: float) -> Model:
    """Pinned-pinned Euler–Bernoulli beam, ω_k = k² ω₁; force at x = 0.3 L, displacements at x = 0.3 L
    (collocated) and 0.7 L."""
    omega = (np.arange(1, modes + 1) ** 2) * 1.0
    A = _modal_form(omega, np.full(modes, zeta))
    k = np.arange(1, modes + 1)
    B = np.zeros((2 * modes, 1))
    C = np.zeros((2, 2 * modes))
    B[1::2, 0] = np.sin(k * math.pi * 0.3)
    C[0, 0::2] = np.sin(k * math.pi * 0.3)
    C[1, 0::2] = np.sin(k * math.pi * 0.7)
    return Model(name, "textbook", f"pinned-pinned beam, {modes} modes, ω_k = k², ζ = {zeta}, 1→2", A, B, C)


def models() -> list[Model]:
    """The set, in family order; the first model of each family is its --quick representative."""
    out = [
        _nonsquare("tall_m1p3", 11, 30, 1, 3),
        _nonsquare("wide_m3p1", 12, 30, 3, 1),
        _nonsquare("tall_m2p5", 13, 80, 2, 5),
        _modal_sum("modal_sum_z002_01", 21, 10, (0.002, 0.01)),
        _lightly_chain("chain_z005", 8),
        _stiff_nonnormal("stiff_nonnormal_6dec", 31, 40, 6.0),
        _stiff_visible("stiff_visible_4dec", 32, 20, 4.0),
        _fe_bar("fe_bar_descriptor", 25),
        _descriptor_dense("dense_spd_descriptor", 41, 40),
        _msd_chain("msd_chain", 10),
        _dc_motor("dc_motor"),
        _beam_modal("beam_modal", 5, 0.02),
    ]
    for model in out:
        alpha = model.max_real_pole()
        assert np.all(np.isfinite(model.poles())) and alpha < 0, f"{model.name} is not asymptotically stable"
    return out


# --------------------------------------------------------------------------- pipelines


def pipeline_yaml(model: Model, path: Path, loop_iterations: int | None) -> str:
    reference = "\n  reference_design: full_order" if model.n <= DENSE_LIMIT else ""
    loop = f"\ndesign_loop: {{iterations: {loop_iterations}}}" if loop_iterations else ""
    return f"""\
name: untuned-{model.name}
description: {json.dumps(f"{model.family}: {model.description} (default design, no params)", ensure_ascii=False)}
system:
  plugin: matrix_file
  params: {{path: {json.dumps(str(path))}, name: {model.name}}}
data:
  excitation: {{plugin: auto}}
rom:
  plugin: balanced_truncation
  params: {{}}
control:
  plugin: lqr
  params: {{}}
evaluation:
  plot: false{reference}{loop}
"""


def _first_line(text: str | None) -> str | None:
    if not text:
        return None
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    # a traceback's first line says nothing; its last one says what failed
    return lines[-1] if lines and lines[0].startswith("Traceback") else (lines[0] if lines else None)


def _num(value: Any) -> float | str | None:
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    return value


def summarize_run(result: dict[str, Any]) -> dict[str, Any]:
    """The record of one run (module docstring)."""
    failed_nodes = [n for n in result["nodes"] if n["status"] == "failed"]
    skipped = [n["id"] for n in result["nodes"] if n["status"] == "skipped"]
    failed_checks = []
    for stage, key in (("data", "checks"), ("rom", "validation"), ("control", "verification")):
        for check in (result.get(stage) or {}).get(key) or []:
            if not check.get("passed", False):
                failed_checks.append({"check": f"{stage}:{check['name']}", "value": _num(check.get("value")),
                                      "threshold": _num(check.get("threshold"))})
    for node in failed_nodes:  # an enforced check fails its node: the node's own list
        for check in node.get("failed_checks") or []:
            label = f"{node['stage']}:{check.get('name')}"
            if all(c["check"] != label for c in failed_checks):
                failed_checks.append({"check": label, "value": _num(check.get("value")),
                                      "threshold": _num(check.get("threshold"))})
    evaluation = result.get("evaluation") or {}
    scenarios = evaluation.get("scenarios") or []
    all_stable = bool(scenarios) and all(s.get("stable", False) for s in scenarios)
    j_mean = evaluation.get("j_track_mean")
    j_finite = isinstance(j_mean, float) and math.isfinite(j_mean)
    rom = result.get("rom") or {}
    record = {
        "status": result["status"],
        "failed_node": failed_nodes[0]["id"] if failed_nodes else None,
        "error": _first_line(failed_nodes[0].get("error")) if failed_nodes else None,
        "failed_nodes": [n["id"] for n in failed_nodes],
        "skipped_nodes": skipped,
        "failed_checks": failed_checks,
        "all_scenarios_stable": all_stable,
        "j_track_mean": _num(j_mean),
        "j_star_mean": _num(evaluation.get("j_star_mean")),
        "j_ratio": _num(evaluation.get("j_ratio")),
        "rom_order": rom.get("order"),
        "excitation": (result.get("data") or {}).get("excitation"),
        "sample_time": (result.get("system") or {}).get("sample_time"),
        "all_checks_pass": result["status"] == "ok" and not failed_checks and all_stable and j_finite,
    }
    reference = result.get("reference_design") or {}
    ref_errors = {stage: _first_line(r.get("error")) for stage, r in reference.items() if r.get("error")}
    if ref_errors:
        record["reference_design_errors"] = ref_errors
    loop = result.get("design_loop")
    if loop is not None:
        its = loop["iterations"]
        record["design_loop"] = {
            "iterations": len(its) - 1,  # loop entries after the initial design (the last may be "stop")
            "redesigns_tried": sum(1 for e in its[1:] if e.get("change") is not None),
            "accepted": [e["change"] for e in its[1:] if e.get("accepted") and e.get("change")],
            "j0": _num(loop.get("j0")), "j_final": _num(loop.get("j_final")),
            "j_star": _num(loop.get("j_star")), "eta_final": _num(loop.get("eta_final")), "k90": loop.get("k90"),
            "diagnoses": [e.get("diagnosis") for e in its[1:]],
            "steps": [{"k": e["iteration"], "change": e.get("change"), "accepted": e.get("accepted"),
                       "j_track": _num(e.get("j_track")), "j_ratio": _num(e.get("j_ratio")),
                       "failed_checks": e.get("failed_checks")} for e in its[1:]],
        }
    return record


def run_model(model: Model, workdir: Path, loop_iterations: int | None) -> dict[str, Any]:
    """One pipeline run in a fresh cache directory; a framework crash is caught and recorded."""
    from aurora_flow import api

    tag = "loop" if loop_iterations else "once"
    yaml_path = workdir / f"{model.name}-{tag}.yaml"
    yaml_path.write_text(pipeline_yaml(model, workdir / f"{model.name}.npz", loop_iterations))
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=f"aurora-untuned-{model.name}-") as cache:
        try:
            with contextlib.redirect_stdout(sys.stderr), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                outcome = api.run(yaml_path, cache_dir=cache)
            record = summarize_run(outcome.result)
        except Exception as exc:  # noqa: BLE001 — a crash of the framework is a finding, not an abort
            record = {"status": "crashed", "all_checks_pass": False, "error": f"{type(exc).__name__}: {exc}",
                      "traceback": traceback.format_exc().strip().splitlines()[-12:]}
    record["seconds"] = round(time.perf_counter() - t0, 2)
    return record


def _summary(records: list[dict[str, Any]], key: str) -> dict[str, Any]:
    runs = [(r["name"], r[key]) for r in records if key in r]
    failed_nodes: dict[str, list[str]] = {}
    failed_checks: dict[str, list[str]] = {}
    for name, run in runs:
        for node in run.get("failed_nodes") or ([run["status"]] if run["status"] == "crashed" else []):
            failed_nodes.setdefault(node, []).append(name)
        for check in run.get("failed_checks") or []:
            failed_checks.setdefault(check["check"], []).append(name)
    out: dict[str, Any] = {
        "all_checks_pass": sum(run["all_checks_pass"] for _, run in runs),
        "of": len(runs),
        "passing": [name for name, run in runs if run["all_checks_pass"]],
        "status_ok": sum(run["status"] == "ok" for _, run in runs),
        "all_stable": sum(bool(run.get("all_scenarios_stable")) for _, run in runs),
        "failed_nodes": failed_nodes,
        "failed_checks": failed_checks,
        "seconds": round(sum(run.get("seconds", 0.0) for _, run in runs), 1),
    }
    if key == "design_loop":
        loops = [(name, run["design_loop"]) for name, run in runs if "design_loop" in run]
        out["j_improved"] = [name for name, loop in loops if isinstance(loop["j_final"], float)
                             and (not isinstance(loop["j0"], float) or loop["j_final"] < loop["j0"])]
        out["redesigns_tried"] = sum(loop["redesigns_tried"] for _, loop in loops)
        out["redesigns_accepted"] = sum(len(loop["accepted"]) for _, loop in loops)
        once = {r["name"]: r["designed_once"]["all_checks_pass"] for r in records if "designed_once" in r}
        out["newly_passing"] = [name for name, run in runs if run["all_checks_pass"] and not once.get(name, True)]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--families", default=",".join(FAMILIES), help=f"comma-separated subset of {FAMILIES}")
    ap.add_argument("--models", default=None, help="comma-separated model names (default: all of the families)")
    ap.add_argument("--quick", action="store_true", help="one model per family (the first)")
    ap.add_argument("--iterations", type=int, default=10, help="design_loop iterations")
    ap.add_argument("--no-loop", action="store_true", help="only the designed-once run")
    ap.add_argument("--keep", type=Path, default=None, help="write the .npz and pipeline files here (kept)")
    args = ap.parse_args()

    families = [f.strip() for f in args.families.split(",") if f.strip()]
    unknown = sorted(set(families) - set(FAMILIES))
    if unknown:
        ap.error(f"unknown families {unknown} (expected {', '.join(FAMILIES)})")
    selected = [m for m in models() if m.family in families]
    if args.quick:
        selected = [next(m for m in selected if m.family == f) for f in families]
    if args.models:
        names = set(args.models.split(","))
        selected = [m for m in selected if m.name in names]

    with contextlib.ExitStack() as stack:
        if args.keep is not None:
            workdir = args.keep
            workdir.mkdir(parents=True, exist_ok=True)
        else:
            workdir = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="aurora-untuned-")))
        records = []
        t_start = time.perf_counter()
        for model in selected:
            model.save(workdir / f"{model.name}.npz")
            poles = model.poles()
            record: dict[str, Any] = {
                "name": model.name, "family": model.family, "description": model.description,
                "n": model.n, "m": model.B.shape[1], "p": model.C.shape[0], "descriptor": model.E is not None,
                "max_real_pole": model.max_real_pole(), "min_real_pole": float(np.min(poles.real)),
                "min_damping_ratio": float(np.min(-poles.real / np.abs(poles))),
            }
            print(f"[{time.perf_counter() - t_start:7.1f}s] {model.name} (N={model.n}): designed once", file=sys.stderr)
            record["designed_once"] = run_model(model, workdir, None)
            if not args.no_loop:
                print(f"[{time.perf_counter() - t_start:7.1f}s] {model.name}: design loop", file=sys.stderr)
                record["design_loop"] = run_model(model, workdir, args.iterations)
            records.append(record)
        report = {
            "rule": "status ok AND no failed check in data.checks / rom.validation / control.verification AND "
                    "every evaluation scenario stable with finite J_track",
            "design": {"system": "matrix_file", "data": "excitation: auto", "rom": "balanced_truncation {}",
                       "control": "lqr {}", "evaluation": "default scenarios, reference_design: full_order",
                       "design_loop": None if args.no_loop else {"iterations": args.iterations}},
            "models": records,
            "summary": {"designed_once": _summary(records, "designed_once")}
            | ({} if args.no_loop else {"design_loop": _summary(records, "design_loop")}),
            "seconds": round(time.perf_counter() - t_start, 1),
        }
    print(json.dumps(report, indent=2, ensure_ascii=False))


if __name__ == "__main__":
    main()
