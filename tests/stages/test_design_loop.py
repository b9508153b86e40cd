"""The design loop (``design_loop``, Algorithm 1 Phase 1; :mod:`aurora_flow.design_loop`).

What is checked, exactly:

- on a small heat plate whose initial POD ROM is inaccurate (ε ≈ 0.48), the loop routes C1,
  enriches the ROM, keeps only redesigns that lower the mean J_track, stops with its reason
  (here: J/J* within the tolerance), reports η and k90 against J*, and its ``design.yaml``
  reproduces the final design;
- with an accurate ROM (ε < ρ_lo) the evidence routes C3: only the control node and the
  evaluations re-execute, system, data and ROM come from the cache;
- the routing rule itself on hand-made evidence: each zone of Definition 1 and the stops.
"""

from __future__ import annotations

import json

import pytest
from aurora_flow_plugins.llm_backends.rule_based import select_redesign

from aurora_flow import api
from aurora_flow.design_loop import Change, RhoSearch
from aurora_flow.testing import small_pipeline_yaml


def _pipeline(tmp_path, rom: str, order: int, *, reference: bool, iterations: int = 10, loop: str = ""):
    text = small_pipeline_yaml("loop", n=5, rom=rom, rom_params=f"{{order: {order}}}")
    if reference:
        text = text.replace("evaluation:\n", "evaluation:\n  reference_design: full_order\n", 1)
    path = tmp_path / f"{rom}-{order}.yaml"
    path.write_text(text + f"design_loop: {{iterations: {iterations}{loop}}}\n")
    return path


def test_design_loop_enriches_an_inaccurate_rom_and_stops_at_the_yardstick(tmp_path):
    out = tmp_path / "out"
    outcome = api.run(_pipeline(tmp_path, "pod_galerkin", 4, reference=True), out=out, cache_dir=tmp_path / "c")
    loop = outcome.result["design_loop"]
    steps = loop["iterations"]
    assert steps[1]["diagnosis"].startswith("C1") and steps[1]["change"]["node"] == "rom"
    accepted = [s for s in steps if s.get("accepted")]
    assert all(b["j_track"] < a["j_track"] for a, b in zip(accepted, accepted[1:]))
    assert loop["j_final"] == accepted[-1]["j_track"] < loop["j0"] / 10
    assert steps[-1]["change"] is None and steps[-1]["diagnosis"]  # the stop, with its reason
    assert outcome.result["evaluation"]["j_ratio"] <= 1.1
    assert loop["eta_final"] >= 0.95 and loop["k90"] is not None and loop["k90"] <= 5

    again = api.run(out / "design.yaml", cache_dir=tmp_path / "c")
    assert "design_loop" not in again.result
    assert again.result["evaluation"]["j_track_mean"] == pytest.approx(loop["j_final"], rel=1e-12)
    assert json.loads((out / "run.json").read_text())["design_loop"]["j_final"] == loop["j_final"]


@pytest.mark.parametrize("loop, factor", [("", 4.0), (", rho_factor: 10", 10.0)])
def test_an_accurate_rom_routes_c3_and_only_the_control_node_reruns(tmp_path, loop, factor):
    outcome = api.run(_pipeline(tmp_path, "balanced_truncation", 12, reference=False, iterations=1, loop=loop),
                      cache_dir=tmp_path / "c")
    step = outcome.result["design_loop"]["iterations"][1]
    assert step["diagnosis"].startswith("C3") and step["change"]["node"] == "control"
    assert step["change"]["parameter"] == "rho"
    assert step["change"]["to"] == pytest.approx(step["change"]["from"] / factor)  # the loop's own factor
    assert {"system", "data", "rom"} <= set(step["cached"])
    assert set(step["executed"]) == {"control", "evaluation[nominal]", "evaluation[conductivity-20pct]",
                                     "evaluation[conductivity+20pct]"}


EVIDENCE = {"rho_lo": 0.05, "rho_hi": 0.15, "saturation_hi": 0.3, "j_tolerance": 0.1, "rho": 1.0,
            "rom_failed_checks": [], "control_failed_checks": [], "unstable_scenarios": [], "failed_nodes": [],
            "saturation": 0.0, "j_ratio": None, "j_track": 2.0}
OPTIONS = ["rom.order=9", "control.rho=4", "control.rho=0.25", "stop"]


@pytest.mark.parametrize("facts, choice, cause", [
    ({"rom_error": 0.3}, "rom.order=9", "C1"),
    ({"rom_error": 0.01, "rom_failed_checks": ["hinf_relative"]}, "rom.order=9", "C1"),
    ({"rom_error": 0.1}, "rom.order=9", "indeterminate"),
    ({"rom_error": 0.01}, "control.rho=0.25", "C3"),
    ({"rom_error": 0.01, "saturation": 0.5}, "control.rho=4", "C3"),
    ({"rom_error": 0.01, "control_failed_checks": ["sigma_min_return_difference"]}, "control.rho=4", "C3"),
    ({"rom_error": 0.01, "slow_loop": ["closed_loop_spectral_radius"]}, "control.rho=0.25", "C3"),
    ({"rom_error": 0.01, "j_ratio": 1.05}, "stop", "J/J*"),
    ({"rom_error": 0.01, "failed_nodes": ["control"]}, "stop", "stop"),
    ({"rom_error": 0.3, "failed_nodes": ["rom"]}, "stop", "stop"),
])
def test_redesign_rule_follows_the_zones(facts, choice, cause):
    picked, why = select_redesign(OPTIONS, EVIDENCE | facts)
    assert picked == choice and why.startswith(cause)


def test_redesign_rule_escalates_to_a_richer_rom_when_the_retunes_are_used_up():
    picked, why = select_redesign(["rom.order=9", "stop"], EVIDENCE | {"rom_error": 0.01, "j_ratio": 3.0})
    assert picked == "rom.order=9" and why.startswith("escalate")


def test_redesign_rule_stops_when_the_routed_change_is_used_up():
    picked, why = select_redesign(["stop"], EVIDENCE | {"rom_error": 0.01})
    assert picked == "stop" and "nothing routes" in why


@pytest.mark.parametrize("options, facts, choice, reason", [
    (OPTIONS, {}, "control.rho=0.25", ""),                                       # bolder first
    (["rom.order=9", "control.rho=4", "stop"], {}, "control.rho=4", ""),         # the bolder side used up
    (OPTIONS, {"input_cost_share": 1e-7}, "control.rho=4", "inactive"),          # a smaller ρ cannot move the gain
    (["rom.order=9", "control.rho=0.25", "stop"], {"input_cost_share": 1e-7}, "rom.order=9", "escalate"),
    (OPTIONS, {"input_cost_share": 0.2}, "control.rho=0.25", ""),                # an active weight: as without it
    (OPTIONS, {"bracketed": ["bolder"]}, "control.rho=0.25", "bracket"),
])
def test_redesign_rule_walks_the_rho_trade_off(options, facts, choice, reason):
    picked, why = select_redesign(options, EVIDENCE | {"rom_error": 0.01} | facts)
    assert picked == choice and reason in why


def _walk(search, side, outcomes):
    """Probe ``side`` of ``search`` once per outcome; the probed values."""
    values = []
    for outcome in outcomes:
        value = search.next_probe(side)
        values.append(value)
        search.observe(Change("control", "rho", search.kept, value), outcome)
    return values


def test_the_rho_search_squares_its_step_across_a_flat_stretch_and_bisects_an_overshoot():
    search = RhoSearch(1.0, 4.0)
    assert _walk(search, "gentler", ["flat"] * 5) == pytest.approx([4.0, 16.0, 256.0, 65536.0, 4.0**16])
    assert search.next_probe("gentler") is None  # no farther than factor^16
    search = RhoSearch(1.0, 4.0)
    assert _walk(search, "gentler", ["flat", "flat", "overshoot", "flat"]) == pytest.approx([4.0, 16.0, 256.0, 64.0])
    assert search.bracketed() == ["gentler"] and search.next_probe("gentler") == pytest.approx(128.0)
    search.observe(Change("control", "rho", 1.0, 128.0), "kept")
    assert search.kept == 128.0
    assert search.next_probe("gentler") is None  # the bracket [128, 256] is within √4
    assert search.next_probe("bolder") is None  # the side it came from scored worse


def test_the_rho_search_closes_a_side_that_scored_worse_and_restarts_after_another_change():
    search = RhoSearch(2.0, 4.0)
    assert _walk(search, "bolder", ["worse"]) == pytest.approx([0.5])
    assert search.next_probe("bolder") is None and search.next_probe("gentler") == pytest.approx(8.0)
    search.observe(Change("rom", "order", 9, 14), "kept")
    assert search.next_probe("bolder") == pytest.approx(0.5)


def _record(j: float, performs: bool, failed: int, stable: bool = True) -> dict:
    return {"status": "ok",
            "evaluation": {"j_track_mean": j, "scenarios": [{"name": "s", "stable": stable}]},
            "verdict": {"criteria": {"performs": performs},
                        "failed_checks": [{"stage": "control", "name": f"c{i}"} for i in range(failed)],
                        "accepted": []}}


def test_a_design_that_performs_outranks_one_with_fewer_failed_checks():
    from aurora_flow.api import _improves

    tracks = _record(30.0, performs=True, failed=1)
    useless = _record(400.0, performs=False, failed=0)
    assert _improves(tracks, useless, 0.02) and not _improves(useless, tracks, 0.02)
    # among designs that perform, fewer failed checks first, then J by the margin
    clean = _record(35.0, performs=True, failed=0)
    assert _improves(clean, tracks, 0.02) and not _improves(tracks, clean, 0.02)
    assert _improves(_record(29.0, True, 1), tracks, 0.02)
    assert not _improves(_record(29.9, True, 1), tracks, 0.02)  # within the margin


def test_inside_a_bracket_the_rho_search_follows_the_checks_not_j():
    search = RhoSearch(1.0, 4.0)
    outcomes = ["flat", "flat", "overshoot", "worse", "fragile"]
    assert _walk(search, "gentler", outcomes) == pytest.approx([4.0, 16.0, 256.0, 64.0, 128.0])
    assert (search.sides["gentler"].inner, search.sides["gentler"].outer) == pytest.approx((64.0, 128.0))
    assert search.next_probe("gentler") is None  # [64, 128] is within √4


@pytest.mark.parametrize("value, slow", [(0.9999, True), (1.02, False)])
def test_a_radius_check_failed_below_one_reads_as_a_slow_loop_not_a_fragile_one(tmp_path, value, slow):
    from aurora_flow.design_loop import evidence
    from aurora_flow.pipeline import load_pipeline
    from aurora_flow.spec import DesignLoopSpec

    pipeline = load_pipeline(_pipeline(tmp_path, "balanced_truncation", 12, reference=False))
    check = {"name": "closed_loop_spectral_radius", "value": value, "threshold": 0.999, "passed": False}
    record = {"nodes": [], "control": {"verification": [check]}, "evaluation": {"scenarios": []}}
    facts = evidence(record, pipeline, DesignLoopSpec())
    assert facts["slow_loop"] == (["closed_loop_spectral_radius"] if slow else [])
    assert facts["control_failed_checks"] == ([] if slow else ["closed_loop_spectral_radius"])


@pytest.mark.parametrize("kept_failed, trial, outcome", [
    (0, (30.0, 0), "worse"),       # as many checks, J up by 20 %
    (1, (30.0, 1), "flat"),        # the kept design fails a check: J rising on the way does not close the side
    (0, (20.0, 1), "overshoot"),   # tracks better, fails a check
    (0, (30.0, 1), "fragile"),
    (0, (25.2, 0), "flat"),        # within the 1 % margin
])
def test_a_probe_is_read_against_the_kept_design(kept_failed, trial, outcome):
    from aurora_flow.api import _outcome

    kept = _record(25.0, performs=True, failed=kept_failed)
    assert _outcome(_record(trial[0], performs=True, failed=trial[1]), kept, 0.01, accepted=False) == outcome
