"""Mid-run parameter changes (``perturbation: {θ: s, at: t[, ramp: T]}``): the schedule, the
runner applying it, validation, the supervised loop's response, and the robustness curve's
bookkeeping."""

from __future__ import annotations

import copy
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from aurora_flow import api
from aurora_flow.robustness import crossing_points, goals, scales, sweep_scenarios, table
from aurora_flow.spec import ScenarioSpec, SpecError
from aurora_flow.stages.changes import RAMP_UPDATES, Combined, ScheduledChange, parameter_scales
from aurora_flow.stages.runner import _Retargetable
from aurora_flow.supervision.plan import FaultPlan

sys.path.insert(0, str(Path(__file__).parents[1] / "supervision"))
from test_runtime import PIPELINE  # noqa: E402  (the suite's supervised heat plate)

#: its 40 s horizon leaves the monitor too little time after τ is set: 80 s
HEAT = PIPELINE | {"evaluation": PIPELINE["evaluation"] | {"duration": 80.0}}


def _pipeline(scenarios, **extra):
    d = copy.deepcopy(HEAT)
    d["evaluation"]["scenarios"] = scenarios
    return d | extra


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("change-cache")


def test_step_change_switches_at_its_onset_only():
    c = ScheduledChange.from_perturbation({"mass": 1.2, "at": 1.5}, Ts=0.1)
    assert (c.onset, c.end) == (15, 15)
    assert c.parameters_at(14, 0.1) is None
    assert c.parameters_at(15, 0.1) == {"mass": pytest.approx(1.2)}
    assert c.parameters_at(16, 0.1) is None
    assert c.scales_at(14) == {"mass": 1.0} and c.scales_at(400) == {"mass": pytest.approx(1.2)}


def test_ramp_moves_linearly_in_equal_updates_and_ends_exactly_at_the_target():
    Ts, at, ramp = 0.01, 2.0, 10.0
    c = ScheduledChange.from_perturbation({"mass": 0.5, "at": at, "ramp": ramp}, Ts)
    updates = [k for k in range(0, 2000) if c.parameters_at(k, Ts) is not None]
    assert updates[0] == 200 and updates[-1] == 1200
    assert len(updates) == RAMP_UPDATES + 1
    assert np.all(np.diff(updates) == 10)
    for k in updates:  # θ/θ₀ = 1 + (s − 1)(t − at)/T_r at each update
        assert c.parameters_at(k, Ts)["mass"] == pytest.approx(1.0 - 0.5 * (k - 200) / 1000)
    assert c.scales_at(5000)["mass"] == 0.5


def test_combined_modifier_moves_both_and_the_stepper_keeps_earlier_moves(chain):
    """A fault's ramp of one parameter after a change of another keeps the first: the
    re-targeted plant is the nominal at the accumulated scales."""
    change = ScheduledChange({"mass": 1.5}, onset=3)
    fault = FaultPlan("C2", onset=5, ramp_parameter="stiffness", ramp_rate=1.0, ramp_every=1)
    both = Combined(change, fault)
    assert both.parameters_at(3, 0.1) == {"mass": 1.5}
    assert both.parameters_at(5, 0.1) == {"stiffness": 1.0}
    assert both.parameters_at(4, 0.1) is None
    stepper = _Retargetable(chain, 0.1, "zoh", None)
    stepper.retarget(both.parameters_at(3, 0.1))
    stepper.retarget({"stiffness": 1.3})
    expected = _Retargetable(chain.at({"mass": 1.5, "stiffness": 1.3}), 0.1, "zoh", None)
    x, u = np.linspace(0.1, 1.0, chain.n), np.ones(chain.m)
    np.testing.assert_allclose(stepper.step(x, u), expected.step(x, u), rtol=1e-12)
    forgot = _Retargetable(chain.at({"stiffness": 1.3}), 0.1, "zoh", None)
    assert not np.allclose(stepper.step(x, u), forgot.step(x, u))


@pytest.fixture(scope="module")
def chain():
    from aurora_flow.registry import default_registry

    plugin = default_registry().get("system", "msd_chain")
    return plugin.build(plugin.Params(n_masses=4))


def test_timing_keys_are_validated():
    assert parameter_scales({"mass": 1.2, "at": 3.0, "ramp": 1.0}) == {"mass": 1.2}
    with pytest.raises(ValueError, match="needs perturbation.at"):
        ScenarioSpec(name="x", perturbation={"mass": 1.2, "ramp": 1.0})
    with pytest.raises(ValueError, match="must be ≥ 0"):
        ScenarioSpec(name="x", perturbation={"mass": 1.2, "at": -1.0})
    with pytest.raises(ValueError, match="nothing changes"):
        ScenarioSpec(name="x", perturbation={"at": 1.0})


def test_a_change_after_the_run_ends_is_a_located_error():
    with pytest.raises(SpecError) as err:
        api.validate(_pipeline([{"name": "late", "perturbation": {"conductivity": 1.2, "at": 90.0}}]))
    (issue,) = err.value.issues
    assert issue.path == "evaluation.scenarios[0].perturbation.at"
    assert "after the run ends" in issue.message


def test_change_at_zero_is_the_perturbed_run_and_a_later_one_leaves_the_past_alone(cache_dir):
    out = api.run(_pipeline([
        {"name": "nominal"},
        {"name": "from-start", "perturbation": {"conductivity": 3.0}},
        {"name": "at-zero", "perturbation": {"conductivity": 3.0, "at": 0.0}},
        {"name": "at-45", "perturbation": {"conductivity": 3.0, "at": 45.0}},
    ]), cache_dir=cache_dir)
    assert out.ok
    sc = {s["name"]: s for s in out.result["evaluation"]["scenarios"]}
    art = {n.split("[")[1][:-1]: r.output.artifact for n, r in out.nodes.items() if n.startswith("evaluation[")}
    assert sc["at-zero"]["j_track"] == pytest.approx(sc["from-start"]["j_track"], rel=1e-12)
    before = art["at-45"].t < 45.0
    np.testing.assert_array_equal(art["at-45"].Y[before], art["nominal"].Y[before])
    assert not np.allclose(art["at-45"].Y[~before], art["nominal"].Y[~before])
    change = sc["at-45"]["change"]
    assert change["at"] == pytest.approx(45.0, abs=0.1) and change["scored_from"] == change["at"]
    assert art["at-45"].change == (change["at"], change["complete_at"])
    assert sc["at-45"]["j_track"] != sc["nominal"]["j_track"]


@pytest.mark.parametrize(("scale", "responses"), [(2.0, 1), (1.05, 0)])
def test_a_mid_run_step_routes_one_response_when_it_crosses_tau_and_none_when_it_does_not(scale, responses,
                                                                                          cache_dir):
    out = api.run(_pipeline([{"name": "step", "perturbation": {"conductivity": scale, "at": 45.0}}],
                            supervision={"mode": "aurora"}), cache_dir=cache_dir)
    assert out.ok
    (sc,) = out.result["evaluation"]["scenarios"]
    sup, change = sc["supervision"], sc["change"]
    assert change["monitored_before"] and sup["tau_set_at"] < change["at"]
    routed = [e for e in sup["events"] if e["diagnosis"] in ("C1", "C2", "C3", "instability")
              and e["response"] not in ("busy", "escalate")]  # a response asked for, not a diagnosis held back
    assert (change["peak_e_bar_over_tau"] > 1.0) == (responses > 0)
    assert len(routed) == responses
    Ts = sup["window_seconds"] / sup["window_steps"]
    assert all(e["step"] * Ts >= change["at"] for e in routed)  # nothing before the change arrived


def test_specified_tau_is_used_as_given(cache_dir):
    out = api.run(_pipeline([{"name": "step", "perturbation": {"conductivity": 3.0, "at": 45.0}}],
                            supervision={"mode": "aurora", "tau": 0.5}), cache_dir=cache_dir)
    (sc,) = out.result["evaluation"]["scenarios"]
    assert sc["supervision"]["tau"] == 0.5 and sc["supervision"]["tau_source"] == "specified"
    with pytest.raises(SpecError, match="given twice"):
        api.validate(_pipeline([{"name": "n"}], supervision={"mode": "aurora", "tau": 0.5,
                                                              "thresholds": {"tau": 0.4}}))


def test_sweep_scenarios_and_the_curve_bookkeeping():
    assert scales([2.0, 1.5]) == pytest.approx([0.5, 2 / 3, 1.5, 2.0])
    scen = sweep_scenarios(["mass", "actuator_gain"], [2.0], at=10.0, reference=None)
    assert [s["perturbation"] for s in scen] == [{"mass": 0.5, "at": 10.0}, {"mass": 2.0, "at": 10.0},
                                                 {"actuator_gain": 0.5, "at": 10.0},
                                                 {"actuator_gain": 2.0, "at": 10.0},
                                                 {"actuator_gain": 0.6, "at": 10.0}]
    compared = {"scenarios": [
        {"name": "a", "perturbation": {"mass": 2.0, "at": 1.0},
         "none": {"j_track": 10.0, "j_track_after": 12.0, "stable": True},
         "rls": {"j_track": 9.0, "j_track_after": 11.0, "stable": True},
         "aurora": {"j_track": 8.0, "j_track_after": 9.0, "peak_e_bar_over_tau": 2.0, "stable": True}},
        {"name": "b", "perturbation": {"mass": 3.0, "at": 1.0},
         "none": {"j_track": 10.0, "j_track_after": 20.0, "stable": True},
         "rls": {"j_track": "inf", "j_track_after": "inf", "stable": False},
         "aurora": {"j_track": 8.0, "j_track_after": 21.0, "peak_e_bar_over_tau": 3.0, "stable": True}},
        {"name": "c", "perturbation": {"mass": 0.8, "at": 1.0},
         "none": {"j_track": 10.0, "j_track_after": 5.0, "stable": True},
         "rls": {"j_track": 10.0, "j_track_after": 5.0, "stable": True},
         "aurora": {"j_track": 10.0, "j_track_after": 5.04, "peak_e_bar_over_tau": 0.5, "stable": True}},
    ]}
    rows = table(compared, ["none", "rls", "aurora"])
    assert [r["scale"] for r in rows] == [0.8, 2.0, 3.0]
    assert rows[2]["rls"] == math.inf and rows[1]["aurora"] == 9.0
    assert [r["crossed"] for r in rows] == [False, True, True]
    assert crossing_points(rows) == {"mass": {"up": 2.0, "down": None}}
    g = goals(rows)
    assert g["aurora_worse_than_static"] == ["massx3"]  # 21 > 20·1.01; 5.04 ≤ 5·1.01 is within the tolerance
    assert (g["crossed"], g["better_than_static_where_crossed"], g["better_than_rls_where_crossed"]) == (2, 1, 2)


def test_robustness_curve_end_to_end(cache_dir, tmp_path, capsys):
    """`aurora compare --sweep`: the change arrives one window after τ was set, every scenario
    is scored from it, the table, crossing points and figure are written."""
    from aurora_flow.cli import main

    pipeline = tmp_path / "heat.yaml"
    import yaml

    pipeline.write_text(yaml.safe_dump(_pipeline([{"name": "nominal"}])))
    code = main(["compare", str(pipeline), "--sweep", "--sizes", "3", "--modes", "none,aurora",
                 "--cache-dir", str(cache_dir), "--out", str(tmp_path / "out"), "--quiet"])
    text = capsys.readouterr().out
    assert code == 0, text
    import json

    result = json.loads((tmp_path / "out" / "robustness.json").read_text())
    assert (tmp_path / "out" / "robustness.png").stat().st_size > 5000
    assert [(r["parameter"], r["scale"]) for r in result["rows"]] == [("conductivity", pytest.approx(1 / 3)),
                                                                      ("conductivity", 3.0)]
    assert result["tau_source"] == "calibrated" and result["change_at"] > result["monitor_start"]
    assert result["duration"] == pytest.approx(result["change_at"] + 80.0)
    for row in result["rows"]:
        assert isinstance(row["none"], float) and isinstance(row["aurora"], float)
        assert row["crossed"] is not None
    assert "crossing point conductivity" in text and "J_track [%] from the change on" in text


@pytest.mark.parametrize("margin", [1.0, None])
def test_a_response_that_makes_the_loop_worse_is_reverted_and_not_asked_again(margin, cache_dir):
    """Conductivity ×5 needs more heat than the heaters have: the inputs sit at the limit and
    the RLS estimate of B from that (constant-input) data is wrong, so its redesign drives the
    heaters to the other limit. The first full window after it tracks > 2× worse than the one
    before: the design is reverted (revert-on-degradation) and C2 escalates from then on;
    ``degradation_margin: null`` keeps it. (The guard that would have rejected the design before
    it deployed is off here; the next test has it on.)"""
    out = api.run(_pipeline([{"name": "step", "perturbation": {"conductivity": 5.0, "at": 45.0}}],
                            supervision={"mode": "aurora", "degradation_margin": margin,
                                         "robust_to_current": False}), cache_dir=cache_dir)
    (sc,) = out.result["evaluation"]["scenarios"]
    events = sc["supervision"]["events"]
    first = next(i for i, e in enumerate(events) if e["response"] == "rls_update")
    reverts = [e for e in events if e["diagnosis"] == "degradation"]
    if margin is None:
        assert reverts == []
        return
    (revert,) = reverts
    after = [e for e in events[first + 1:] if e["response"] != "busy"]  # diagnoses while it was validated
    assert after[0] is revert and revert["response"] == "revert"
    assert [s["kind"] for s in events[first]["switch"]] == ["validating", "validated", "deployed"]
    assert revert["evidence"]["e_bar"] > 2.0 * revert["evidence"]["e_bar_before"]
    assert revert["switch"][0]["kind"] == "reverted"
    later = after[1:]
    assert later and all(e["response"] == "escalate" for e in later if e["diagnosis"] == "C2")
    assert sc["supervision"]["deployed"][-1] != "rls"  # the loop ended on the design before the response


def test_a_response_whose_controller_destabilizes_the_current_rom_is_rejected_before_it_deploys(cache_dir):
    """The same conductivity ×5 step under ``robust_to_current`` (the default): the RLS redesign
    that drove the heaters to the other limit closes an unstable loop on the ROM in force, so it
    is rejected when it is proposed (no deployment, no revert), and J after the change is no
    worse than the static design's."""
    scenario = [{"name": "step", "perturbation": {"conductivity": 5.0, "at": 45.0}}]
    out = api.run(_pipeline(scenario, supervision={"mode": "aurora"}), cache_dir=cache_dir)
    (sc,) = out.result["evaluation"]["scenarios"]
    first = next(e for e in sc["supervision"]["events"] if e["response"] == "rls_update")
    assert [s["kind"] for s in first["switch"]] == ["validating", "validated", "rejected"]
    assert first["switch"][-1]["cross_radius"] > 1.0
    assert not [e for e in sc["supervision"]["events"] if e["diagnosis"] == "degradation"]
    (static,) = api.run(_pipeline(scenario), cache_dir=cache_dir).result["evaluation"]["scenarios"]
    assert sc["change"]["j_track_after"] <= 1.01 * static["change"]["j_track_after"]


def test_bumpless_alignment_continues_the_applied_input():
    """After a hand-over the new LQR's first input equals the one the loop applied last
    (integrator initialization); a design without integral action has nothing to align."""
    from aurora_flow.supervision.runtime import _transfer
    from aurora_flow.testing import tiny_dataset, tiny_rom, tiny_system
    from aurora_flow_plugins.controllers.lqr import LQR, LQRParams

    system = tiny_system()
    data = tiny_dataset(system)
    rom = tiny_rom(system, data)
    make = LQR()
    old = make.design(rom, data, system.metadata, LQRParams(rho=1.0, integral=True)).policy()
    new_design = make.design(rom, data, system.metadata, LQRParams(rho=0.3, integral=True))
    x = np.linspace(-0.01, 0.01, system.n)
    y, y_ref = np.asarray(system.C @ x, dtype=float), np.full(system.p, 0.02)
    old.reset(y, x)
    old.z = np.full(old.z.shape, 0.01)
    u_last = old.step(y, y_ref)
    lo, hi = new_design.u_limits
    assert np.all((u_last > lo) & (u_last < hi)), "the inputs must stay inside the limits for this test"
    new = new_design.policy()
    _transfer(old, new, y, x, u_last=u_last, y_ref=y_ref)
    np.testing.assert_allclose(new.step(y, y_ref), u_last, atol=1e-10)
    unaligned = new_design.policy()
    _transfer(old, unaligned, y, x)
    assert not np.allclose(unaligned.step(y, y_ref), u_last, atol=1e-3)
    plain = make.design(rom, data, system.metadata, LQRParams(rho=0.3, integral=False)).policy()
    plain.reset(y, x)
    z = plain.z.copy()
    plain.align(u_last, y, y_ref, x)
    np.testing.assert_array_equal(plain.z, z)


@pytest.mark.parametrize(("new", "current", "deployed"), [(0.1, 0.5, True), (0.5, 0.5, False), (0.7, 0.5, False),
                                                          (float("nan"), 0.5, True)])
def test_a_new_rom_deploys_only_when_it_predicted_the_live_window_better(new, current, deployed):
    """ROM validation: the shadow monitor's ρ̄_w of the redesign's ROM against the current ROM's
    latest ρ̄_w; a window the shadow could not score (NaN) does not hold the redesign back."""
    from types import SimpleNamespace

    from aurora_flow.supervision.responses import Event
    from aurora_flow.supervision.runtime import SupervisedLoop

    proposed = []
    event = Event(0, 10, "C2", "rls_update")
    loop = SimpleNamespace(_trial=(None, SimpleNamespace(label="rls"), event, ("rls_update", {}), 0),
                           metrics=[SimpleNamespace(rho_bar=current), SimpleNamespace(rho_bar=float("nan"))],
                           _propose=lambda k, design, ev, request, tries: proposed.append((k, design.label)))
    SupervisedLoop._validated(loop, 42, SimpleNamespace(rho_bar=new))
    assert loop._trial is None
    assert proposed == ([(42, "rls")] if deployed else [])
    assert event.switch[-1]["kind"] == ("validated" if deployed else "rejected")
    assert event.switch[-1]["rho_bar_current"] == current  # the latest finite residual of the current ROM


def test_a_rerun_from_the_cache_reproduces_the_supervised_run(tmp_path):
    """Two RLS responses in a row: the second continues the first's estimate when the basis is
    unchanged. A redesign read back from the cache holds an equal copy of the basis, not the same
    array; the run must not depend on which (an identity test once made a rerun differ)."""
    pipeline = _pipeline([{"name": "step", "perturbation": {"conductivity": 0.5, "at": 45.0}}],
                         supervision={"mode": "aurora"})
    first = api.run(pipeline, cache_dir=tmp_path)
    again = api.run(pipeline, cache_dir=tmp_path, rerun=["evaluation"])
    (a,), (b,) = first.result["evaluation"]["scenarios"], again.result["evaluation"]["scenarios"]
    rls = [e for e in b["supervision"]["events"] if e["response"] == "rls_update"]
    assert len(rls) >= 2 and any(e["nodes"]["executed"] == [] for e in rls)  # the rerun read redesigns back
    assert b["j_track"] == a["j_track"]
    assert [e["step"] for e in b["supervision"]["events"]] == [e["step"] for e in a["supervision"]["events"]]


def test_the_cross_loop_radius_closes_the_new_compensator_on_the_current_rom():
    """The robust_to_current guard's number: x⁺ = a x + u, y = x under u = −k y has radius |a − k|;
    a compensator with a state (an integrator ξ⁺ = ξ + y, u = −k y − c ξ) is closed as
    [[a − k, −c], [1, 1]]; the oracle estimator and a nonlinear ROM have no output-feedback loop."""
    from types import SimpleNamespace

    from aurora_flow.contracts import LinearROM
    from aurora_flow.supervision.runtime import cross_loop_radius

    def rom(a):
        one = np.ones((1, 1))
        return LinearROM("test", one, one, np.zeros((1, 1)), one, one, np.zeros((1, 1)), a * one, one, 0.1)

    static = SimpleNamespace(needs_full_state=False, compensator_state_space=lambda: (
        np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[-0.5]])))
    assert cross_loop_radius(static, rom(1.1)) == pytest.approx(0.6)
    assert cross_loop_radius(static, rom(1.8)) == pytest.approx(1.3)
    k, c = 0.5, 0.1
    integral = SimpleNamespace(needs_full_state=False, compensator_state_space=lambda: (
        np.ones((1, 1)), np.ones((1, 1)), np.array([[-c]]), np.array([[-k]])))
    expected = max(abs(np.linalg.eigvals(np.array([[1.1 - k, -c], [1.0, 1.0]]))))
    assert cross_loop_radius(integral, rom(1.1)) == pytest.approx(expected)
    assert cross_loop_radius(SimpleNamespace(needs_full_state=True, compensator_state_space=static.compensator_state_space),
                             rom(1.1)) is None
    assert cross_loop_radius(static, object()) is None


def test_a_change_inside_the_transient_is_scored_over_the_whole_scoring_window_of_a_regulation_loop(cache_dir):
    """A regulation scenario (y_ref ≡ 0, a disturbance) whose change arrives before T_trans: the
    score after the change starts at T_trans too, so it is the scenario's own J, relative to the
    open loop (a tracking score would divide by ‖y_ref‖ = 0)."""
    regulation = {"reference": {"kind": "step", "amplitude": 0.0}, "duration": 30.0,
                  "disturbance": {"kind": "noise", "amplitude": 0.3, "period": 0.5, "channel": "input"}}
    d = _pipeline([{"name": "early", "perturbation": {"conductivity": 1.5, "at": 0.5}}])
    d["evaluation"] = d["evaluation"] | regulation
    (sc,) = api.run(d, cache_dir=cache_dir).result["evaluation"]["scenarios"]
    assert sc["j_track_kind"] == "relative_to_open_loop"
    assert sc["change"]["scored_from"] == sc["t_trans"] > sc["change"]["at"]
    assert math.isfinite(sc["j_track"]) and sc["change"]["j_track_after"] == sc["j_track"]


def test_an_unstable_run_scores_inf_after_its_change():
    """The change record of a diverged run says "inf" (JSON has no ∞), with its times."""
    from types import SimpleNamespace

    from aurora_flow.stages.evaluation import change_record

    signals = SimpleNamespace(change=SimpleNamespace(onset=30, end=50), Ts=0.1, offset=0.0)
    record = change_record(signals, SimpleNamespace(stable=False), 1.0, regulation=False)
    assert record == {"at": 3.0, "complete_at": 5.0, "j_track_after": "inf", "scored_from": 3.0}
