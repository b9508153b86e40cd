"""A fault trial is scored only when its injection met its category's protocol premise
(paper Sec. 5): C1 left span Φ on a degraded window, C2 degraded the loop inside span Φ, C3
degraded it with the ROM accurate. Each premise on hand-made windows, met and unmet by
construction."""

from __future__ import annotations

import math

import pytest

from aurora_flow.supervision import SupervisorThresholds, WindowMetrics
from aurora_flow.supervision.categories import CATEGORIES

TAU = 0.05
T = SupervisorThresholds()


def _w(i, *, e=0.3, rho=0.3, theta=1.0, rank=6, r=6) -> WindowMetrics:
    return WindowMetrics(i, 10 * i, r, e, rho, 0.0, 0.9, rank, math.radians(theta))


def _unmet(category, windows):
    return CATEGORIES[category].premise_unmet(windows, T, TAU)


def test_c1_needs_a_degraded_window_outside_span():
    assert _unmet("C1", [_w(0, e=0.01), _w(1, theta=40.0)]) is None
    assert _unmet("C1", [_w(0, rank=6 + T.rank_margin(6))]) is None  # rank alone
    assert "never degraded" in _unmet("C1", [_w(0, e=0.01, theta=40.0)])
    # out of span only while healthy, degraded only inside span: the forcing did not do both at once
    assert "left span" in _unmet("C1", [_w(0, e=0.01, theta=40.0), _w(1, theta=3.0)])


def test_c2_needs_degradation_with_every_window_inside_span():
    assert _unmet("C2", [_w(0, e=0.01), _w(1, rank=7, theta=T.theta_thr_deg)]) is None
    assert "never degraded" in _unmet("C2", [_w(0, e=0.01), _w(1, e=TAU)])  # ē = τ is not above τ
    reason = _unmet("C2", [_w(0), _w(1, e=0.01, theta=20.0)])
    assert "left span" in reason and "window 1" in reason
    assert "left span" in _unmet("C2", [_w(0, rank=8)])  # rank r + 2
    assert "left span" in _unmet("C2", [WindowMetrics(0, 0, 6, 0.3, 0.3, 0.0, 0.9, None, None)])  # no snapshots


def test_c2_reason_names_the_window_furthest_out_of_span():
    """The invalid trial's reason, as `aurora faults` prints it: the window with the largest
    principal angle, and a window without snapshots counts as furthest (nothing says it is in)."""
    windows = [_w(0), _w(1, theta=20.0), _w(2, theta=35.0), _w(3, theta=25.0, rank=9)]
    assert _unmet("C2", windows) == "the trajectory left span Φ (window 2: θ_prin = 35°, rank 6, r = 6)"
    blind = WindowMetrics(4, 40, 6, 0.3, 0.3, 0.0, 0.9, None, None)
    assert _unmet("C2", [*windows, blind]) == "the trajectory left span Φ (window 4: θ_prin = n/a, rank None, r = 6)"


def test_the_never_degraded_reasons_name_the_injection():
    healthy = [_w(0, e=0.01)]
    assert _unmet("C1", healthy) == "the forcing never degraded the loop (ē_w ≤ τ in every window)"
    assert _unmet("C2", healthy) == "the drift never degraded the loop (ē_w ≤ τ in every window)"
    assert _unmet("C3", healthy) == "the injection never degraded the loop (ē_w ≤ τ in every window)"


def test_c3_needs_the_rom_accurate_on_every_degraded_window():
    assert _unmet("C3", [_w(0, rho=0.01), _w(1, e=0.01, rho=0.5)]) is None  # a healthy window may be anything
    assert "never degraded" in _unmet("C3", [_w(0, e=0.01, rho=0.01)])
    reason = _unmet("C3", [_w(0, rho=0.01), _w(1, rho=T.rho_lo)])  # ρ̄ = ρ_lo is not accurate
    assert "did not stay accurate" in reason and "1 of 2" in reason


def test_the_summary_scores_valid_trials_apart_and_counts_escalations():
    from aurora_flow.api import fault_summary

    class _Out:
        def __init__(self, fault):
            self.report = {"fault": fault, "supervision": {"events": [], "window_steps": 50}, "j_track": 1.0}

    class _Node:
        def __init__(self, i, cat, valid):
            fault = {"category": cat, "seed": i, "magnitude": 1, "truth": cat, "predicted": cat if i else "escalate",
                     "valid": valid, "invalid_reason": None if valid else "why", "degraded": True,
                     "peak_e_bar_over_tau": 2.0, "detected_after_windows": 1, "decisive_sequence": [],
                     "recovered": False, "recovery_windows": None}
            self.id, self.output, self.status, self.error = f"fault[{cat}:seed{i}:mag1]", _Out(fault), "executed", None

    nodes = {n.id: n for n in [_Node(0, "C1", True), _Node(1, "C1", True), _Node(2, "C1", False)]}
    summary = fault_summary("p", nodes, 1.0, {})
    assert summary["valid"]["trials"]["C1"] == 2 and summary["valid"]["accuracy"]["C1"] == pytest.approx(0.5)
    assert summary["accuracy"]["C1"] == pytest.approx(2 / 3)
    assert summary["valid"]["invalid"] == [{"id": "fault[C1:seed2:mag1]", "reason": "why"}]
    assert summary["escalations"]["C1"] == 1
