"""Linear MPC solve time per closed-loop step: DAQP (the default), Clarabel on a working set, and
cvxpy (compiled once / rebuilt).

Usage: ``python benchmarks/bench_mpc.py [--system random|rail] [--steps 250] [--sparse-steps 50]
[--seed 0] [--constraint-horizon 10]``. Constraint sets: input box only (``box_only``), and for
each of two output bands (below) input box + soft output bounds at every prediction step 1..Np
(``box_and_soft_outputs_full``) and on the constraint horizon, steps {1..N_y} ∪ {Np}
(``box_and_soft_outputs_Ny``, default N_y = Nc, :func:`aurora_flow.algorithms.mpc.output_constraint_steps`).
Every mode of one constraint set solves the same QP (same constrained steps, same band).

Output bands (the same rule for both systems; neither is tuned to the timing target):
- ``band_steady_1.2x``: y_lim = 1.2 × the largest steady output |Cd Nx y_ref| over all
  references, the same for every output. On rail the saturating transients overshoot it
  nearly all the time (violated in ≈ 98 % of the closed-loop steps): the L∞ slack is then
  always positive and many rows sit at it — an honest worst case, but a degenerate one.
- ``band_clip_0.8x_box_only_peak``: y_lim_j = 0.8 × max_k |y_j,k| of the box-only daqp
  closed loop of the same scenario (same references, noise and input box), per output j
  (:func:`clipping_band`). By construction the band binds exactly where output constraints
  usually matter — at the transient peaks, cut by 20 % — and is inactive in between, so it
  measures the usual case. Whether the cut peaks can be met with the input box is reported,
  not assumed (``plan_slack_positive_fraction``, ``closed_loop_*``): on random the plans meet
  it (slack 0; closed-loop excursions ≤ 0.07 come from the process noise), on rail the peaks
  (≈ 10× the steady outputs, input-limited) cannot be cut by 20 % within the input box, so
  whenever it binds (≈ 40 % of the steps) the slack is positive — but the working set is
  empty in most steps.
Sizes: r = 20 states, m = 7 inputs, p = 6 soft-constrained outputs, Np = 30, Nc = 10.

Systems:
- ``random``: a random stable discrete system (real Schur blocks, |λ| ∈ [0.5, 0.98]);
- ``rail``: a POD-Galerkin ROM (r = 20) of the steel-profile model rail_1357 (E x' = A x + B u,
  7 inputs, 6 outputs) from an implicit-Euler simulation with random piecewise-constant
  inputs, ZOH-discretised at Ts = 10 s; needs the benchmark matrices (AURORA_DATA_DIR or
  ../shared/benchmarks).

Each mode runs the same closed loop (piecewise-constant output references through the
tracking feed-forward, input box ±u_lim active in the transients, soft output bounds,
small process noise) and times every MPC call:
- ``daqp``: :class:`LinearMPC` production path (DAQP's dual active-set method on the full QP,
  set up once and warm-started from the previous step's active set);
- ``direct``: :class:`LinearMPC` interior-point path (Clarabel on the input box plus a working
  set of soft output rows, constraint generation; q/b updated per step, set up anew only when
  the working set changes);
- ``direct_all_rows``: the same with every output row in every solve (the full QP, Clarabel
  set up once) — shows what the dense output rows cost;
- ``cvxpy_param``: the same condensed QP as a DPP cvxpy Problem with Parameters, compiled once
  (first solve excluded from the statistics and reported as ``compile_seconds``);
- ``cvxpy_rebuilt``: the condensed QP rebuilt as a new cvxpy Problem (constants) every step;
- ``cvxpy_sparse_param``: the textbook non-condensed form (states as variables, dynamics as
  equality constraints, same move blocking), Parameters, compiled once.
All Clarabel solves use :data:`CLARABEL_SETTINGS`. Prints one JSON object with median / p95 /
max milliseconds per step, the largest input difference of each mode against ``daqp`` over
the run and, for LinearMPC's modes, the median iterations per step (DAQP active-set or
Clarabel interior-point iterations), mean solves per step and median / max output rows in
the final QP (direct: the working set; daqp: the active rows). For the soft-output sets,
``band_violation`` (daqp mode) gives: ``plan_bound_active_fraction``, the fraction of steps
whose plan has some output row at its bound (|y_j,i| ≥ y_lim_j + ε_j − 1e-5·(1 + y_lim_j) at a
constrained step i); ``plan_slack_positive_fraction``, the fraction with ε > 1e-5·(1 + y_lim)
(band out of reach in the plan); the closed-loop violation dist(y_k, [−y_lim, y_lim]) of the
true (model) outputs, max over outputs, then max / mean over the run, the number and fraction
of steps with a violation; and, for N_y < Np, the violation of the plans at the unconstrained
prediction steps N_y+1..Np−1 beyond the slack ε (max / mean over plans). ``summary_median_ms``
collects the medians of every mode and the daqp and direct paths' diagnostics per set.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from aurora_flow.algorithms.lqr import state_weight_from_snapshots, tracking_feedforward
from aurora_flow.algorithms.mpc import (
    CLARABEL_SETTINGS,
    LinearMPC,
    condense_prediction,
    output_constraint_steps,
)

R_ORDER, M_IN, P_OUT, NP, NC = 20, 7, 6, 30, 10
STEADY_FACTOR = 1.2  # band a: 1.2 × the largest steady output over all references
CLIP_FACTOR = 0.8  # band b: 0.8 × the per-output peak of the box-only closed loop
ACTIVE_TOL = 1e-5  # a planned output is "at its limit" within ACTIVE_TOL·(1 + y_lim)


def random_system(rng: np.random.Generator) -> dict:
    """Random stable (Ad, Bd, Cd): orthogonal similarity of real Schur 2×2 rotation blocks."""
    blocks = []
    for _ in range(R_ORDER // 2):
        rad, ang = rng.uniform(0.5, 0.98), rng.uniform(0.0, 0.6)
        blocks.append(rad * np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]]))
    U, _ = np.linalg.qr(rng.standard_normal((R_ORDER, R_ORDER)))
    Ad = U @ sla.block_diag(*blocks) @ U.T
    Bd = 0.3 * rng.standard_normal((R_ORDER, M_IN))
    Cd = rng.standard_normal((P_OUT, R_ORDER))
    return {"Ad": Ad, "Bd": Bd, "Cd": Cd, "Q": np.eye(R_ORDER), "Ts": 1.0,
            "description": "random stable system, |eig(Ad)| in [0.5, 0.98]"}  # fmt: skip


def rail_rom(rng: np.random.Generator, data_dir: Path) -> dict:
    """POD-Galerkin ROM of rail_1357 with the paper's snapshot-variance state weight."""
    import scipy.io as sio
    import scipy.sparse.linalg as spla

    d = data_dir / "rail_1357"
    A = sio.mmread(d / "rail_1357_c60.A").tocsc()
    E = sio.mmread(d / "rail_1357_c60.E").tocsc()
    B = sio.mmread(d / "rail_1357_c60.B").toarray()
    C = sio.mmread(d / "rail_1357_c60.C").toarray()
    h, steps, hold = 1.0, 3000, 100  # implicit Euler: (E − hA) x+ = E x + h B u
    lu = spla.splu((E - h * A).tocsc())
    x = np.zeros(A.shape[0])
    snaps = np.empty((A.shape[0], steps))
    u = np.zeros(B.shape[1])
    for k in range(steps):
        if k % hold == 0:
            u = rng.uniform(-1.0, 1.0, B.shape[1])
        x = lu.solve(E @ x + h * (B @ u))
        snaps[:, k] = x
    Phi = np.linalg.svd(snaps, full_matrices=False)[0][:, :R_ORDER]
    Er, Ar = Phi.T @ (E @ Phi), Phi.T @ (A @ Phi)
    Ac, Bc = np.linalg.solve(Er, Ar), np.linalg.solve(Er, Phi.T @ B)
    Ts = 10.0
    M = sla.expm(np.block([[Ac, Bc], [np.zeros((M_IN, R_ORDER + M_IN))]]) * Ts)
    Qr = state_weight_from_snapshots(snaps, Phi)
    Qr = Qr / np.abs(np.linalg.eigvalsh(Qr)).max()
    return {"Ad": M[:R_ORDER, :R_ORDER], "Bd": M[:R_ORDER, R_ORDER:], "Cd": C @ Phi, "Q": Qr,
            "Ts": Ts, "description": "POD-Galerkin ROM (r=20) of rail_1357, ZOH Ts=10 s, "
            "Qr = Phi^T diag(1/Var x) Phi (normalised)"}  # fmt: skip


def scenario(sys: dict, steps: int, rng: np.random.Generator) -> dict:
    """References, noise and the constraint levels shared by all modes."""
    Ad, Bd, Cd = sys["Ad"], sys["Bd"], sys["Cd"]
    Nx, Nu = tracking_feedforward(Ad, Bd, Cd)
    refs = rng.uniform(-1.0, 1.0, (steps // 50 + 1, P_OUT))
    u_ss_all = np.array([Nu @ r for r in refs])
    u_lim = 0.6 * np.abs(u_ss_all).max()  # steady inputs feasible, transients saturate
    y_ss = np.array([Cd @ (Nx @ r) for r in refs])
    y_lim_steady = np.full(Cd.shape[0], STEADY_FACTOR * np.abs(y_ss).max())
    noise = 0.02 * np.abs(u_ss_all).max() * rng.standard_normal((steps, Bd.shape[1]))
    return {"Nx": Nx, "Nu": Nu, "refs": refs, "u_lim": u_lim, "y_lim_steady": y_lim_steady,
            "noise": noise}  # fmt: skip


def clipping_band(box_only_outputs: np.ndarray) -> np.ndarray:
    """Band b: y_lim_j = CLIP_FACTOR · max_k |y_j,k| of the box-only closed loop, per output j.

    ``box_only_outputs`` (steps, p): model outputs of the daqp box-only run of the same
    scenario (same references, noise, input box). Shape → (p,).
    """
    return CLIP_FACTOR * np.abs(box_only_outputs).max(axis=0)


def sparse_param_problem(sys: dict, R: np.ndarray, P: np.ndarray, sc: dict, rho: float,
                         steps: np.ndarray):
    """Non-condensed DPP form: states as variables, dynamics as equalities, same blocking,
    soft output bounds at the same prediction steps ``steps`` (1-based)."""
    Ad, Bd, Cd, Q = sys["Ad"], sys["Bd"], sys["Cd"], sys["Q"]
    n, m = Bd.shape
    X, U = cp.Variable((NP + 1, n)), cp.Variable((NC, m))
    eps = cp.Variable(P_OUT, nonneg=True)
    r0, rss, uss = cp.Parameter(n), cp.Parameter(n), cp.Parameter(m)

    def sqrt_psd(M):  # sum_squares(S x) keeps the problem DPP (quad_form of x − p does not)
        w, V = np.linalg.eigh(0.5 * (M + M.T))
        return (V * np.sqrt(np.maximum(w, 0.0))) @ V.T

    Qh, Rh, Ph = sqrt_psd(Q), sqrt_psd(R), sqrt_psd(P)
    cons, cost = [X[0] == r0], 0
    for i in range(NP):
        ui = U[min(i, NC - 1)]
        cons += [X[i + 1] == Ad @ X[i] + Bd @ ui]
        if sc["with_outputs"] and i + 1 in steps:
            cons += [cp.abs(Cd @ X[i + 1]) <= sc["y_lim"] + eps]
        cost += cp.sum_squares(Qh @ (X[i] - rss)) + cp.sum_squares(Rh @ (ui - uss))
    cons += [cp.abs(U) <= sc["u_lim"]]
    cost += cp.sum_squares(Ph @ (X[NP] - rss))
    if sc["with_outputs"]:
        cost += rho * (cp.sum(eps) + cp.sum_squares(eps))
    return cp.Problem(cp.Minimize(cost), cons), (r0, rss, uss), U


def run(sys: dict, sc: dict, mode: str, steps: int) -> dict:
    """Closed loop of ``steps`` MPC calls in ``mode``; per-step wall times and inputs."""
    Ad, Bd, Cd, Q = sys["Ad"], sys["Bd"], sys["Cd"], sys["Q"]
    R, rho = 0.1 * np.eye(M_IN), 1e4
    direct = mode in ("daqp", "direct", "direct_all_rows")  # LinearMPC's own solve paths
    soft = {"output_matrix": Cd, "y_min": -sc["y_lim"], "y_max": sc["y_lim"]} if sc["with_outputs"] else {}
    mpc = LinearMPC(Ad, Bd, Q, R, Np=NP, Nc=NC, u_min=-sc["u_lim"], u_max=sc["u_lim"],
                    slack_weight=rho, backend=mode if mode == "daqp" else "direct" if direct else "cvxpy",
                    working_set=mode != "direct_all_rows", constraint_horizon=sc["N_y"],
                    **soft)  # fmt: skip
    sparse = None
    if mode == "cvxpy_sparse_param":
        sparse = sparse_param_problem(sys, R, mpc.P_terminal, sc, rho, set(mpc.qp.output_steps.tolist()))
    qp = mpc.qp
    free = np.setdiff1d(np.arange(1, NP + 1), qp.output_steps)  # unconstrained prediction steps
    r = np.zeros(Ad.shape[0])
    times, inputs, active, compile_s, diag = [], [], 0, float("nan"), []
    y_viol, plan_viol, outputs, plan_active, slack_active = [], [], [], 0, 0
    con = qp.output_steps
    for k in range(steps + 1):  # step 0 is a warm-up (cvxpy compiles there)
        y_ref = sc["refs"][k // 50]
        r_ss, u_ss = sc["Nx"] @ y_ref, sc["Nu"] @ y_ref
        t0 = time.perf_counter()
        if mode in ("daqp", "direct", "direct_all_rows", "cvxpy_param"):
            u = mpc.solve(r, r_ss, u_ss)
        elif mode == "cvxpy_rebuilt":
            z = cp.Variable(qp.H.shape[0])
            g = qp.linear_term(r, r_ss, u_ss, None)
            prob = cp.Problem(cp.Minimize(0.5 * cp.quad_form(z, cp.psd_wrap(qp.H)) + g @ z),
                              [qp.A_ineq @ z <= qp.rhs(r)])  # fmt: skip
            prob.solve(solver="CLARABEL", **CLARABEL_SETTINGS)
            u = z.value[:M_IN]
        else:
            prob, (p_r0, p_rss, p_uss), U = sparse
            p_r0.value, p_rss.value, p_uss.value = r, r_ss, u_ss
            prob.solve(solver="CLARABEL", **CLARABEL_SETTINGS)
            u = U.value[0]
        dt = time.perf_counter() - t0
        if k == 0:
            compile_s = dt
        else:
            times.append(dt)
            inputs.append(u)
            diag.append((mpc.last_iterations, mpc.last_rounds, mpc.last_working_set))
            active += bool(np.any(np.abs(u) >= sc["u_lim"] * (1 - 1e-6)))
            if direct and sc["with_outputs"] and mpc.last_inputs is not None:
                Sx, Gamma = sc["prediction"]
                Y = (Sx @ r + Gamma @ mpc.last_inputs.ravel()).reshape(NP, -1) @ Cd.T
                reach = sc["y_lim"] + mpc.last_slack  # the plan's bound, slack included
                gap = reach - np.abs(Y[con - 1])
                plan_active += bool(np.any(gap <= ACTIVE_TOL * (1.0 + sc["y_lim"])))
                slack_active += bool(np.any(mpc.last_slack > ACTIVE_TOL * (1.0 + sc["y_lim"])))
                if free.size:
                    excess = np.abs(Y[free - 1]) - reach
                    plan_viol.append(max(float(excess.max()), 0.0))
        r = Ad @ r + Bd @ (u + sc["noise"][k % steps])
        if k:
            outputs.append(Cd @ r)
            if sc["with_outputs"]:
                y_viol.append(max(float((np.abs(outputs[-1]) - sc["y_lim"]).max()), 0.0))
    ms = 1e3 * np.array(times)
    out = {
        "median_ms": round(float(np.median(ms)), 3),
        "p95_ms": round(float(np.percentile(ms, 95)), 3),
        "max_ms": round(float(ms.max()), 3),
        "compile_or_first_step_ms": round(1e3 * compile_s, 1),
        "steps_timed": len(times),
        "steps_with_saturated_input": int(active),
        "fallback_events": len([e for e in mpc.events if e["kind"] == "fallback"]),
        "_inputs": np.array(inputs),
        "_outputs": np.array(outputs),
    }
    if sc["with_outputs"] and mode == "daqp":  # the other modes follow it to solver tolerance
        yv = np.array(y_viol)
        out["band_violation"] = {"closed_loop_max": round(float(yv.max()), 4),
                                 "closed_loop_mean": round(float(yv.mean()), 4),
                                 "closed_loop_steps_violated": int(np.sum(yv > 1e-9)),
                                 "closed_loop_fraction_violated": round(float(np.mean(yv > 1e-9)), 3),
                                 "plan_bound_active_fraction": round(plan_active / len(times), 3),
                                 "plan_slack_positive_fraction": round(slack_active / len(times), 3)}  # fmt: skip
        if plan_viol:
            out["band_violation"].update({"plan_unconstrained_steps_max": round(max(plan_viol), 4),
                                          "plan_unconstrained_steps_mean": round(float(np.mean(plan_viol)), 4)})  # fmt: skip
    if direct:
        it, rounds, ws = np.array(diag).T
        out.update({"iterations_median": float(np.median(it)),
                    "solves_per_step_mean": round(float(rounds.mean()), 3),
                    "output_rows_in_qp_median": float(np.median(ws)),
                    "output_rows_in_qp_max": int(ws.max()),
                    "output_rows_total": mpc.qp.n_output_rows})  # fmt: skip
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--system", choices=["random", "rail"], default="random")
    parser.add_argument("--steps", type=int, default=250, help="timed closed-loop steps (>= 200)")
    parser.add_argument("--sparse-steps", type=int, default=50,
                        help="timed steps of the (slow) non-condensed cvxpy form")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--constraint-horizon", type=int, default=NC,
                        help="N_y of the constrained-horizon set (bounds at steps 1..N_y and Np)")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    if args.system == "random":
        sys = random_system(rng)
    else:
        root = Path(__file__).resolve().parents[1]
        data = Path(os.environ.get("AURORA_DATA_DIR", root.parent / "shared" / "benchmarks"))
        t0 = time.perf_counter()
        sys = rail_rom(rng, data)
        sys["rom_build_seconds"] = round(time.perf_counter() - t0, 2)
    sc = scenario(sys, args.steps, rng)
    sc["prediction"] = condense_prediction(sys["Ad"], sys["Bd"], NP, NC)
    modes = ("daqp", "direct", "direct_all_rows", "cvxpy_param", "cvxpy_rebuilt", "cvxpy_sparse_param")

    def run_set(with_outputs: bool, N_y: int | None, y_lim: np.ndarray | None) -> tuple[dict, np.ndarray]:
        sc["with_outputs"], sc["N_y"], sc["y_lim"] = with_outputs, N_y, y_lim
        res = {}
        for mode in modes:
            steps = args.sparse_steps if mode == "cvxpy_sparse_param" else args.steps
            res[mode] = run(sys, sc, mode, steps)
        ref = res["daqp"].pop("_inputs")
        outputs = res["daqp"].pop("_outputs")
        for name in modes[1:]:
            u = res[name].pop("_inputs")
            res[name].pop("_outputs")
            res[name]["max_input_diff_vs_daqp"] = float(np.abs(u - ref[: len(u)]).max())
        if with_outputs:
            steps = output_constraint_steps(NP, N_y)
            res["constrained_steps"] = f"{steps.size} of {NP}: " + (
                "all" if steps.size == NP else f"1..{N_y} and {NP}")
        return res, outputs

    box, box_outputs = run_set(False, None, None)
    bands = {
        f"band_steady_{STEADY_FACTOR}x": (
            sc["y_lim_steady"], f"y_lim = {STEADY_FACTOR} x max |steady output| over the references "
            "(same for every output); out of reach through the saturating transients on rail"),
        f"band_clip_{CLIP_FACTOR}x_box_only_peak": (
            clipping_band(box_outputs), f"y_lim_j = {CLIP_FACTOR} x max_k |y_j,k| of the box-only "
            "closed loop (per output): clips the transient peaks"),
    }  # fmt: skip
    results, summary = {"box_only": box}, {"box_only": {m: box[m]["median_ms"] for m in modes}}
    for band, (y_lim, rule) in bands.items():
        results[band] = {"rule": rule, "y_lim": [round(float(v), 4) for v in y_lim]}
        for label, N_y in (("box_and_soft_outputs_full", None),
                           (f"box_and_soft_outputs_Ny{args.constraint_horizon}", args.constraint_horizon)):  # fmt: skip
            res, _ = run_set(True, N_y, y_lim)
            results[band][label] = res
            summary[f"{band}/{label}"] = {m: res[m]["median_ms"] for m in modes} | {
                "daqp_p95_ms": res["daqp"]["p95_ms"],
                "daqp_iterations_median": res["daqp"]["iterations_median"],
                "daqp_active_rows_median": res["daqp"]["output_rows_in_qp_median"],
                "direct_p95_ms": res["direct"]["p95_ms"],
                "direct_iterations_median": res["direct"]["iterations_median"],
                "direct_solves_per_step": res["direct"]["solves_per_step_mean"],
                "direct_rows_median": res["direct"]["output_rows_in_qp_median"],
                "plan_bound_active_fraction": res["daqp"]["band_violation"]["plan_bound_active_fraction"],
                "closed_loop_fraction_violated": res["daqp"]["band_violation"]["closed_loop_fraction_violated"],
            }  # fmt: skip
    out = {
        "benchmark": "linear MPC solve time per closed-loop step",
        "system": sys["description"],
        "sizes": {"r": R_ORDER, "m": M_IN, "p_soft": P_OUT, "Np": NP, "Nc": NC,
                  "decision_variables": f"{NC * M_IN} inputs (+{P_OUT} slacks)",
                  "inequality_rows": f"{2 * NC * M_IN} box (+{P_OUT} + 2·{P_OUT}·(constrained steps) soft)"},
        "load_average_1min": round(os.getloadavg()[0], 2),  # fmt: skip
        "spectral_radius_Ad": round(float(np.abs(np.linalg.eigvals(sys["Ad"])).max()), 6),
        "target_median_ms": 2.0,
        "summary_median_ms": summary,
        "results": results,
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "cvxpy": cp.__version__},  # fmt: skip
    }
    if "rom_build_seconds" in sys:
        out["rom_build_seconds"] = sys["rom_build_seconds"]
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
