"""Paper Definition 1 (degradation-source classification C1/C2/C3), its Remarks "Indeterminate
Cases" and "Instability Handling", rule by rule on hand-made windows.

Every expected outcome below is read off the paper's text (quoted where it matters) or the
classifier's documented reading of it (docs/readings.md §5, §6), never off the classifier's
output: each case of the definition gives its category; every strict / non-strict comparison is
probed exactly at its threshold (using the thresholds' own attributes, so the value compared is
bit-identical to the one the rule compares with) and one ulp beside it; persistence counts
*consecutive* windows and is broken by any interrupting window; the paper's default thresholds
are pinned; escalation happens on the 6th consecutive indeterminate window; instability comes
first.
"""

from __future__ import annotations

import math

import pytest

from aurora_flow.supervision import DegradationClassifier, SupervisorThresholds, WindowMetrics
from aurora_flow.supervision.categories import CATEGORIES

TAU = 0.05  # τ is configuration (docs/readings.md §5); fixed here so nothing calibrates
T = SupervisorThresholds(tau=TAU)
THETA_THR = math.radians(T.theta_thr_deg)  # the very float the rule compares θ_prin with


def _margin(r: int) -> int:
    """max(2, ⌈0.2 r⌉) in integer arithmetic (⌈r/5⌉), independent of the library."""
    return max(2, -(-r // 5))


def _w(i: int = 0, *, e: float = 0.3, rho: float = 0.3, s: float = 0.0, rho_hat: float = 0.5,
       rank: int | None = 6, theta: float | None = 0.0, r: int = 6) -> WindowMetrics:
    """One window; default: degraded (ē = 0.3 > τ, > e_hi), ROM-inadequate (ρ̄ = 0.3 > ρ_hi),
    trajectory in span Φ (rank = r = 6, θ = 0), stable (ρ̂ = 0.5), no saturation."""
    return WindowMetrics(i, 10 * i, r, e, rho, s, rho_hat, rank, theta)


# Window templates (i is filled in by _run). Their class follows from Definition 1 alone.
C1_ANGLE = dict(theta=math.radians(30.0))  # ρ̄ > ρ_hi, θ_prin > θ_thr
C1_RANK = dict(rank=6 + 2)  # ρ̄ > ρ_hi, rank = r + max(2, ⌈0.2·6⌉)
C2_FLAT = dict()  # ρ̄ > ρ_hi, rank ≤ r + 1, θ ≤ θ_thr; ρ̄ constant: never C2 by itself
C3_SAT = dict(rho=0.01, s=0.5)  # ρ̄ < ρ_lo, ē > e_hi, s̄ > 0.3
HEALTHY = dict(e=0.01)  # ē ≤ τ
E_NAN = dict(e=math.nan)  # no usable tracking error: not degraded
BAND = dict(rho=0.10)  # ρ_lo ≤ ρ̄ ≤ ρ_hi: indeterminate zone
RHO_NAN = dict(rho=math.nan)  # no residual: indeterminate
GAP = dict(r=20, rank=22)  # ρ̄ > ρ_hi, r + 1 < rank < r + 4, small angle: neither C1 nor C2
NO_SNAPSHOTS = dict(rank=None, theta=None)  # ρ̄ > ρ_hi, no subspace evidence
LOW_NO_CAUSE = dict(rho=0.01)  # ρ̄ < ρ_lo, ē > e_hi, neither saturation nor margin deficit
BELOW_E_HI = dict(rho=0.01, e=0.08, s=0.5)  # ρ̄ < ρ_lo, τ < ē ≤ e_hi: below the C3 level


def _run(windows, thresholds: SupervisorThresholds = T, margins_ok=None):
    """Feed windows (dicts of _w's keywords) in order; return the diagnoses."""
    clf = DegradationClassifier(thresholds)
    return [clf.update(_w(i, **kw), margins_ok=margins_ok) for i, kw in enumerate(windows)]


def _cats(windows, **kw) -> list[str]:
    return [d.category for d in _run(windows, **kw)]


# ------------------------------------------------------------------ M5: the paper's defaults


def test_paper_default_thresholds() -> None:
    t = SupervisorThresholds()
    # "Default thresholds: ρ_hi = 0.15, ρ_lo = 0.05, θ_thr = 15°, e_hi = 0.10." (Definition 1)
    assert t.rho_hi == 0.15
    assert t.rho_lo == 0.05
    assert t.theta_thr_deg == 15.0
    assert t.e_hi == 0.10  # docs/readings.md §5: "C3 also needs ē_w > e_hi = 0.10"
    # C1: "rank(X_recent) ≥ r + max(2, ⌈0.2r⌉)" (Definition 1)
    assert (t.rank_margin_min, t.rank_margin_frac) == (2, 0.2)
    # C2: "rank(X_recent) ≤ r+1" (Definition 1)
    assert t.c2_rank_slack == 1
    # C3: "s̄_w > 0.3 or robustness margins fall below prescribed thresholds" (Definition 1)
    assert t.saturation_hi == 0.3
    # C1: "persistent for ≥ 3 windows" (Definition 1); consecutive windows (docs/readings.md §6)
    assert t.c1_windows == 3
    # C2: "{ρ̄_w^(i)} increases monotonically over ≥ 3 windows" (Definition 1)
    assert t.c2_windows == 3
    # C3: "persistent for ≥ 2 windows" (Definition 1)
    assert t.c3_windows == 2
    # "Persistent indeterminacy (>5 windows) triggers escalation" (Remark "Indeterminate Cases")
    assert t.indeterminate_limit == 5
    # "If ρ̂_w > 1.02 persists over two consecutive windows, the system reverts" (Instability Handling)
    assert (t.instability_rho, t.instability_windows) == (1.02, 2)
    # "τ" is an input of Algorithm 1 without a default (docs/readings.md §5): calibrated
    assert t.tau is None


def test_rank_margin_is_max_2_ceil_fifth_of_r() -> None:
    # "rank(X_recent) ≥ r + max(2, ⌈0.2r⌉)" (Definition 1, C1); ⌈0.2r⌉ = ⌈r/5⌉ exactly
    t = SupervisorThresholds()
    assert [t.rank_margin(r) for r in range(0, 201)] == [_margin(r) for r in range(0, 201)]
    assert [_margin(r) for r in (1, 10, 11, 15, 16, 20, 21)] == [2, 2, 3, 3, 4, 4, 5]


def test_monitor_defaults_match_the_paper() -> None:
    """Window W = 50, 80 % overlap, saturation at 0.95 u_max (Sec. 3, Evaluation Agent and the
    s̄_w definition)."""
    import inspect

    from aurora_flow.supervision import WindowMonitor

    p = inspect.signature(WindowMonitor.__init__).parameters
    # "windowed metrics (window size W = 50 steps, 80% overlap)" (Evaluation Agent)
    assert p["window"].default == 50 and p["overlap"].default == 0.8
    # "s̄_w = |{i : |u_i| > 0.95 u_max}|/m" (Sec. 4.4)
    assert p["saturation_frac"].default == 0.95


def test_default_classifier_applies_the_paper_thresholds() -> None:
    """With the defaults (only τ set), the paper's numbers decide: ρ̄ = 0.15 is indeterminate and
    0.1500001 ROM-inadequate, ρ̄ = 0.05 indeterminate and 0.0499999 ROM-accurate, θ = 15° C2-compatible
    and 15.0001° C1 evidence, ē = 0.10 below the C3 level."""
    t = SupervisorThresholds(tau=TAU)

    def first(**kw):
        d = DegradationClassifier(t).update(_w(**kw))
        return d.category, d.evidence.get("candidate")

    assert first(rho=0.15, **C1_ANGLE) == ("indeterminate", None)
    assert first(rho=0.1500001, **C1_ANGLE) == ("pending", "C1")
    assert first(rho=0.05, s=0.5) == ("indeterminate", None)
    assert first(rho=0.0499999, s=0.5) == ("pending", "C3")
    assert first(theta=math.radians(15.0)) == ("pending", "C2")
    assert first(theta=math.radians(15.0001)) == ("pending", "C1")
    assert _cats([dict(rho=0.01, e=0.10, s=0.5)] * 3) == ["pending"] * 3
    assert _cats([dict(rho=0.01, e=0.1000001, s=0.5)] * 2) == ["pending", "C3"]
    assert _cats([dict(rho=0.01, e=0.3, s=0.3)]) == ["indeterminate"]
    assert _cats([dict(e=0.01, rho_hat=1.02)] * 3) == ["none"] * 3
    assert _cats([dict(e=0.01, rho_hat=1.0200001)] * 2) == ["none", "instability"]


# ------------------------------------------------------------------ Definition 1: the three cases


def test_case_c1_subspace_inadequacy_by_angle_or_rank() -> None:
    # "(C1) ... ρ̄_w > ρ_hi and (rank ≥ r + max(2, ⌈0.2r⌉) or θ_prin > θ_thr), persistent for ≥ 3 windows"
    for template in (C1_ANGLE, C1_RANK, dict(C1_ANGLE, **C1_RANK)):
        ds = _run([template] * 3)
        assert [d.category for d in ds] == ["pending", "pending", "C1"]
        assert [d.evidence.get("candidate") for d in ds[:2]] == ["C1", "C1"]


def test_case_c2_parametric_drift_needs_strict_rise_over_three_windows() -> None:
    # "(C2) ... ρ̄_w > ρ_hi and rank ≤ r+1 and θ_prin ≤ θ_thr and {ρ̄_w} increases monotonically over ≥ 3 windows"
    ds = _run([dict(rho=rho) for rho in (0.2, 0.3, 0.4)])
    assert [d.category for d in ds] == ["pending", "pending", "C2"]
    assert ds[2].evidence["rho_history"] == [0.2, 0.3, 0.4]
    # rank r + 1 and θ = 0 are C2-compatible too
    assert _cats([dict(rho=rho, rank=7) for rho in (0.2, 0.3, 0.4)]) == ["pending", "pending", "C2"]


@pytest.mark.parametrize("cause", ["saturation", "margins"])
def test_case_c3_control_inadequacy(cause: str) -> None:
    # "(C3) ... ē_w > e_hi and ρ̄_w < ρ_lo and (s̄_w > 0.3 or robustness margins fall below
    # prescribed thresholds), persistent for ≥ 2 windows"
    win = dict(rho=0.01, s=0.5) if cause == "saturation" else dict(rho=0.01)
    ds = _run([win] * 2, margins_ok=None if cause == "saturation" else False)
    assert [d.category for d in ds] == ["pending", "C3"]
    assert ds[0].evidence["candidate"] == "C3" and ds[1].evidence["cause"] == cause


@pytest.mark.parametrize("template", [C1_ANGLE, C1_RANK, C3_SAT, C2_FLAT], ids=["C1a", "C1r", "C3", "C2"])
def test_no_degradation_no_category(template: dict) -> None:
    # Definition 1 applies "for a ROM-based controller exhibiting performance degradation (ē_w > τ)"
    rising = [dict(template, e=0.01, rho=template.get("rho", 0.3) + 0.1 * i) for i in range(6)]
    assert _cats(rising) == ["none"] * 6
    assert _cats([dict(template, e=math.nan)] * 6) == ["none"] * 6


# ------------------------------------------------------------------ M1: strict rise for C2


@pytest.mark.parametrize("rhos", [
    (0.3, 0.3, 0.3, 0.3, 0.3, 0.3),  # flat
    (0.2, 0.3, 0.3),  # last step equal
    (0.2, 0.2, 0.3),  # first step equal
    (0.3, 0.3, 0.3, 0.4, 0.4, 0.5),  # non-decreasing, never three strictly rising
    (0.2, 0.3, 0.25, 0.26),  # a dip: only two rising windows since it
])
def test_c2_never_on_flat_or_equal_residuals(rhos) -> None:
    """'ρ̄_w increases monotonically over ≥ 3 windows' (Definition 1) excludes a flat residual —
    read strictly, a constant ρ̄ is no drift (Proof, Case 3: monotonic increase 'excludes transient
    effects'); the classifier's docstring: 'ρ̄ rose strictly'."""
    assert "C2" not in _cats([dict(rho=rho) for rho in rhos])


def test_c2_after_an_equal_step_needs_three_fresh_strictly_rising_windows() -> None:
    cats = _cats([dict(rho=rho) for rho in (0.2, 0.3, 0.3, 0.4, 0.5)])
    assert cats == ["pending"] * 4 + ["C2"]


def test_c2_rise_counts_afresh_after_a_decisive_diagnosis() -> None:
    """After a decisive diagnosis the counters restart: a ρ̄ that keeps rising gives C2 once per
    c2_windows fresh windows, and a rise that began before a C1/C3 diagnosis does not count."""
    assert _cats([dict(rho=0.2 + 0.1 * i) for i in range(9)]) == ["pending", "pending", "C2"] * 3
    seq = [C1_ANGLE, C1_ANGLE, dict(C1_ANGLE, rho=0.4), dict(rho=0.5), dict(rho=0.6), dict(rho=0.7)]
    assert _cats(seq) == ["pending", "pending", "C1", "pending", "pending", "C2"]


def test_c2_window_count_comes_from_c2_windows() -> None:
    t = SupervisorThresholds(tau=TAU, c2_windows=4)
    assert _cats([dict(rho=0.2 + 0.1 * i) for i in range(4)], thresholds=t) == ["pending"] * 3 + ["C2"]


# ------------------------------------------------------------------ M2 / M3: consecutive windows

#: Windows that interrupt a run of C1 (resp. C3) evidence: healthy, another zone, another
#: category of the same zone, no decision possible.
C1_INTERRUPTIONS = {
    "healthy": HEALTHY, "e_nan": E_NAN, "band": BAND, "rho_nan": RHO_NAN, "c2_evidence": C2_FLAT,
    "c3_evidence": C3_SAT, "gap": GAP, "no_snapshots": NO_SNAPSHOTS, "low_no_cause": LOW_NO_CAUSE,
    "below_e_hi": BELOW_E_HI,
}
C3_INTERRUPTIONS = {
    "healthy": HEALTHY, "e_nan": E_NAN, "band": dict(BAND, s=0.5), "rho_nan": dict(RHO_NAN, s=0.5),
    "c1_evidence": dict(C1_ANGLE, s=0.5), "c2_evidence": dict(C2_FLAT, s=0.5), "gap": dict(GAP, s=0.5),
    "no_snapshots": dict(NO_SNAPSHOTS, s=0.5), "low_no_cause": LOW_NO_CAUSE, "below_e_hi": BELOW_E_HI,
}


@pytest.mark.parametrize("template", [C1_ANGLE, C1_RANK], ids=["angle", "rank"])
@pytest.mark.parametrize("interruption", list(C1_INTERRUPTIONS))
def test_c1_needs_three_consecutive_windows(interruption: str, template: dict) -> None:
    """'persistent for ≥ 3 windows' counts consecutive windows (docs/readings.md §6): C1, X, C1,
    C1 is no C1; the third C1 window after X is."""
    x = C1_INTERRUPTIONS[interruption]
    cats = _cats([template, x, template, template, template])
    assert cats[0] == "pending" and cats[2:4] == ["pending", "pending"]
    assert cats[4] == "C1"
    assert "C1" not in cats[:4]
    # two C1 windows, interruption, two C1 windows: never C1
    assert "C1" not in _cats([template, template, x, template, template])


@pytest.mark.parametrize("interruption", list(C3_INTERRUPTIONS))
def test_c3_needs_two_consecutive_windows(interruption: str) -> None:
    """'persistent for ≥ 2 windows' (C3) counts consecutive windows: C3, X, C3 is no C3."""
    x = C3_INTERRUPTIONS[interruption]
    cats = _cats([C3_SAT, x, C3_SAT, C3_SAT])
    assert cats[0] == "pending" and cats[2] == "pending" and cats[3] == "C3"
    assert "C3" not in cats[:3]
    ds = _run([dict(rho=0.01), x, dict(rho=0.01), dict(rho=0.01)], margins_ok=False)
    assert [d.category for d in ds][2:] == ["pending", "C3"]


def test_persistence_counts_restart_after_a_decisive_diagnosis() -> None:
    """After a decisive diagnosis the counters restart (a response is asked for once)."""
    assert _cats([C1_ANGLE] * 6) == ["pending", "pending", "C1"] * 2
    assert _cats([C3_SAT] * 4) == ["pending", "C3"] * 2
    # a C3 diagnosis between C1 windows: C1 counts from scratch after it
    assert _cats([C1_ANGLE, C1_ANGLE, C3_SAT, C3_SAT, C1_ANGLE, C1_ANGLE, C1_ANGLE]) == [
        "pending", "pending", "pending", "C3", "pending", "pending", "C1"]


def test_below_e_hi_never_counts_towards_c3() -> None:
    """τ < ē_w ≤ e_hi with an accurate ROM: mild degradation below C3's level, for any run length."""
    assert _cats([BELOW_E_HI] * 8) == ["pending"] * 8
    assert _cats([dict(BELOW_E_HI, e=T.e_hi)] * 8) == ["pending"] * 8


# ------------------------------------------------------------------ M4: boundaries, exactly


def _first(**kw):
    """(category, candidate, reason) of a fresh classifier's first window."""
    d = DegradationClassifier(T).update(_w(**kw))
    return d.category, d.evidence.get("candidate"), d.evidence.get("reason")


def test_rho_exactly_rho_hi_is_indeterminate_not_rom_inadequate() -> None:
    """'When ρ̄_w ∈ [ρ_lo, ρ_hi], the classification is indeterminate' (closed interval); C1/C2
    need ρ̄_w > ρ_hi."""
    for ev in (C1_ANGLE, C1_RANK, C2_FLAT):
        assert _first(rho=T.rho_hi, **ev) == ("indeterminate", None, "residual_in_indeterminate_zone")
        assert _first(rho=math.nextafter(T.rho_hi, math.inf), **ev)[:2] in {("pending", "C1"), ("pending", "C2")}
    assert "C1" not in _cats([dict(C1_ANGLE, rho=T.rho_hi)] * 8)
    # a strict rise ending exactly at ρ_hi: no C2 (the last window is indeterminate)
    assert _cats([dict(rho=T.rho_hi - 0.02), dict(rho=T.rho_hi - 0.01), dict(rho=T.rho_hi)]) == [
        "indeterminate"] * 3


def test_rho_exactly_rho_lo_is_indeterminate_not_rom_accurate() -> None:
    """C3 needs ρ̄_w < ρ_lo; ρ̄_w = ρ_lo lies in the (closed) indeterminate zone."""
    assert _first(rho=T.rho_lo, s=0.5) == ("indeterminate", None, "residual_in_indeterminate_zone")
    assert "C3" not in _cats([dict(rho=T.rho_lo, s=0.5)] * 6)
    assert _first(rho=math.nextafter(T.rho_lo, 0.0), s=0.5)[:2] == ("pending", "C3")
    assert _cats([dict(rho=math.nextafter(T.rho_lo, 0.0), s=0.5)] * 2) == ["pending", "C3"]


def test_theta_exactly_theta_thr_is_c2_compatible_not_c1() -> None:
    """C1: θ_prin > θ_thr; C2: θ_prin ≤ θ_thr. At θ_thr exactly the window is C2 evidence."""
    assert _first(theta=THETA_THR) == ("pending", "C2", None)
    assert _cats([dict(theta=THETA_THR, rho=rho) for rho in (0.2, 0.3, 0.4)]) == ["pending", "pending", "C2"]
    assert "C1" not in _cats([dict(theta=THETA_THR)] * 6)
    up = math.nextafter(THETA_THR, math.inf)
    assert _first(theta=up)[:2] == ("pending", "C1")
    assert _cats([dict(theta=up)] * 3) == ["pending", "pending", "C1"]
    # C1 and C2 evidence are complementary at θ_thr (rank ≤ r + 1): exactly one holds
    for theta in (THETA_THR, up):
        m = _w(theta=theta)
        found = [n for n in ("C1", "C2") if CATEGORIES[n].evidence(m, T, None) is not None]
        assert found == (["C2"] if theta == THETA_THR else ["C1"])


def test_e_exactly_e_hi_is_below_the_c3_level() -> None:
    """C3 needs ē_w > e_hi."""
    assert _cats([dict(rho=0.01, s=0.5, e=T.e_hi)] * 4) == ["pending"] * 4
    d = _run([dict(rho=0.01, e=T.e_hi)], margins_ok=False)[0]
    assert d.category == "pending" and d.evidence["reason"] == "below_e_hi"
    assert _cats([dict(rho=0.01, s=0.5, e=math.nextafter(T.e_hi, math.inf))] * 2) == ["pending", "C3"]


def test_e_exactly_tau_is_not_degraded() -> None:
    """Degradation is ē_w > τ."""
    for ev in (C1_ANGLE, C3_SAT, BAND):
        assert _cats([dict(ev, e=TAU)] * 8) == ["none"] * 8
        assert _cats([dict(ev, e=math.nextafter(TAU, math.inf))])[0] != "none"
    # a window at ē = τ interrupts C1 persistence like any healthy window
    assert _cats([C1_ANGLE, C1_ANGLE, dict(C1_ANGLE, e=TAU), C1_ANGLE, C1_ANGLE])[-1] == "pending"


def test_rho_hat_exactly_1_02_is_not_unstable() -> None:
    """'ρ̂_w > 1.02 persists over two consecutive windows' (Instability Handling)."""
    at = T.instability_rho
    assert _cats([dict(e=0.01, rho_hat=at)] * 4) == ["none"] * 4
    assert _cats([dict(C1_ANGLE, rho_hat=at)] * 3) == ["pending", "pending", "C1"]
    assert _cats([dict(e=0.01, rho_hat=math.nextafter(at, math.inf))] * 2) == ["none", "instability"]


def test_saturation_exactly_0_3_is_no_c3_cause() -> None:
    """C3 needs s̄_w > 0.3 (3 of 10 channels: 3/10 == 0.3 exactly); at 0.3 without a margin
    deficit the low-residual window has no cause and is indeterminate."""
    assert 3 / 10 == T.saturation_hi
    assert _cats([dict(rho=0.01, s=T.saturation_hi)] * 2) == ["indeterminate"] * 2
    assert _cats([dict(rho=0.01, s=math.nextafter(T.saturation_hi, math.inf))] * 2) == ["pending", "C3"]
    assert _cats([dict(rho=0.01, s=4 / 10)] * 2) == ["pending", "C3"]


# ------------------------------------------------------------------ M6: rank thresholds


@pytest.mark.parametrize("r", [1, 2, 5, 6, 10, 11, 15, 16, 20, 23, 30, 47])
def test_rank_thresholds_exactly(r: int) -> None:
    """C1: rank ≥ r + max(2, ⌈0.2r⌉); C2: rank ≤ r + 1 (θ = 0 throughout, ρ̄ > ρ_hi)."""
    mg = _margin(r)

    def candidate(rank):
        d = DegradationClassifier(T).update(_w(rank=rank, r=r))
        return d.evidence.get("candidate") or d.category

    assert candidate(r + mg) == "C1"
    assert candidate(r + mg + 5) == "C1"
    assert candidate(r + mg - 1) == ("C2" if mg - 1 <= 1 else "indeterminate")
    assert candidate(r + 1) == "C2"
    assert candidate(r) == "C2" and candidate(0) == "C2"
    assert candidate(r + 2) == ("C1" if mg == 2 else "indeterminate")
    # C1 by rank confirmed over three windows exactly at the margin, never one below it
    assert _cats([dict(rank=r + mg, r=r)] * 3) == ["pending", "pending", "C1"]
    assert "C1" not in _cats([dict(rank=r + mg - 1, r=r)] * 6)
    # C2 exactly at r + 1 with a strict rise; never at r + 2
    assert _cats([dict(rank=r + 1, r=r, rho=rho) for rho in (0.2, 0.3, 0.4)])[-1] == "C2"
    assert "C2" not in _cats([dict(rank=r + 2, r=r, rho=rho) for rho in (0.2, 0.3, 0.4)])


# ------------------------------------------------------------------ instability precedence


def test_instability_takes_precedence_over_every_category() -> None:
    """'If ρ̂_w > 1.02 persists over two consecutive windows, the system reverts' — a window
    under confirmation takes no other route, even one that would confirm C1 or C3."""
    unst = dict(rho_hat=1.05)
    ds = _run([C1_ANGLE, C1_ANGLE, dict(C1_ANGLE, **unst), dict(C1_ANGLE, **unst)])
    assert [d.category for d in ds] == ["pending", "pending", "pending", "instability"]
    assert ds[2].evidence["candidate"] == "instability"
    assert _cats([C3_SAT, dict(C3_SAT, **unst), dict(C3_SAT, **unst)]) == ["pending", "pending", "instability"]
    assert _cats([dict(BAND, **unst)] * 2) == ["pending", "instability"]
    # degradation is not needed to revert an unstable loop
    assert _cats([dict(HEALTHY, **unst)] * 2) == ["none", "instability"]
    # two *consecutive* windows; the count restarts after the diagnosis
    assert _cats([dict(HEALTHY, **unst), HEALTHY, dict(HEALTHY, **unst)]) == ["none"] * 3
    assert _cats([dict(HEALTHY, **unst)] * 4) == ["none", "instability"] * 2


# ------------------------------------------------------------------ indeterminate escalation


def test_escalation_on_the_sixth_consecutive_indeterminate_window() -> None:
    """'Persistent indeterminacy (>5 windows) triggers escalation': windows 1–5 indeterminate,
    the 6th escalates; the count restarts after it."""
    assert _cats([BAND] * 12) == (["indeterminate"] * 5 + ["escalate"]) * 2
    ds = _run([BAND] * 6)
    assert [d.evidence["indeterminate_windows"] for d in ds] == [1, 2, 3, 4, 5, 6]


def test_escalation_counts_every_kind_of_indeterminate_window() -> None:
    """Indeterminate for any reason (residual band, rank gap, no snapshots, no residual, low
    residual without cause): six in a row escalate."""
    seq = [BAND, GAP, NO_SNAPSHOTS, RHO_NAN, LOW_NO_CAUSE, dict(BAND, rho=T.rho_lo)]
    assert _cats(seq) == ["indeterminate"] * 5 + ["escalate"]


@pytest.mark.parametrize("breaker", ["healthy", "e_nan", "pending_c1", "pending_c3", "below_e_hi"])
def test_indeterminate_streak_restarts_on_a_non_indeterminate_window(breaker: str) -> None:
    x = {"healthy": HEALTHY, "e_nan": E_NAN, "pending_c1": C1_ANGLE, "pending_c3": C3_SAT,
         "below_e_hi": BELOW_E_HI}[breaker]
    cats = _cats([BAND] * 5 + [x] + [BAND] * 6)
    assert "escalate" not in cats[:11] and cats[11] == "escalate"


def test_indeterminate_streak_restarts_after_a_decisive_diagnosis() -> None:
    """An instability diagnosis (decisive) after 5 indeterminate windows restarts the count:
    the 6th indeterminate window after it escalates, not the 1st. (Its confirmation window is
    no indeterminate window: 'no other route is taken while instability is being confirmed'.)"""
    unst = dict(BAND, rho_hat=1.05)
    cats = _cats([BAND] * 5 + [unst, unst] + [BAND] * 6)
    assert cats[5:7] == ["pending", "instability"]
    assert "escalate" not in cats[:12] and cats[12] == "escalate"
    cats = _cats([BAND] * 5 + [C3_SAT, C3_SAT] + [BAND] * 6)
    assert cats[6] == "C3" and "escalate" not in cats[:12] and cats[12] == "escalate"


def test_diverged_prediction_is_rom_inadequate() -> None:
    """ρ̄_w = +∞ (the monitor's value for a diverged ROM prediction) is above ρ_hi: the ROM is
    inadequate, not indeterminate."""
    assert _cats([dict(C1_ANGLE, rho=math.inf)] * 3) == ["pending", "pending", "C1"]
