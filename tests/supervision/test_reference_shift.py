"""C3's second injection end to end: a user's model given without actuator limits (the shipped
five-mass chain, `pipelines/own_model.yaml` without `input_limits`), where the limit cut cannot
run. The reference is shifted in frequency, the plant untouched; the trials meet C3's premise
(degraded, ROM accurate). Definition 1 as written escalates them (no saturation, no margin
deficit); with ``c3_gain_cause`` they are C3 and answered by ρ ← 0.7ρ."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from aurora_flow import api
from aurora_flow.spec import PipelineSpec

ROOT = Path(__file__).resolve().parents[2] / "pipelines"


def _spec(gain_cause: bool) -> PipelineSpec:
    d = yaml.safe_load((ROOT / "own_model.yaml").read_text())
    d["system"]["params"].pop("input_limits")
    d["system"]["params"]["path"] = str(ROOT / "own_model" / "model.npz")
    d["rom"]["params"]["order"] = 8  # at order 6 the healthy ROM residual is 0.085, inside [ρ_lo, ρ_hi]
    d["supervision"] = {"mode": "aurora", "thresholds": {"c3_gain_cause": gain_cause}}
    return PipelineSpec.model_validate(d)


@pytest.fixture(scope="module")
def trials(tmp_path_factory):
    cache = tmp_path_factory.mktemp("shift")
    return {gain: api.faults(_spec(gain), categories=["C3"], seeds=2, magnitudes=2, cache_dir=cache)
            for gain in (False, True)}


def test_a_system_without_limits_gets_the_reference_shift_and_meets_c3s_premise(trials):
    for result in trials.values():
        assert result["failed"] == [] and len(result["trials"]) == 4
        for t in result["trials"]:
            assert t["c3_injection"] == "reference_shift" and t["valid"], t["invalid_reason"]
            shift = t["reference_shift"]
            assert shift["degrades"] and t["peak_e_bar_over_tau"] > 1.0
            assert shift["target"] == pytest.approx((1 + 0.5 * t["magnitude"]) * 0.10)  # e_hi above τ̂ here


def test_definition_1_as_written_escalates_and_the_gain_cause_routes_to_c3(trials):
    assert {t["predicted"] for t in trials[False]["trials"]} == {"escalate"}
    assert trials[False]["valid"]["accuracy"]["C3"] == 0.0
    assert {t["predicted"] for t in trials[True]["trials"]} == {"C3"}
    assert trials[True]["valid"]["accuracy"]["C3"] == 1.0


def test_the_gain_cause_retunes_toward_more_gain(tmp_path):
    from aurora_flow.supervision import scenario as supervised

    out = api.run(_spec(True), cache_dir=tmp_path)
    node = out.assembly.graph.nodes["evaluation[nominal]"]["node"]
    inputs = {k: out.nodes[k].output.artifact for k in ("system", "data", "rom", "control")}
    cfg = dict(node.config) | {"fault": {"category": "C3", "seed": 0, "magnitude": 1, "post_windows": 60},
                               "scenario": {"name": "c3", "perturbation": {}, "reference": None, "seed": 0}}
    report = supervised.run(cfg, inputs).report
    assert report["fault"]["limit_factor"] == report["fault"]["reference_factor"] == 1.0  # the plant's limits untouched
    retunes = [e for e in report["supervision"]["events"] if e["response"].startswith("retune")]
    assert retunes and {e["evidence"]["cause"] for e in retunes} == {"gain"}
    assert {e["response"] for e in retunes} == {"retune_rho_down"}


def test_the_faults_command_names_the_shift(tmp_path, capsys):
    from aurora_flow.cli import main

    pipe = tmp_path / "chain.yaml"
    pipe.write_text(yaml.safe_dump(_spec(True).model_dump(mode="json", exclude_none=True)))
    assert main(["faults", str(pipe), "--category", "C3", "--seeds", "1", "--magnitudes", "1",
                 "--cache-dir", str(tmp_path / "c")]) == 0
    out = capsys.readouterr().out
    assert "predicted C3" in out and re.search(r"reference shifted at [0-9.]+ rad/s", out)
