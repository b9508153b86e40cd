"""NMPC solve time per closed-loop step: real-time iteration (condensed Gauss–Newton QP), IPOPT.

Usage: ``python benchmarks/bench_nmpc_rti.py [--steps 200] [--horizon 20] [--seed 0]
[--qp-solver daqp]``. System (:func:`random_quadratic_model`, fixed seed): a random stable
quadratic model r_{k+1} = A r + B u + H (r ⊗ r), y = C r with r = 20 states, m = 4 inputs,
p = 4 outputs — A an orthogonal similarity of real Schur 2×2 rotation blocks, |λ| ∈ [0.5, 0.95];
B = 0.3·N(0, 1), C = N(0, 1), H = η/√r·N(0, 1) with η = ``QUAD_SCALE`` (so that
‖H(r ⊗ r)‖ ≈ η‖r‖²; the ratio to ‖A r‖ at the targets is reported as ``nonlinearity``).

Scenario, the same for both modes: piecewise-constant targets (new every 50 steps), each an
equilibrium of the nonlinear model — u_ss uniform in [−0.2, 0.2]^m, r_ss the fixed point of
F(·, u_ss) reached by Newton from 0 (:func:`steady_target`; ‖r_ss‖ ≈ 1–2, stable there), and
y_ref = C r_ss; input box |u| ≤ u_lim = 1.2 · max |u_ss| (the steps to a new target saturate
it); soft output band |y| ≤ 1.2 · max |y_ref|; rate weight S = 0.01 I; Q = I, R = 0.1 I, P =
the DARE solution of the linearization at the origin (state weight Cᵀ Q C + 1e-6 I). Each mode
(``rti``: one Gauss–Newton step per sample, :class:`NonlinearMPC` defaults; ``ipopt``: the full
NLP, exact Hessian) runs its own closed loop on the model itself (no noise, no mismatch) from
r = 0, and every ``solve`` is timed; along the RTI loop a second IPOPT controller solves the same
problem at the same states (same targets, u_prev = the applied input), so that RTI's
suboptimality is measured without the drift between two closed loops.

Prints one JSON document: per mode the median / p95 / max milliseconds per step (the first call
separately), mean iterations (RTI: Gauss–Newton steps, and QP iterations where the plugin
reports them; IPOPT: interior-point iterations), failed solves, steps with a saturated input
and with a positive slack, and the final tracking error; then the per-step input difference
max_j |u_rti − u_ipopt| at the same states and between the two closed loops (max, median, and
max outside the first ``SETTLE`` steps after each target change, where one Gauss–Newton step
from the plan for the old target is furthest from the optimum), and the RTI target (median
≤ 10 ms). BLAS runs single-threaded.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import json
import os
import platform
import sys

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import casadi
import numpy as np
import scipy.linalg as sla
from scipy.optimize import root

from aurora_flow.algorithms.lqr import dlqr
from aurora_flow.algorithms.nmpc import DiscreteModel, NonlinearMPC, quadratic_model

R_ORDER, M_IN, P_OUT = 20, 4, 4
QUAD_SCALE = 0.05  # η: ‖H (r ⊗ r)‖ ≈ η ‖r‖²
U_AMP = 0.2  # steady inputs uniform in [−U_AMP, U_AMP]^m
REF_HOLD = 50  # steps per target
SETTLE = 5  # steps after a target change excluded from the settled input difference
TARGET_MEDIAN_MS = 10.0


def random_quadratic_model(rng: np.random.Generator) -> tuple[DiscreteModel, dict]:
    """Random stable quadratic model and its matrices (A, B, C, H)."""
    blocks = []
    for _ in range(R_ORDER // 2):
        rad, ang = rng.uniform(0.5, 0.95), rng.uniform(0.0, 0.6)
        blocks.append(rad * np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]]))
    U, _ = np.linalg.qr(rng.standard_normal((R_ORDER, R_ORDER)))
    A = U @ sla.block_diag(*blocks) @ U.T
    B = 0.3 * rng.standard_normal((R_ORDER, M_IN))
    C = rng.standard_normal((P_OUT, R_ORDER))
    H = QUAD_SCALE / np.sqrt(R_ORDER) * rng.standard_normal((R_ORDER, R_ORDER**2))
    return quadratic_model(A, B, C, H), {"A": A, "B": B, "C": C, "H": H}


def steady_target(model: DiscreteModel, u_ss: np.ndarray) -> np.ndarray:
    """Equilibrium r_ss = F(r_ss, u_ss), by Newton's method (MINPACK hybrid) from r = 0."""
    sol = root(lambda r: model.step(r, u_ss) - r, np.zeros(model.n_states), tol=1e-14)
    if np.abs(model.step(sol.x, u_ss) - sol.x).max() > 1e-10:  # residual, not MINPACK's xtol flag
        raise RuntimeError(f"no equilibrium found for u_ss = {u_ss}: {sol.message}")
    return sol.x


@contextlib.contextmanager
def c_stdout_to_stderr():
    """Send file descriptor 1 to stderr, so that C libraries' prints (qpOASES's banner) cannot
    mix into the JSON on stdout; C stdio buffers are flushed before it is restored."""
    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        libc.fflush(None)
        os.dup2(saved, 1)
        os.close(saved)


def make_mpc(model: DiscreteModel, mats: dict, sc: dict, mode: str, horizon: int,
             qp_solver: str) -> NonlinearMPC:  # fmt: skip
    """The scenario's controller (weights, terminal cost, bounds) in ``mode``."""
    Q, R, C = np.eye(P_OUT), 0.1 * np.eye(M_IN), mats["C"]
    P = dlqr(mats["A"], mats["B"], C.T @ Q @ C + 1e-6 * np.eye(R_ORDER), R).P
    return NonlinearMPC(model, horizon, Q, R, P, S=0.01 * np.eye(M_IN),
                        u_bounds=(-sc["u_lim"], sc["u_lim"]), y_bounds=(-sc["y_lim"], sc["y_lim"]),
                        mode=mode, qp_solver=qp_solver)  # fmt: skip


def run(mpc: NonlinearMPC, sc: dict, steps: int, shadow: NonlinearMPC | None = None) -> dict:
    """Closed loop of ``steps`` calls of ``mpc`` on its model; per-step wall times and inputs.

    ``shadow``: a second controller solving the same problem at every state of this loop (same
    targets, u_prev = the applied input); its inputs are recorded, not applied.
    """
    model = mpc.model
    r, u_prev = np.zeros(R_ORDER), None
    times, inputs, iters, qp_iters, shadow_inputs = [], [], [], [], []
    failed = saturated = slack_positive = 0
    for k in range(steps):
        j = k // REF_HOLD
        target = (sc["refs"][j], sc["u_ss"][j], sc["r_ss"][j])
        sol = mpc.solve(r, *target)
        if shadow is not None:
            shadow_inputs.append(shadow.solve(r, *target, u_prev=u_prev).u0)
        times.append(sol.solve_seconds)
        inputs.append(sol.u0)
        iters.append(sol.iterations)
        qp_iters.append(sol.qp_iterations)
        failed += not sol.converged
        saturated += bool(np.any(np.abs(sol.u0) >= sc["u_lim"] * (1 - 1e-9)))
        slack_positive += bool(np.any(sol.plan.slack > 1e-6))
        u_prev = sol.u0
        r = model.step(r, sol.u0)
    ms = 1e3 * np.array(times[1:])
    y_err = np.abs(model.output(r) - sc["refs"][(steps - 1) // REF_HOLD]).max()
    out = {
        "median_ms": round(float(np.median(ms)), 3),
        "p95_ms": round(float(np.percentile(ms, 95)), 3),
        "max_ms": round(float(ms.max()), 3),
        "first_solve_ms": round(1e3 * times[0], 3),
        "mean_iterations": round(float(np.mean(iters)), 3),
        "failed_solves": int(failed),
        "steps_with_saturated_input": int(saturated),
        "steps_with_positive_slack": int(slack_positive),
        "final_tracking_error": float(y_err),
        "_inputs": np.array(inputs),
        "_shadow_inputs": np.array(shadow_inputs),
    }
    if mpc.mode == "rti":
        out["qp_solver"] = mpc.qp_solver
        out["mean_qp_iterations"] = (round(float(np.mean(qp_iters)), 3) if min(qp_iters) >= 0
                                     else "not reported by the CasADi plugin")  # fmt: skip
    return out


def diff_stats(u_a: np.ndarray, u_b: np.ndarray, settled: np.ndarray) -> dict:
    """Per-step input difference max_j |u_a − u_b|: max, median, max over the settled steps."""
    d = np.abs(u_a - u_b).max(axis=1)
    settled_key = f"max_from_{SETTLE}_steps_after_each_target_change"
    return {"max": float(d.max()), "median": float(np.median(d)),
            settled_key: float(d[settled].max())}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200, help="closed-loop steps per mode")
    parser.add_argument("--horizon", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--qp-solver", default="daqp", help="CasADi conic plugin of the RTI mode")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    model, mats = random_quadratic_model(rng)
    u_ss = rng.uniform(-U_AMP, U_AMP, (args.steps // REF_HOLD + 1, M_IN))
    r_ss = np.array([steady_target(model, u) for u in u_ss])
    refs = r_ss @ mats["C"].T
    quad = [np.linalg.norm(mats["H"] @ np.kron(r, r)) / np.linalg.norm(mats["A"] @ r) for r in r_ss]
    eye = np.eye(R_ORDER)
    jac_radius = [max(abs(np.linalg.eigvals(mats["A"] + mats["H"] @ (np.kron(eye, r[:, None])
                                                                    + np.kron(r[:, None], eye)))))
                  for r in r_ss]  # spectral radius of ∂F/∂r = A + H (I ⊗ r + r ⊗ I) at the targets
    sc = {"refs": refs, "r_ss": r_ss, "u_ss": u_ss, "u_lim": 1.2 * float(np.abs(u_ss).max()),
          "y_lim": 1.2 * float(np.abs(refs).max())}  # fmt: skip
    def controller(mode: str) -> NonlinearMPC:
        return make_mpc(model, mats, sc, mode, args.horizon, args.qp_solver)

    with c_stdout_to_stderr():
        results = {"rti": run(controller("rti"), sc, args.steps, shadow=controller("ipopt")),
                   "ipopt": run(controller("ipopt"), sc, args.steps)}  # fmt: skip
    u_rti, u_opt = results["rti"].pop("_inputs"), results["rti"].pop("_shadow_inputs")
    u_ipopt = results["ipopt"].pop("_inputs")
    results["ipopt"].pop("_shadow_inputs")
    settled = np.arange(args.steps) % REF_HOLD >= SETTLE
    out = {
        "benchmark": "NMPC solve time per closed-loop step, RTI vs IPOPT",
        "system": "random stable quadratic model, |eig(A)| in [0.5, 0.95], "
                  f"H scale {QUAD_SCALE}/sqrt(r)",
        "sizes": {"r": R_ORDER, "m": M_IN, "p": P_OUT, "horizon": args.horizon, "steps": args.steps,
                  "qp_variables": args.horizon * M_IN + P_OUT,
                  "qp_soft_rows": 2 * args.horizon * P_OUT},  # fmt: skip
        "nonlinearity": {
            "median_quadratic_over_linear_at_targets": round(float(np.median(quad)), 4),
            "max_quadratic_over_linear_at_targets": round(float(np.max(quad)), 4),
            "max_spectral_radius_dF_dr_at_targets": round(float(np.max(jac_radius)), 4),
            "target_state_norms": [round(float(np.linalg.norm(r)), 3) for r in r_ss],
        },
        "u_lim": round(sc["u_lim"], 4),
        "y_lim": round(sc["y_lim"], 4),
        "results": results,
        "max_input_diff_rti_vs_ipopt_same_states": float(np.abs(u_rti - u_opt).max()),
        "input_diff_rti_vs_ipopt": {
            "same_states": diff_stats(u_rti, u_opt, settled),
            "own_closed_loops": diff_stats(u_rti, u_ipopt, settled),
        },
        "target_median_ms": TARGET_MEDIAN_MS,
        "rti_meets_target": results["rti"]["median_ms"] <= TARGET_MEDIAN_MS,
        "load_average_1min": round(os.getloadavg()[0], 2),
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "casadi": casadi.__version__},  # fmt: skip
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
