"""The paper's numbers, table by table, as it prints them: what ``aurora bench`` shows beside
its own measurements. They are claims to compare with, never inputs to any computation.

Keys are the benchmark keys of :mod:`aurora_flow.bench.catalog`; a value absent from the paper
is absent here (``None`` where the paper prints ✗ or ---).
"""

from __future__ import annotations

from typing import Any

#: Table "Benchmark systems"
SYSTEMS: dict[str, dict[str, Any]] = {
    "cdplayer": {"type": "linear", "origin": "ODE", "N": 120, "m": 2, "p": 2, "objective": "radial tracking"},
    "building": {"type": "linear", "origin": "ODE", "N": 48, "m": 1, "p": 1, "objective": "vibration suppression"},
    "iss1r": {"type": "linear", "origin": "ODE", "N": 270, "m": 3, "p": 3, "objective": "attitude tracking"},
    "iss12a": {"type": "linear", "origin": "ODE", "N": 1412, "m": 3, "p": 3, "objective": "robust attitude"},
    "steel_profile": {"type": "linear", "origin": "PDE", "N": 5177, "m": 7, "p": 6, "objective": "thermal regulation"},
    "panda": {"type": "nonlinear", "origin": "ODE", "N": 42, "m": 7, "p": 14, "objective": "trajectory tracking"},
    "tiago": {"type": "nonlinear", "origin": "ODE", "N": 156, "m": 8, "p": 14, "objective": "whole-body control"},
    "quadrotor": {"type": "nonlinear", "origin": "ODE", "N": 288, "m": 4, "p": 6, "objective": "aggressive tracking"},
}

#: Table "Closed-loop tracking error J_track (%) under ±20 % perturbation" (None: ✗ failure);
#: "AURORA" is the paper's best LLM column, GPT-5
J_TRACK: dict[str, dict[str, float | None]] = {
    "cdplayer": {"expert": 4.82, "gain_scheduled": 4.62, "rls": 4.51, "aurora": 4.43},
    "building": {"expert": 4.36, "gain_scheduled": 4.18, "rls": 4.05, "aurora": 3.92},
    "iss1r": {"expert": 9.66, "gain_scheduled": 9.21, "rls": 8.94, "aurora": 8.79},
    "iss12a": {"expert": 12.30, "gain_scheduled": 11.85, "rls": 11.42, "aurora": 10.95},
    "panda": {"expert": 10.48, "gain_scheduled": 10.05, "rls": 9.92, "aurora": 9.75},
    "tiago": {"expert": 15.64, "gain_scheduled": 15.10, "rls": None, "aurora": 13.76},
    "quadrotor": {"expert": 16.24, "gain_scheduled": 15.80, "rls": 15.55, "aurora": 15.27},
    "steel_profile": {"expert": 6.48, "gain_scheduled": 6.22, "rls": 6.10, "aurora": 5.90},
}

#: Table "Performance comparison": success (of 8), improvement over the static expert (%, ± CI),
#: full autonomy (of 8); the paper's "Scripted Pipeline (SP)" is the offline rule-based AURORA
PERFORMANCE: dict[str, dict[str, Any]] = {
    "expert": {"success": 8, "improvement": None, "full_autonomy": 0},
    "gain_scheduled": {"success": 8, "improvement": (3.1, 1.2), "full_autonomy": 8},
    "rls": {"success": 7, "improvement": (4.8, 2.0), "full_autonomy": 7},
    "aurora": {"success": 5, "improvement": (1.4, 3.1), "full_autonomy": 5},
    "gpt-5": {"success": 7, "improvement": (8.9, 1.8), "full_autonomy": 5},
}

#: Table "Adaptation efficiency": stable systems, η(10) ± CI, k90 ± CI, G_final (%) ± CI
ADAPTATION: dict[str, dict[str, Any]] = {
    "gain_scheduled": {"stable": 8, "eta10": (0.42, 0.08), "k90": None, "g_final": (3.1, 1.2)},
    "rls": {"stable": 7, "eta10": (0.65, 0.09), "k90": (12, 3), "g_final": (4.8, 2.0)},
    "gpt-5": {"stable": 7, "eta10": (0.89, 0.04), "k90": (8, 1), "g_final": (8.9, 1.8)},
}

#: Table "Dwell-time verification": λ̄, μ, τ_d (steps), T_w (steps)
DWELL: dict[str, dict[str, float]] = {
    "cdplayer": {"lambda_bar": 0.94, "mu": 1.8, "tau_d": 10, "T_w": 50},
    "building": {"lambda_bar": 0.91, "mu": 2.1, "tau_d": 8, "T_w": 50},
    "iss1r": {"lambda_bar": 0.96, "mu": 3.2, "tau_d": 29, "T_w": 50},
    "iss12a": {"lambda_bar": 0.97, "mu": 4.1, "tau_d": 47, "T_w": 50},
}

#: Table "Diagnostic routing accuracy (%)": C1, C2, C3, overall
ROUTING: dict[str, dict[str, float]] = {
    "cdplayer": {"C1": 100, "C2": 90, "C3": 100, "overall": 97},
    "building": {"C1": 100, "C2": 90, "C3": 90, "overall": 93},
    "iss1r": {"C1": 90, "C2": 80, "C3": 100, "overall": 90},
    "iss12a": {"C1": 90, "C2": 80, "C3": 90, "overall": 87},
    "panda": {"C1": 80, "C2": 80, "C3": 100, "overall": 87},
}

#: Table "Ablation": mean J_track (%) on Building, 7-DOF, Steel (None: ---)
ABLATION: dict[str, dict[str, float | None]] = {
    "full": {"building": 3.92, "panda": 9.75, "steel_profile": 5.90},
    "single_agent": {"building": 5.28, "panda": 12.41, "steel_profile": 7.84},
    "no_routing": {"building": 4.31, "panda": 10.83, "steel_profile": 6.47},
    "no_revision": {"building": 5.89, "panda": None, "steel_profile": 8.12},
    "no_adaptation": {"building": 4.36, "panda": 10.48, "steel_profile": 6.48},
}

#: Table "Computational cost (GPT-5)": API calls, tokens (k), design (min), adapt (min), ROM speedup
COST: dict[str, dict[str, float]] = {
    "cdplayer": {"calls": 18, "ktokens": 142, "design_min": 12, "adapt_min": 4, "speedup": 85},
    "building": {"calls": 16, "ktokens": 128, "design_min": 10, "adapt_min": 3, "speedup": 62},
    "iss1r": {"calls": 22, "ktokens": 187, "design_min": 18, "adapt_min": 6, "speedup": 145},
    "iss12a": {"calls": 31, "ktokens": 264, "design_min": 28, "adapt_min": 8, "speedup": 310},
    "steel_profile": {"calls": 27, "ktokens": 221, "design_min": 22, "adapt_min": 7, "speedup": 420},
    "panda": {"calls": 24, "ktokens": 198, "design_min": 16, "adapt_min": 5, "speedup": 38},
    "tiago": {"calls": 58, "ktokens": 487, "design_min": 65, "adapt_min": 12, "speedup": 52},
    "quadrotor": {"calls": 29, "ktokens": 238, "design_min": 24, "adapt_min": 7, "speedup": 95},
}
