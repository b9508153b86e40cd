"""Online adaptation efficiency (Criterion 3 after a mid-run change): the response budget that
defines J after k supervisory cycles, η(k) and k90 from their definitions, and
``aurora compare --efficiency`` end to end on the suite's heat plate."""

from __future__ import annotations

import copy
import json
import math

import pytest
from test_runtime import PIPELINE  # the suite's supervised heat plate

from aurora_flow import api, cli
from aurora_flow.online_efficiency import (
    budgets,
    capture,
    changed_parameter,
    j_series,
    summary,
)
from aurora_flow.spec import SpecError

#: conductivity ×3 at 45 s crosses τ; the monitor has set τ by then (80 s horizon)
STEP = {"name": "k3", "perturbation": {"conductivity": 3.0, "at": 45.0}}


def _pipeline(scenarios, supervision):
    d = copy.deepcopy(PIPELINE)
    d["evaluation"] = d["evaluation"] | {"duration": 80.0, "scenarios": scenarios}
    return d | {"supervision": supervision}


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("efficiency-cache")


def _scenario(supervision, cache_dir):
    out = api.run(_pipeline([STEP], supervision), cache_dir=cache_dir)
    assert out.ok, [n.error for n in out.nodes.values() if n.error]
    (sc,) = out.result["evaluation"]["scenarios"]
    return sc


def test_capture_ratio_and_k90_from_their_definition():
    # J0 = 10, J* = 2: η = (10 − J)/8; k90 is the first k with η > 0.9 (strictly)
    etas, k90 = capture([10.0, 6.0, 2.8, 2.4, 3.0], 2.0)
    assert etas == pytest.approx([0.0, 0.5, 0.9, 0.95, 0.875])
    assert k90 == 3  # η(2) = 0.9 exactly is not above 0.9; η(4) falls back: the run's J, not the best so far
    assert capture([10.0, 9.0], 10.0) == (None, None)  # J* = J0: nothing to capture
    assert capture([10.0, 9.0], 12.0) == (None, None)
    assert capture([math.inf, 1.0], 0.5) == (None, None)  # an unstable static design has no finite J0
    etas, k90 = capture([10.0, math.inf], 2.0)
    assert etas[1] == -math.inf and k90 is None


def test_budgets_and_the_series_reuse_the_unbudgeted_run_beyond_its_responses():
    assert budgets(0, 10) == [] and budgets(1, 10) == []
    assert budgets(3, 10) == [1, 2]
    assert budgets(15, 4) == [1, 2, 3, 4]
    assert j_series(9.0, 4.0, 3, {1: 6.0, 2: 5.0}, 5) == [9.0, 6.0, 5.0, 4.0, 4.0, 4.0]
    assert j_series(9.0, 4.0, 0, {}, 2) == [9.0, 4.0, 4.0]


def test_summary_counts_defined_and_reached():
    rows = [{"eta": [0.0, 0.95], "eta_final": 0.95, "k90": 1}, {"eta": [0.0, 0.5], "eta_final": 0.5, "k90": None},
            {"eta": [0.0, 0.92], "eta_final": 0.92, "k90": 1}, {"eta": None, "eta_final": None, "k90": None}]
    s = summary(rows)
    assert s == {"scenarios": 4, "eta_defined": 3, "eta_final_mean": pytest.approx(0.79), "k90": [1, None, 1],
                 "reached_90": 2}
    assert summary([{"eta": [0.0, -math.inf], "eta_final": -math.inf, "k90": None}])["eta_final_mean"] is None


def test_changed_parameter_needs_one_mid_run_change():
    assert changed_parameter("s", {"mass": 1.2, "at": 3.0, "ramp": 1.0}) == ("mass", 1.2)
    with pytest.raises(ValueError, match="mid-run change"):
        changed_parameter("s", {"mass": 1.2})
    with pytest.raises(ValueError) as two:
        changed_parameter("s", {"mass": 1.2, "damping": 0.8, "at": 3.0})
    assert str(two.value) == ("scenario 's' changes 2 parameters (mass, damping); J* on the changed plant is "
                              "designed for one changed parameter")
    with pytest.raises(ValueError, match=r"changes 0 parameters \(none\)"):
        changed_parameter("s", {"at": 3.0})


def test_a_zero_budget_is_the_static_design_and_a_budget_of_one_answers_once(cache_dir):
    static = _scenario({"mode": "none"}, cache_dir)
    zero = _scenario({"mode": "aurora", "max_responses": 0}, cache_dir)
    free = _scenario({"mode": "aurora"}, cache_dir)
    one = _scenario({"mode": "aurora", "max_responses": 1}, cache_dir)
    assert zero["j_track"] == static["j_track"]  # the same loop, sample for sample
    assert zero["supervision"]["responses"] == 0
    assert {e["response"] for e in zero["supervision"]["events"] if e["diagnosis"] == "C2"} == {"budget"}
    assert free["supervision"]["responses"] >= 2  # so that a budget of one acts
    assert one["supervision"]["responses"] == 1
    answered = [e for e in one["supervision"]["events"] if e["response"] not in ("busy", "escalate", "budget")]
    assert len(answered) == 1 and one["supervision"]["events"][-1]["response"] == "budget"


def test_efficiency_end_to_end(cache_dir, tmp_path, capsys):
    pipeline = _pipeline([STEP, {"name": "nominal"}], {"mode": "aurora"})
    result = api.adaptation_efficiency(pipeline, cycles=4, cache_dir=cache_dir, out=tmp_path)
    assert result["failed"] == []
    (row,) = result["scenarios"]  # the nominal scenario has no change to adapt to
    static = _scenario({"mode": "none"}, cache_dir)["change"]["j_track_after"]
    free = _scenario({"mode": "aurora"}, cache_dir)
    one = _scenario({"mode": "aurora", "max_responses": 1}, cache_dir)["change"]["j_track_after"]
    R = free["supervision"]["responses"]
    assert row["responses"] == R and row["budget_runs"] == list(range(1, R))
    assert row["j"][0] == static and row["j"][1] == one
    assert row["j"][R:] == [free["change"]["j_track_after"]] * (5 - R)
    j_star = row["j_star"]
    assert row["j0"] > j_star > 0.0  # the full-order designs, switched at the change, track better
    assert row["eta"] == pytest.approx([(row["j0"] - j) / (row["j0"] - j_star) for j in row["j"]])
    assert row["j_star_settled"] < j_star  # without the change's transient
    Ts = free["supervision"]["window_seconds"] / free["supervision"]["window_steps"]
    assert 0.0 <= row["j_star_switched_at"] - free["change"]["at"] <= 10 * Ts  # switched as the change arrived
    written = json.loads((tmp_path / api.EFFICIENCY_JSON).read_text())
    assert written["scenarios"][0]["eta"] == pytest.approx(row["eta"])
    assert (tmp_path / api.EFFICIENCY_PNG).stat().st_size > 1000

    path = tmp_path / "p.json"
    path.write_text(json.dumps(pipeline))
    assert cli.main(["compare", str(path), "--efficiency", "--cycles", "4", "--cache-dir", str(cache_dir),
                     "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "η(4)" in text and "k3" in text and "η defined on 1 of 1" in text


def test_efficiency_refuses_a_pipeline_without_a_mid_run_change_and_modes_it_does_not_run(cache_dir, tmp_path,
                                                                                          capsys):
    with pytest.raises(SpecError, match="mid-run change"):
        api.adaptation_efficiency(_pipeline([{"name": "nominal"}], {"mode": "aurora"}), cache_dir=cache_dir)
    path = tmp_path / "p.json"
    path.write_text(json.dumps(_pipeline([STEP], {"mode": "aurora"})))
    assert cli.main(["compare", str(path), "--efficiency", "--modes", "none,rls"]) == 2
    assert "--modes does not apply to --efficiency" in capsys.readouterr().err


def test_efficiency_on_the_robustness_curve_scenarios(cache_dir, tmp_path, capsys):
    """``--sweep --efficiency``: the scenarios are the robustness curve's, the change arriving one
    window after the probe set τ."""
    path = tmp_path / "p.json"
    path.write_text(json.dumps(_pipeline([{"name": "nominal"}], {"mode": "aurora"})))
    code = cli.main(["compare", str(path), "--sweep", "--sizes", "3", "--efficiency", "--cycles", "2",
                     "--cache-dir", str(cache_dir), "--out", str(tmp_path / "out"), "--quiet"])
    assert code == 0, capsys.readouterr().out
    result = json.loads((tmp_path / "out" / api.EFFICIENCY_JSON).read_text())
    assert [(r["parameter"], r["scale"]) for r in result["scenarios"]] == [("conductivity", pytest.approx(1 / 3)),
                                                                           ("conductivity", 3.0)]
    assert len({r["perturbation"]["at"] for r in result["scenarios"]}) == 1
    assert all(len(r["j"]) == 3 for r in result["scenarios"])


def test_the_robustness_curve_sweeps_the_parameters_asked_for_and_names_the_declared_ones(cache_dir, tmp_path,
                                                                                          capsys):
    path = tmp_path / "p.json"
    path.write_text(json.dumps(_pipeline([{"name": "nominal"}], {"mode": "aurora"})))
    with pytest.raises(ValueError, match=r"cannot sweep \['mass'\] \(declared: conductivity\)"):
        api.robustness_curve(path, sizes=[3.0], parameters=["mass"], modes=["none"], cache_dir=cache_dir)
    code = cli.main(["compare", str(path), "--sweep", "--sizes", "3", "--parameters", "conductivity",
                     "--modes", "none", "--cache-dir", str(cache_dir), "--json", "--quiet"])
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert code == 0 and [(r["parameter"], r["scale"]) for r in rows] == [("conductivity", pytest.approx(1 / 3)),
                                                                          ("conductivity", 3.0)]
    assert cli.main(["compare", str(path), "--sweep", "--parameters", " , ", "--quiet"]) == 2
    assert cli.main(["compare", str(path), "--parameters", "conductivity", "--quiet"]) == 2
    assert "--parameters belongs to --sweep" in capsys.readouterr().err
