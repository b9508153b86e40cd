"""The run verdict (:mod:`aurora_flow.verdict`) and the CLI's exit 3 for failed checks.

What is checked, exactly:

- a run whose ROM and control checks fail, with the pipeline not accepting them, exits 3 and its
  summary names each failed check with value, threshold and meaning; the same run with
  ``enforce: false`` set on purpose exits 0 and lists them as accepted;
- the verdict on hand-made records: all criteria met; "bounded only by saturation" when the
  full-order check fails while the simulation stayed bounded; an unstable scenario; a violated
  input constraint; an inaccurate ROM.
"""

from __future__ import annotations

import json

import pytest

from aurora_flow import cli
from aurora_flow.spec import PipelineSpec
from aurora_flow.testing import small_pipeline_yaml
from aurora_flow.verdict import verdict


def test_failed_checks_exit_3_with_their_meaning_unless_accepted(tmp_path, capsys):
    accepted = small_pipeline_yaml("verdict", n=8)
    enforced = accepted.replace("  validation: {enforce: false}\n", "").replace("  verification: {enforce: false}\n", "")
    pipe = tmp_path / "p.yaml"
    pipe.write_text(enforced)
    assert cli.main(["run", str(pipe), "--out", str(tmp_path / "o1"), "--cache-dir", str(tmp_path / "c")]) == 3
    out = capsys.readouterr().out
    assert "failed checks:" in out and "rom: l2_error = " in out and "does not reproduce unseen data" in out
    assert "verdict: FAILED — ROM inaccurate: l2_error" in out
    record = json.loads((tmp_path / "o1" / "run.json").read_text())
    assert {c["name"] for c in record["verdict"]["failed_checks"]} >= {"l2_error", "hinf_relative"}

    pipe.write_text(accepted)
    assert cli.main(["run", str(pipe), "--out", str(tmp_path / "o2"), "--cache-dir", str(tmp_path / "c")]) == 0
    out = capsys.readouterr().out
    assert "failed checks accepted (enforce: false in the pipeline):" in out
    assert json.loads((tmp_path / "o2" / "run.json").read_text())["verdict"]["failed_checks"] == []


SPEC = PipelineSpec.model_validate({"system": {"plugin": "heat2d"}, "rom": {"plugin": "pod_galerkin"},
                                    "control": {"plugin": "lqr"}})


def _check(name, passed, value=0.1, threshold=1.0, comparison="<"):
    return {"name": name, "passed": passed, "value": value, "threshold": threshold, "comparison": comparison,
            "detail": ""}


def _record(*, full_passed=True, stable=True, violation=False, l2_passed=True, saturated=0.3):
    return {"rom": {"validation": [_check("l2_error", l2_passed, 0.01 if l2_passed else 0.4, 0.05)]},
            "control": {"verification": [_check("full_order_spectral_radius", full_passed,
                                                0.99 if full_passed else 1.142)]},
            "evaluation": {"scenarios": [{"name": "nominal", "stable": stable, "saturation_fraction": saturated,
                                          "input_constraint_violation": violation}]}}


@pytest.mark.parametrize("record, passed, reason", [
    (_record(), True, None),
    (_record(full_passed=False), False, "bounded only by saturation: the full-order closed loop has ρ = 1.142"),
    (_record(full_passed=False, saturated=0.0), False,
     "bounded only over the simulated horizon: the full-order closed loop has ρ = 1.142 ≥ 1 and no input saturated"),
    (_record(stable=False), False, "unstable: nominal"),
    (_record(violation=True), False, "input constraints violated: nominal"),
    (_record(l2_passed=False), False, "ROM inaccurate: l2_error = 0.4"),
])
def test_verdict_criteria(record, passed, reason):
    judged = verdict(record, SPEC)
    assert judged["passed"] is passed
    if reason is None:
        assert judged["reasons"] == [] and judged["failed_checks"] == []
    else:
        assert any(r.startswith(reason) for r in judged["reasons"]), judged["reasons"]
