"""Fault injection for the routing experiment (paper Sec. 5, "Diagnostic Routing Validation").

A trial is one supervised evaluation scenario with a :class:`~aurora_flow.supervision.runtime.FaultPlan`
starting at ``onset`` (after the classifier has calibrated τ on the healthy loop). Seeds vary the
measurement noise, the forcing direction and the ramp's sign; ``magnitude`` ∈ {1, 2, …} scales
the injection:

- **C1**: forcing w(t) = a sin(ω t) through G = (I − ΦΦᵀ) g / ‖(I − ΦΦᵀ) g‖ (g Gaussian, seeded),
  so the forcing enters only directions orthogonal to span(Φ). ω = 2π / (4 W Ts) (a period of
  four windows); a is set so that the forced output amplitude ‖C (jωE − A)⁻¹ G‖ a equals
  0.5·magnitude·max|y_ref| (one complex solve of the full model).
- **C2**: θ(t) = θ₀ (1 ± α (t − t_onset)) on a physical parameter (``parameter``, default the
  system's first), α such that the deviation reaches 0.2·magnitude after ``ramp_windows``
  windows, then held; the operators are updated every ``ramp_every`` steps. No forcing: the
  trajectory stays where the loop keeps it (the paper: "within span(Φ)").
- **C3**: actuator limits × 0.6 and, where the cut alone leaves the steady-state input
  u_ss = N_u y_ref inside the new limits, a reference shift y_ref ← c·y_ref so that u_ss needs
  (1 + 0.5·magnitude) times the remaining authority — the controller lacks the gain to track.
- **mixed**: C1 and C2 together (truth: C1, the primary source; whether C2 follows is reported).

Ground truth is the injected category; the prediction is the classifier's first decisive
diagnosis after onset.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from aurora_flow.contracts import Controller, LinearROM, LinearSystem
from aurora_flow.supervision.runtime import FaultPlan

CATEGORIES = ("C1", "C2", "C3", "mixed")


def orthogonal_forcing(rom: LinearROM, N: int, seed: int) -> np.ndarray:
    """G = (I − QQᵀ) g normalized, Q = orth(Φ), g ~ N(0, I) seeded. (N, 1). Cost O(N r)."""
    g = np.random.default_rng([seed, 101]).standard_normal(N)
    if rom.basis is not None:
        Q = np.linalg.qr(rom.basis)[0]
        for _ in range(2):
            g = g - Q @ (Q.T @ g)
    return (g / np.linalg.norm(g))[:, None]


def forced_gain(system: LinearSystem, G: np.ndarray, omega: float) -> float:
    """‖C (jωE − A)⁻¹ G‖₂ (one sparse LU of the complex pencil)."""
    A = sp.csc_matrix(system.A, dtype=complex)
    E = sp.identity(system.n, format="csc", dtype=complex) if system.E is None else sp.csc_matrix(system.E, dtype=complex)
    x = spla.spsolve((1j * omega) * E - A, G[:, 0].astype(complex))
    return float(np.linalg.norm(np.asarray(system.C @ x).ravel()))


def build_plan(fault: Mapping[str, Any], *, system: LinearSystem, rom: LinearROM, controller: Controller,
               Ts: float, n_steps: int, onset: int, window: int, Y_ref: np.ndarray,
               u_max: np.ndarray | None) -> FaultPlan:
    """The :class:`FaultPlan` of one trial (see the module docstring for the protocol)."""
    cat, seed, mag = fault["category"], int(fault.get("seed", 0)), float(fault.get("magnitude", 1))
    if cat not in CATEGORIES:
        raise ValueError(f"unknown fault category {cat!r} (expected one of {CATEGORIES})")
    kw: dict[str, Any] = {"category": cat, "onset": onset}
    ref_amp = float(np.max(np.abs(Y_ref))) or 1.0
    if cat in ("C1", "mixed"):
        G = orthogonal_forcing(rom, system.n, seed)
        omega = 2.0 * math.pi / (4 * window * Ts)
        gain = forced_gain(system, G, omega)
        a = 0.5 * mag * ref_amp / max(gain, 1e-300)
        t = np.arange(n_steps) * Ts
        W = np.where(np.arange(n_steps)[:, None] >= onset, a * np.sin(omega * (t - onset * Ts))[:, None], 0.0)
        kw |= {"G": G, "W": W}
    if cat in ("C2", "mixed"):
        param = fault.get("parameter") or (system.parameters[0].name if system.parameters else None)
        if param is None:
            raise ValueError(f"system {system.metadata.name!r} declares no physical parameter to ramp")
        sign = 1.0 if seed % 2 == 0 else -1.0
        ramp_steps = int(fault.get("ramp_windows", 40)) * max(1, window // 5)
        kw |= {"ramp_parameter": param, "ramp_rate": sign * 0.2 * mag / (ramp_steps * Ts),
               "ramp_every": int(fault.get("ramp_every", 10)), "ramp_steps": ramp_steps}
    if cat == "C3":
        if u_max is None:
            raise ValueError("C3 injection needs actuator limits (the system declares none)")
        factor = 0.6
        Nu = getattr(controller, "Nu", None)
        ref = 1.0
        if Nu is not None:
            u_ss = np.abs(np.asarray(Nu) @ Y_ref[-1])
            need = float(np.max(u_ss / (factor * np.abs(u_max))))
            target = 1.0 + 0.5 * mag
            if need < target and need > 0:
                ref = target / need
        kw |= {"limit_factor": factor, "reference_factor": ref}
    return FaultPlan(**kw)


def truth(category: str) -> str:
    """Ground-truth label of a trial (mixed: C1 is the primary source)."""
    return "C1" if category == "mixed" else category
