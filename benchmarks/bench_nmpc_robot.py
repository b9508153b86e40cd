"""NMPC solve time per control period on the rigid Panda: RTI on the symbolic-ABA ROM.

Usage: ``python benchmarks/bench_nmpc_robot.py [--horizons 10,20] [--control-period 0.005]
[--steps 1000] [--jit-flags ""]``. Model: the contract kit's Panda at 1 ms
(:func:`aurora_flow.testing.tiny_lagrangian`: the 7-DOF rigid Lagrangian ROM, r = 14, m = 7,
p = 14), training data from a 2 Hz computed-torque loop tracking a 0.1 rad sine on the full
flexible arm for 1 s. Controller: ``nonlinear_mpc`` with ``disturbance: input``,
``control_period`` (RK4 stages over it), ``symbolic: SX``, ρ = 3000, one Gauss–Newton step per
solve. Loop: the ROM as its own plant under a constant torque offset, tracking a 0.05 rad step
on every joint for ``--steps`` samples; every solve is timed.

The dominant cost is the stage linearization (the mapped Jacobians of the RK4 stage, ≈ 3·10⁵
SX instructions at one RK4 step per stage) in CasADi's virtual machine. ``--jit-flags`` (e.g.
``-O0``) also times that mapped Function JIT-compiled by the system C compiler, with the compile
time: the route to the issue's 10 ms median (not used by the plugin yet).

Prints one JSON document: per horizon the solve-time median / p95 / max (ms), solves,
fallbacks, the final tracking error, the stage-linearization time (VM, and JIT with its compile
seconds when asked) and the 10 ms target. BLAS runs single-threaded.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np

from aurora_flow import testing
from aurora_flow.algorithms.integrators import rk4
from aurora_flow.stages.plant import initial_state
from aurora_flow_plugins.controllers.computed_torque import ComputedTorque, ComputedTorqueParams
from aurora_flow_plugins.controllers.nonlinear_mpc import NMPCParams, NonlinearMPC

TARGET_MS = 10.0


def stage_linearization_ms(rom, control_period: float, substeps: int, horizon: int, jit_flags: str) -> dict:
    """Time of the mapped stage Jacobians (f, ∂f/∂r, ∂f/∂u over N + 1 stages), VM and JIT."""
    import casadi as ca

    n, m = rom.order, 7
    r, u = ca.SX.sym("r", n), ca.SX.sym("u", m)
    f = rk4(rom.rhs, r, u, control_period, substeps)
    outputs = [ca.densify(e) for e in (f, ca.jacobian(f, r), ca.jacobian(f, u))]
    R, U = np.zeros((n, horizon + 1)), np.zeros((m, horizon + 1))

    def timed(fn) -> float:
        fn(R, U)
        t0 = time.perf_counter()
        for _ in range(10):
            fn(R, U)
        return 1e3 * (time.perf_counter() - t0) / 10

    lin = ca.Function("lin", [r, u], outputs)
    out = {"instructions": int(lin.n_instructions()), "vm_ms": timed(lin.map(horizon + 1))}
    if jit_flags:
        t0 = time.perf_counter()
        opts = {"jit": True, "compiler": "shell", "jit_options": {"flags": jit_flags.split(), "verbose": False}}
        jitted = ca.Function("lin_jit", [r, u], outputs, opts).map(horizon + 1)
        jitted(R, U)
        out.update(jit_flags=jit_flags, jit_compile_s=time.perf_counter() - t0, jit_ms=timed(jitted))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizons", default="10,20")
    ap.add_argument("--control-period", type=float, default=0.005)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--jit-flags", default="")
    args = ap.parse_args()

    system, _, rom = testing.tiny_lagrangian()
    ct = ComputedTorque().design(rom, None, system.metadata, ComputedTorqueParams(bandwidth_hz=2.0))
    reference = {"kind": "sine", "amplitude": [0.1] * 7 + [0.0] * 7, "period": 1.0, "start": 0.0, "ramp": 0.3}
    data = testing.closed_loop_dataset(system, ct, reference, 1.0)
    offset = np.array([1.0, -1.0, 0.5, 0.5, -0.2, 0.2, 0.1])
    records = []
    for horizon in (int(h) for h in args.horizons.split(",")):
        params = NMPCParams(horizon=horizon, rho=3000.0, disturbance="input", disturbance_noise=1e-2,
                            control_period=args.control_period, symbolic="SX")
        t0 = time.perf_counter()
        ctrl = NonlinearMPC().design(rom, data, system.metadata, params)
        design_s = time.perf_counter() - t0
        policy = ctrl.policy()
        r = rom.project(initial_state(system))
        y_ref = rom.output(r) + np.concatenate([np.full(7, 0.05), np.zeros(7)])
        policy.reset(rom.output(r))
        for _ in range(args.steps):
            r = rom.step(r, policy.step(rom.output(r), y_ref) + offset)
        ms = np.array(policy.solve_seconds) * 1e3
        records.append({
            "horizon": horizon, "control_period": ctrl.control_period, "prediction_substeps": ctrl.substeps,
            "design_s": design_s, "solves": int(ms.size), "solve_ms_median": float(np.median(ms)),
            "solve_ms_p95": float(np.percentile(ms, 95)), "solve_ms_max": float(ms.max()),
            "fallbacks": len(policy.events), "final_error_rad": float(np.max(np.abs(rom.output(r) - y_ref)[:7])),
            "stage_linearization": stage_linearization_ms(rom, ctrl.control_period, ctrl.substeps, horizon,
                                                          args.jit_flags),
            "meets_target": bool(np.median(ms) <= TARGET_MS),
        })
    print(json.dumps({"benchmark": "nmpc_robot", "machine": platform.machine(), "cpus": os.cpu_count(),
                      "target_median_ms": TARGET_MS, "records": records}, indent=2))


if __name__ == "__main__":
    main()
