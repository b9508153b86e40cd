"""Supervised runtime end to end on a small heat plate: modes, graph work per event, faults CLI."""

from __future__ import annotations

import json
import math
import re

import pytest

from aurora_flow import api
from aurora_flow.cli import main
from aurora_flow.spec import PipelineSpec
from aurora_flow.supervision.monitor import window_hop

PIPELINE = {
    "name": "heat-supervised",
    "system": {"plugin": "heat2d", "params": {"n": 10, "conductivity": 0.01}},
    "data": {"excitation": {"plugin": "prbs"}, "amplitude": 0.5},
    "rom": {"plugin": "pod_galerkin", "params": {"energy": 0.995}},
    "control": {"plugin": "lqr", "params": {"rho": 1.0, "integral": True, "integral_weight": 100.0,
                                            "estimator": "kalman", "measurement_noise": 0.3}},
    "evaluation": {"reference": {"kind": "step", "amplitude": 1.0, "start": 1.0}, "noise_std": 0.005,
                   "duration": 40.0, "scenarios": [{"name": "conductivity+20pct", "perturbation": {"conductivity": 1.2}}]},
}


def _spec(mode: str, **sup) -> PipelineSpec:
    return PipelineSpec.model_validate(PIPELINE | {"supervision": {"mode": mode, **sup}})


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("sup-cache")


@pytest.mark.parametrize("mode", ["gain_scheduled", "rls", "aurora"])
def test_modes_run_and_report(mode, cache_dir, tmp_path):
    out = api.run(_spec(mode), out=tmp_path, cache_dir=cache_dir)
    assert out.ok, [n.error for n in out.nodes.values() if n.error]
    record = json.loads((tmp_path / "run.json").read_text())
    sup = record["supervision"]
    assert sup["mode"] == mode
    sc = sup["scenarios"]["conductivity+20pct"]
    assert sc["windows"] > 10 and sc["metrics"]["e_bar"] is not None
    assert (tmp_path / "supervision.png").stat().st_size > 1000
    j = record["evaluation"]["scenarios"][0]["j_track"]
    assert isinstance(j, float) and math.isfinite(j)
    if mode == "gain_scheduled":
        pre = sc["events"][0]
        assert pre["response"] == "gain_schedule_precompute"
        # 5 re-projected ROMs and 5 controllers; the pipeline's own nodes come from memory
        assert len(pre["nodes"]["executed"]) + len([n for n in pre["nodes"]["cached"] if "@" in n]) == 10
        assert set(pre["nodes"]["cached"]) >= {"system", "data", "rom"}
        assert sc["deployed"][0] == "conductivity=1.2"  # scheduled on the measured θ from the start


def test_repeated_redesign_is_served_from_cache(cache_dir):
    """Gain-schedule designs are content-addressed: a second run finds them in the cache."""
    spec = _spec("gain_scheduled")
    first = api.run(spec, cache_dir=cache_dir, rerun=["evaluation"])
    second = api.run(spec, cache_dir=cache_dir, rerun=["evaluation"])
    ev1 = first.nodes["evaluation[conductivity+20pct]"].output.report["supervision"]["events"][0]["nodes"]
    ev2 = second.nodes["evaluation[conductivity+20pct]"].output.report["supervision"]["events"][0]["nodes"]
    assert ev2["executed"] == [] and len([n for n in ev2["cached"] if "@" in n]) == 10
    assert len(ev1["executed"]) + len(ev1["cached"]) == len(ev2["cached"])


def test_c2_ramp_raises_the_residual_monotonically(cache_dir):
    """The sized C2 injection degrades the loop and drives ρ̄_w up window after window while the
    parameter ramps (the C2 signature), with the state in span Φ."""
    from aurora_flow.supervision import scenario as supervised

    out = api.run(_spec("aurora"), cache_dir=cache_dir)
    node = out.assembly.graph.nodes["evaluation[conductivity+20pct]"]["node"]
    inputs = {k: out.nodes[k].output.artifact for k in ("system", "data", "rom", "control")}
    cfg = dict(node.config) | {"fault": {"category": "C2", "seed": 0, "magnitude": 2, "post_windows": 150,
                                         "respond": False},
                               "scenario": {"name": "c2", "perturbation": {}, "reference": None, "seed": 0}}
    res = supervised.run(cfg, inputs)
    fault = res.report["fault"]
    assert fault["ramp"]["degrades"] and fault["ramp_steps"] is not None
    assert fault["degraded"] and fault["predicted"] == "C2"
    s = res.artifact.series
    onset = fault["onset"] / s["Ts"]
    hold = onset + fault["ramp_steps"]
    ramping = [r for k, r in zip(s["step"], s["rho_bar"]) if onset + 50 < k <= hold and r is not None]
    before = [r for k, r in zip(s["step"], s["rho_bar"]) if k < onset and r is not None]
    assert max(before) < 0.05 and ramping[-1] > 5 * max(before)
    assert sum(b > a for a, b in zip(ramping, ramping[1:])) > 0.6 * (len(ramping) - 1)
    theta = [th for k, th in zip(s["step"], s["theta_deg"]) if k > onset and th is not None]
    assert max(theta) < 15.0
    # the probe read the protocol's "in span Φ" as the monitor reads the trial until the hold
    assert fault["ramp"]["in_span"]
    probe_theta = max(th for k, th in zip(s["step"], s["theta_deg"]) if onset < k <= hold and th is not None)
    assert fault["ramp"]["theta_deg"] == pytest.approx(probe_theta, abs=0.05)


def test_faults_cli_json(tmp_path, capsys):
    path = tmp_path / "p.yaml"
    import yaml

    path.write_text(yaml.safe_dump(PIPELINE | {"supervision": {"mode": "aurora"}}))
    code = main(["faults", str(path), "--category", "C3", "--seeds", "1", "--magnitudes", "1", "--json",
                 "--cache-dir", str(tmp_path / "c"), "--option", "post_windows=30"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result["accuracy"]) >= {"C3", "overall"}
    trial = result["trials"][0]
    assert trial["truth"] == "C3" and "predicted" in trial
    assert 0.0 <= result["accuracy"]["overall"] <= 1.0
    # whether the injection degraded the loop is reported, and the degraded-only accuracy counts those trials
    assert trial["degraded"] == (trial["peak_e_bar_over_tau"] > 1.0)
    assert result["degraded"]["trials"]["C3"] == int(trial["degraded"])
    if trial["degraded"]:
        assert result["degraded"]["accuracy"]["C3"] == float(trial["correct"])


def test_faults_cli_text_reports_the_c2_protocol_check(tmp_path, capsys):
    """The table printed without --json: per trial truth/prediction, accuracy, and how many C2
    drifts met the protocol's "trajectory stays in span Φ"."""
    path = tmp_path / "p.yaml"
    import yaml

    path.write_text(yaml.safe_dump(PIPELINE | {"supervision": {"mode": "aurora"}}))
    code = main(["faults", str(path), "--category", "C2", "--seeds", "1", "--magnitudes", "1",
                 "--cache-dir", str(tmp_path / "c"), "--quiet"])
    assert code == 0
    out = capsys.readouterr().out
    assert "fault[C2:seed0:mag1]" in out and "truth C2" in out and "accuracy on all trials: C2" in out
    assert "accuracy on valid trials: " in out and "(valid: C2 " in out
    assert "C2 trials whose drift stayed in span Φ (probe θ_prin ≤ θ_thr): 1/1" in out


def test_compare_cli_runs_every_mode_on_the_same_scenarios(cache_dir, tmp_path, capsys):
    """`aurora compare`: one row per scenario, one column per mode, the static design shared."""
    path = tmp_path / "p.yaml"
    import yaml

    path.write_text(yaml.safe_dump(PIPELINE))
    code = main(["compare", str(path), "--modes", "none,gain_scheduled", "--json", "--cache-dir", str(cache_dir)])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert result["modes"] == ["none", "gain_scheduled"] and not result["failed"]
    (row,) = result["scenarios"]
    assert row["name"] == "conductivity+20pct" and row["perturbation"] == {"conductivity": 1.2}
    static = api.run(PipelineSpec.model_validate(PIPELINE), cache_dir=cache_dir).result["evaluation"]["scenarios"][0]
    assert row["none"]["j_track"] == pytest.approx(static["j_track"])
    assert row["gain_scheduled"]["stable"] and math.isfinite(row["gain_scheduled"]["j_track"])
    assert result["mean"]["none"]["perturbed"] == pytest.approx(static["j_track"])
    assert result["mean"]["none"]["nominal"] is None
    with pytest.raises(KeyError, match="unknown supervision mode"):
        api.compare(PipelineSpec.model_validate(PIPELINE), modes=["fast"], cache_dir=cache_dir)


def test_a_mode_with_an_unstable_scenario_has_no_mean_but_says_how_far_it_got():
    rows = [{"name": "a", "perturbation": {}, "m": {"j_track": 2.0, "stable": True}},
            {"name": "b", "perturbation": {"mass": 1.2}, "m": {"j_track": "inf", "stable": False}},
            {"name": "c", "perturbation": {"mass": 0.8}, "m": {"j_track": 4.0, "stable": True}},
            {"name": "d", "perturbation": {}}]  # a mode that did not run the scenario
    means = api.mode_means(rows, "m")
    assert means == {"all": None, "nominal": 2.0, "perturbed": None, "unstable": 1, "stable_mean": 3.0}
    assert api.mode_means(rows[:1] + rows[2:], "m")["all"] == 3.0


def test_regulation_scenario_is_scored_against_the_open_loop(cache_dir):
    """y_ref ≡ 0 with a disturbance: the supervised run scores J relative to the open loop, as the
    static evaluation does (not NaN)."""
    spec = PIPELINE | {"evaluation": {"reference": {"kind": "step", "amplitude": 0.0}, "duration": 30.0,
                                      "disturbance": {"kind": "noise", "amplitude": 0.3, "period": 0.5,
                                                      "channel": "input"},
                                      "scenarios": [{"name": "nominal"}]}}
    static = api.run(PipelineSpec.model_validate(spec), cache_dir=cache_dir).result["evaluation"]["scenarios"][0]
    sup = api.run(PipelineSpec.model_validate(spec | {"supervision": {"mode": "rls"}}), cache_dir=cache_dir)
    (sc,) = sup.result["evaluation"]["scenarios"]
    assert static["j_track_kind"] == "relative_to_open_loop"
    assert isinstance(sc["j_track"], float) and math.isfinite(sc["j_track"])
    assert 0.0 < sc["j_track"] < 100.0 and sc["j_track"] == pytest.approx(static["j_track"], rel=0.5)


def test_a_horizon_too_short_to_calibrate_tau_is_reported_with_the_duration_that_suffices(cache_dir, tmp_path, capsys):
    """An AURORA run that ends before τ is calibrated could not diagnose anything (its J_track is
    the static design's by construction): the scenario says so, `aurora compare` passes it on, and
    the duration it names is the shortest that calibrates τ (one sample less does not)."""
    def run(duration: float) -> dict:
        spec = PipelineSpec.model_validate(PIPELINE | {"supervision": {"mode": "aurora"},
                                                       "evaluation": PIPELINE["evaluation"] | {"duration": duration}})
        out = api.run(spec, cache_dir=cache_dir)
        assert out.ok
        return out.result["evaluation"]["scenarios"][0]["supervision"]

    short = run(8.0)
    assert short["tau"] is None and short["windows"] < 20
    match = re.search(r"closed (\d+) monitoring window\(s\) and calibrating τ takes 20; an evaluation duration of "
                      r"at least ([0-9.]+) s", short["warning"])
    assert match and int(match.group(1)) == short["windows"]
    enough = float(match.group(2))
    Ts = short["window_seconds"] / short["window_steps"]
    calibrated = run(enough)
    assert calibrated["tau"] is not None and "warning" not in calibrated
    assert run(enough - 1.5 * Ts)["tau"] is None
    import yaml

    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(PIPELINE | {"evaluation": PIPELINE["evaluation"] | {"duration": 8.0}}))
    assert main(["compare", str(path), "--modes", "none,aurora", "--json", "--cache-dir", str(cache_dir)]) == 0
    warnings = json.loads(capsys.readouterr().out)["warnings"]
    assert [(w["mode"], w["scenario"]) for w in warnings] == [("aurora", "conductivity+20pct")]
    assert main(["compare", str(path), "--modes", "none,aurora", "--cache-dir", str(cache_dir)]) == 0
    assert "warning: AURORA [conductivity+20pct]: supervision could not act" in capsys.readouterr().out
    supervised = tmp_path / "short-aurora.yaml"
    supervised.write_text(yaml.safe_dump(PIPELINE | {"evaluation": PIPELINE["evaluation"] | {"duration": 8.0},
                                                     "supervision": {"mode": "aurora"}}))
    assert main(["run", str(supervised), "--out", str(tmp_path / "out"), "--cache-dir", str(cache_dir)]) == 0
    assert "    warning: supervision could not act" in capsys.readouterr().out


def test_monitoring_starts_after_the_settle_time_so_tau_is_calibrated_on_settled_windows(cache_dir):
    """The default monitor start (``settle_time_constants`` = 6 τ_cl after the step, capped at a
    quarter of the run) leaves the step transient out of the calibration windows; at 2 τ_cl the
    first windows still carry it and τ comes out higher."""
    import numpy as np

    def supervised(**sup):
        out = api.run(_spec("aurora", **sup), cache_dir=cache_dir)
        node = next(n for i, n in out.nodes.items() if i.startswith("evaluation"))
        e = np.array([np.nan if v is None else v for v in node.output.artifact.series["e_bar"]], dtype=float)
        return out.result["evaluation"]["scenarios"][0]["supervision"], e

    early, e_early = supervised(settle_time_constants=2.0)
    settled, e_settled = supervised()
    assert early["monitor_start"] < settled["monitor_start"] <= 0.25 * PIPELINE["evaluation"]["duration"]
    assert e_early[0] > 1.5 * np.nanmedian(e_early[20:])  # the transient's tail in the first window
    assert e_settled[0] < 1.2 * np.nanmedian(e_settled[20:])
    assert settled["tau"] < 0.8 * early["tau"]


def test_a_multi_rate_cascade_is_refused_by_online_supervision():
    """Theorem 1's dwell and the window residuals compare loops sample by sample; a controller
    whose loop matrices are over several samples is refused with a named reason."""
    import pytest
    from aurora_flow_plugins.controllers.lqr import LQR, LQRParams

    from aurora_flow.contracts import StageFailure
    from aurora_flow.supervision import scenario
    from aurora_flow.testing import tiny_dataset, tiny_rom, tiny_system

    system = tiny_system()
    data = tiny_dataset(system)
    rom = tiny_rom(system, data)
    controller = LQR().design(rom, data, system.metadata, LQRParams())
    controller.loop_period = 5
    with pytest.raises(StageFailure, match="multi-rate"):
        scenario.run({"supervision": {"mode": "aurora"}}, {"system": system, "control": controller, "rom": rom})


def test_a_mid_run_change_is_answered_by_gain_scheduling_in_the_window_it_was_measured(cache_dir):
    """A +20 % conductivity step at 20 s: GS switches to the design scheduled at the measured θ,
    and the event names the window the loop was in (the last one closed)."""
    spec = PipelineSpec.model_validate(PIPELINE | {
        "evaluation": PIPELINE["evaluation"] | {
            "scenarios": [{"name": "step", "perturbation": {"conductivity": 1.2, "at": 20.0}}]},
        "supervision": {"mode": "gain_scheduled"}})
    out = api.run(spec, cache_dir=cache_dir)
    assert out.ok, [n.error for n in out.nodes.values() if n.error]
    sup = out.nodes["evaluation[step]"].output.report["supervision"]
    events = [e for e in sup["events"] if e["response"] == "gain_schedule"]
    assert len(events) == 1, [e["response"] for e in sup["events"]]
    event, Ts = events[0], out.nodes["control"].output.artifact.sample_time
    assert event["step"] * Ts >= 20.0 - 1e-9 and event["evidence"]["theta_scale"] == pytest.approx(1.2)
    # windows of W steps from the monitor's start, one closing every hop (80 % overlap)
    start, W = round(sup["monitor_start"] / Ts), sup["window_steps"]
    assert event["window"] == (event["step"] - (start + W - 1)) // window_hop(W, 0.8)
    assert event["switch"] and event["switch"][0]["label"] == "conductivity=1.2"
