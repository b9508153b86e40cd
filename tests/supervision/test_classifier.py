"""Definition-1 classifier: synthetic closed loops with a known fault (C1, C2, C3, instability)
and rule-level checks on hand-made window metrics (persistence, indeterminate escalation)."""

from __future__ import annotations

import math
from dataclasses import replace
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from synthetic import make_system, simulate  # noqa: E402

from aurora_flow.supervision import DegradationClassifier, SupervisorThresholds, WindowMetrics  # noqa: E402


def _diagnose(metrics, **kw):
    """The synthetic faults start at window 5: calibrate τ on the 3 windows before."""
    clf = DegradationClassifier(SupervisorThresholds(**({"calibration_windows": 3} | kw)))
    return clf, [clf.update(m) for m in metrics]


def _first_decisive(diags):
    return next((d for d in diags if d.decisive), None)


@pytest.mark.parametrize("seed", [0, 1])
def test_subspace_fault_is_c1_after_three_windows(seed: int) -> None:
    ms = simulate(make_system(seed=seed), "subspace", magnitude=2.0)
    _, diags = _diagnose(ms)
    first = _first_decisive(diags)
    assert first is not None and first.category == "C1"
    # rank/angle evidence: the trajectory left span(Φ) by a large angle, residual high
    assert first.evidence["theta_deg"] > 15.0 and first.evidence["rho_bar"] > 0.15
    # persistence: the three windows up to the diagnosis all met the C1 evidence
    i = diags.index(first)
    assert [d.evidence.get("candidate") for d in diags[i - 2 : i]] == ["C1", "C1"]
    assert all(d.category != "C1" for d in diags[: i - 2])


def test_drift_in_span_is_c2() -> None:
    """Ramp drift of A_r inside span(Φ), 8 random systems. By Definition 1 the first decisive
    diagnosis of each run is C2 — or, when ρ̄ lingers while it climbs through the band
    ρ_lo ≤ ρ̄ ≤ ρ_hi (or the rank sits in the gap r + 1 < rank < r + margin), an escalation
    after more than 5 consecutive indeterminate windows (Remark "Indeterminate Cases"), the
    conservative fallback. Never C1 or C3. The test checks the reason from the windows' own
    metrics, not a count: every C2 meets C2's conditions, and every escalation is preceded by
    6 consecutive degraded windows in the band or the gap, before which no window met C2's
    conditions (C2 evidence with ρ̄ strictly rising over its last 3 windows) — so a run that
    should have given C2 but escalates for another reason fails."""
    t = SupervisorThresholds()
    theta_thr = math.radians(t.theta_thr_deg)

    def c2_evidence(m):  # ρ̄ > ρ_hi, rank ≤ r + 1, θ_prin ≤ θ_thr
        return m.rho_bar > t.rho_hi and m.rank is not None and m.rank <= m.order + 1 and m.theta_max <= theta_thr

    def band_or_gap(m):  # the indeterminate zone of the ROM-related cases
        if t.rho_lo <= m.rho_bar <= t.rho_hi or math.isnan(m.rho_bar):
            return True
        return (m.rho_bar > t.rho_hi and m.rank is not None and m.order + 1 < m.rank < m.order + t.rank_margin(m.order)
                and m.theta_max <= theta_thr)

    firsts = []
    for seed in range(8):
        ms = simulate(make_system(seed=seed), "drift", magnitude=3.0)
        clf, diags = _diagnose(ms)
        assert not any(d.category in ("C1", "C3") for d in diags)
        first = _first_decisive(diags)
        assert first is not None and first.category in ("C2", "escalate"), seed
        i = diags.index(first)
        rho = [m.rho_bar for m in ms]
        # no window before the first decisive one (after the 3 calibration windows) met C2's
        # conditions: degraded, C2 evidence, ρ̄ strictly rising over its last 3 windows
        for j in range(3, i):
            assert not (ms[j].e_bar > clf.tau and c2_evidence(ms[j]) and rho[j - 2] < rho[j - 1] < rho[j]), (seed, j)
        if first.category == "escalate":
            n = t.indeterminate_limit + 1
            run = ms[i - n + 1 : i + 1]
            assert i >= n and all(m.e_bar > clf.tau and band_or_gap(m) for m in run), seed
            assert [d.category for d in diags[i - n + 1 : i + 1]] == ["indeterminate"] * (n - 1) + ["escalate"]
            assert all(d.evidence["reason"] in ("residual_in_indeterminate_zone", "rom_residual_high_subspace_unresolved")
                       for d in diags[i - n + 1 : i + 1])
            assert diags[i - n].category != "indeterminate"  # the 6th, not a later one
        firsts.append(first)
    c2 = [d for d in firsts if d.category == "C2"]
    assert c2  # the drift does reach C2's conditions in some runs (the test is not vacuous)
    for d in c2:
        h = d.evidence["rho_history"]
        assert len(h) == 3 and h[0] < h[1] < h[2] and d.evidence["rho_bar"] > t.rho_hi
        assert d.evidence["rank"] <= d.evidence["order"] + 1 and d.evidence["theta_deg"] < 1.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_saturation_with_exact_rom_is_c3(seed: int) -> None:
    ms = simulate(make_system(seed=seed), "saturation")
    _, diags = _diagnose(ms)
    first = _first_decisive(diags)
    assert first is not None and first.category == "C3" and first.evidence["cause"] == "saturation"
    i = diags.index(first)
    assert diags[i - 1].category == "pending" and diags[i - 1].evidence["candidate"] == "C3"


def test_residual_separates_rom_faults_from_controller_faults() -> None:
    """The window-open-loop residual is high for C1/C2 and stays below ρ_lo for C3."""
    sys0 = make_system(seed=0)
    late = slice(15, None)
    c1 = [m.rho_bar for m in simulate(sys0, "subspace", magnitude=2.0)[late]]
    c2 = [m.rho_bar for m in simulate(make_system(seed=1), "drift", magnitude=3.0)[late]]
    c3 = [m.rho_bar for m in simulate(sys0, "saturation")[late]]
    nominal = [m.rho_bar for m in simulate(sys0, None)]
    assert min(c1) > 0.15 and min(c2) > 0.15
    assert max(c3) < 0.05 and max(nominal) < 0.05


def test_nominal_loop_never_diagnoses() -> None:
    clf, diags = _diagnose(simulate(make_system(seed=0), None))
    assert {d.category for d in diags} == {"none"}
    assert clf.tau == pytest.approx(0.01)  # 3 × nominal ē (≈ noise) is below the floor


def test_lost_feedback_on_unstable_plant_reverts() -> None:
    _, diags = _diagnose(simulate(make_system(seed=0), "unstable"))
    first = _first_decisive(diags)
    assert first is not None and first.category == "instability"
    i = diags.index(first)
    assert diags[i - 1].evidence["rho_hat"] > 1.02 and first.evidence["rho_hat"] > 1.02


# ---------------------------------------------------------------------- rule-level checks


def _m(i: int, *, e=0.3, rho=0.1, s=0.0, rho_hat=0.9, rank=3, theta=0.0, r=6) -> WindowMetrics:
    return WindowMetrics(i, 10 * i, r, e, rho, s, rho_hat, rank, theta)


def test_indeterminate_escalates_after_more_than_five_windows() -> None:
    clf = DegradationClassifier(SupervisorThresholds(tau=0.05))
    cats = [clf.update(_m(i, rho=0.10)).category for i in range(7)]
    assert cats == ["indeterminate"] * 5 + ["escalate", "indeterminate"]


def test_indeterminate_streak_restarts_when_degradation_clears() -> None:
    clf = DegradationClassifier(SupervisorThresholds(tau=0.05))
    seq = [_m(i, rho=0.10) for i in range(4)] + [_m(4, e=0.01)] + [_m(i, rho=0.10) for i in range(5, 10)]
    assert "escalate" not in [clf.update(m).category for m in seq]


def test_instability_is_confirmed_on_windows_that_share_no_sample() -> None:
    """With windows closing every W/5 samples (80 % overlap), "two consecutive windows" are the
    first and the one five later, and every window between: a burst of apparent growth shorter
    than a window length (a load ramping in) is not instability; growth that lasts is."""
    from aurora_flow.supervision.monitor import windows_per_length

    per_length = windows_per_length(50, 0.8)
    assert per_length == 5 and windows_per_length(50, 0.0) == 1 and windows_per_length(50, 0.9) == 10

    def cats(rho_hats):
        clf = DegradationClassifier(SupervisorThresholds(tau=0.05), windows_per_length=per_length)
        return [clf.update(_m(i, e=0.01, rho_hat=rh)).category for i, rh in enumerate(rho_hats)]

    assert "instability" not in cats([1.1] * 5 + [0.9] + [1.1] * 5)
    assert cats([1.1] * 6) == ["none"] * 5 + ["instability"]
    _, diags = _diagnose(simulate(make_system(seed=0), "unstable"))
    clf = DegradationClassifier(SupervisorThresholds(calibration_windows=3), windows_per_length=per_length)
    late = [clf.update(m) for m in simulate(make_system(seed=0), "unstable")]
    first, first_late = _first_decisive(diags), _first_decisive(late)
    assert first_late is not None and first_late.category == "instability"
    assert first_late.window == first.window + per_length - 1  # reverted one window length later


def test_instability_needs_two_consecutive_windows() -> None:
    clf = DegradationClassifier(SupervisorThresholds(tau=0.05))
    cats = [clf.update(_m(i, e=0.01, rho_hat=rh)).category for i, rh in enumerate([1.05, 0.9, 1.05, 1.03])]
    assert cats == ["none", "none", "none", "instability"]


def test_c2_requires_monotone_residual() -> None:
    clf = DegradationClassifier(SupervisorThresholds(tau=0.05))
    cats = [clf.update(_m(i, rho=rho)).category for i, rho in enumerate([0.2, 0.3, 0.25, 0.26, 0.27])]
    assert cats == ["pending", "pending", "pending", "pending", "C2"]


def test_c1_by_rank_margin_and_gap_is_indeterminate() -> None:
    t = SupervisorThresholds(tau=0.05)
    r = 20  # margin max(2, ⌈0.2·20⌉) = 4
    assert t.rank_margin(r) == 4 and t.rank_margin(6) == 2
    clf = DegradationClassifier(t)
    cats = [clf.update(_m(i, rho=0.3, rank=24, r=r)).category for i in range(3)]
    assert cats == ["pending", "pending", "C1"]
    # r + 1 < rank < r + margin with a small angle: neither C1 nor C2
    assert DegradationClassifier(t).update(_m(0, rho=0.3, rank=22, r=r)).category == "indeterminate"
    # the angle alone triggers C1 evidence
    assert DegradationClassifier(t).update(_m(0, rho=0.3, theta=math.radians(20))).evidence["candidate"] == "C1"


def test_c3_by_margin_deficit_and_e_hi_gate() -> None:
    clf = DegradationClassifier(SupervisorThresholds(tau=0.05))
    d = [clf.update(_m(i, rho=0.01), margins_ok=False) for i in range(2)]
    assert [x.category for x in d] == ["pending", "C3"] and d[1].evidence["cause"] == "margins"
    clf = DegradationClassifier(SupervisorThresholds(tau=0.05))
    assert clf.update(_m(0, e=0.08, rho=0.01, s=0.9)).category == "pending"  # ē ≤ e_hi
    assert clf.update(_m(1, e=0.3, rho=0.01)).category == "indeterminate"  # no cause known


def test_c3_by_insufficient_gain_only_when_configured() -> None:
    """``c3_gain_cause``: an accurate ROM, ē > e_hi, no saturation and no margin deficit is C3
    (cause "gain") after c3_windows; a named cause still comes first, and ē ≤ e_hi stays
    below the C3 level. Off (the default, Definition 1 as written) the window is indeterminate."""
    t = SupervisorThresholds(tau=0.05, c3_gain_cause=True)
    clf = DegradationClassifier(t)
    d = [clf.update(_m(i, e=0.3, rho=0.01)) for i in range(2)]
    assert [x.category for x in d] == ["pending", "C3"] and d[1].evidence["cause"] == "gain"
    clf = DegradationClassifier(t)
    d = [clf.update(_m(i, e=0.3, rho=0.01, s=0.9), margins_ok=False) for i in range(2)]
    assert d[1].evidence["cause"] == "saturation"
    assert DegradationClassifier(t).update(_m(0, e=0.3, rho=0.01), margins_ok=False).evidence["cause"] == "margins"
    assert DegradationClassifier(t).update(_m(0, e=0.08, rho=0.01)).evidence.get("reason") == "below_e_hi"
    assert DegradationClassifier(t).update(_m(0, e=0.3, rho=0.1)).category == "indeterminate"  # ρ_lo ≤ ρ̄
    assert not SupervisorThresholds().c3_gain_cause
    assert DegradationClassifier(SupervisorThresholds(tau=0.05)).update(_m(0, e=0.3, rho=0.01)).category == "indeterminate"


def test_calibration_sets_tau_from_nominal_windows() -> None:
    """τ = tau_factor · q_0.9(ē) of the calibration windows: a swing to 0.05 among 0.02s sets it."""
    calib = [0.02, 0.03, 0.025, 0.02, 0.05, 0.02, 0.03, 0.02, 0.025, 0.02]
    clf = DegradationClassifier(SupervisorThresholds(calibration_windows=len(calib), tau_floor=0.0))
    for i, e in enumerate(calib):
        assert clf.update(_m(i, e=e)).evidence.get("calibrating")
    expected = 2.0 * float(np.quantile(calib, 0.9))
    assert clf.tau == pytest.approx(expected) and 0.06 < expected < 0.07
    assert clf.update(_m(len(calib), e=0.9 * expected)).category == "none"
    assert clf.update(_m(len(calib) + 1, e=1.1 * expected)).category == "indeterminate"


def test_thresholds_validate() -> None:
    with pytest.raises(ValueError):
        SupervisorThresholds(rho_lo=0.2, rho_hi=0.1)
    with pytest.raises(ValueError):
        SupervisorThresholds(unknown=1)


def test_a_declared_category_is_diagnosed_without_editing_the_classifier(monkeypatch):
    """One more row in the category table (here: a zone-'rom_accurate' category whose evidence is
    a large ē_w alone, declared before C3) is diagnosed after its persistence, decisive, and resets
    the counters like the built-in ones."""
    from aurora_flow.supervision import categories as cat_mod

    extra = cat_mod.DiagnosticCategory(
        "C4", "test category", "ē_w > 3 e_hi with an accurate ROM", "rom_accurate",
        lambda m, t, margins_ok: cat_mod.Evidence({"why": "big"}) if m.e_bar > 3 * t.e_hi else None,
        lambda n, h, t: n >= 2,
        cat_mod.Response("retune", {None: "retune_test"}),
        "aurora_flow.supervision.faults:inject_limit_cut", "aurora_flow.supervision.protocol:control_premise")
    monkeypatch.setattr(cat_mod, "CATEGORIES", {"C4": extra, **cat_mod.CATEGORIES})
    import aurora_flow.supervision.classifier as clf_mod

    monkeypatch.setattr(clf_mod, "CATEGORIES", cat_mod.CATEGORIES)
    clf = DegradationClassifier(SupervisorThresholds(tau=0.05))
    big = WindowMetrics(index=0, step=0, e_bar=0.5, rho_bar=0.01, s_bar=0.0, rho_hat=0.9, rank=None,
                        theta_max=None, order=4)
    first, second = clf.update(big), clf.update(replace(big, index=1, step=1))
    assert first.category == "pending" and first.evidence["candidate"] == "C4"
    assert second.category == "C4" and second.decisive and second.evidence["why"] == "big"
    assert clf.update(replace(big, index=2, step=2)).category == "pending"  # counters restarted


def test_a_threshold_sweep_scores_the_single_category_trials_of_its_zone():
    """ρ_hi and θ_thr move the ROM-inadequate categories (C1, C2); ρ_lo and e_hi the accurate one
    (C3). A composite trial (mixed) is no single category's score."""
    from aurora_flow.supervision.categories import single_trials

    assert single_trials("rom_inadequate") == ("C1", "C2")
    assert single_trials("rom_accurate") == ("C3",)
