"""The run verdict (:mod:`aurora_flow.verdict`) and the CLI's exit 3 for failed checks.

What is checked, exactly:

- a run whose ROM and control checks fail, with the pipeline not accepting them, exits 3 and its
  summary names each failed check with value, threshold and meaning; the same run with
  ``enforce: false`` set on purpose exits 0 and lists them as accepted;
- an own model (matrix_file) whose design destabilizes its full-order loop while saturation keeps
  the simulation bounded exits 3, naming the unstable loop;
- the verdict on hand-made records: all criteria met; "bounded only by saturation" when the
  full-order check fails while the simulation stayed bounded; an unstable scenario; a violated
  input constraint; an inaccurate ROM; a loop whose mean J_track is at or above the performance
  limit (Criterion 2), which is the pipeline's.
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


def _record(*, full_passed=True, stable=True, violation=False, l2_passed=True, saturated=0.3, j=5.0):
    return {"rom": {"validation": [_check("l2_error", l2_passed, 0.01 if l2_passed else 0.4, 0.05)]},
            "control": {"verification": [_check("full_order_spectral_radius", full_passed,
                                                0.99 if full_passed else 1.142)]},
            "evaluation": {"scenarios": [{"name": "nominal", "stable": stable, "saturation_fraction": saturated,
                                          "input_constraint_violation": violation}],
                           "j_track_mean": j if stable else "inf"}}


@pytest.mark.parametrize("record, passed, reason", [
    (_record(), True, None),
    (_record(full_passed=False), False, "bounded only by saturation: the full-order closed loop has ρ = 1.142"),
    (_record(full_passed=False, saturated=0.0), False,
     "bounded only over the simulated horizon: the full-order closed loop has ρ = 1.142 ≥ 1 and no input saturated"),
    (_record(stable=False), False, "unstable: nominal"),
    (_record(violation=True), False, "input constraints violated: nominal"),
    (_record(l2_passed=False), False, "ROM inaccurate: l2_error = 0.4"),
    (_record(j=99.9), True, None),
    (_record(j=100.0), False, "does not perform: mean J_track = 100 % ≥ 100 %"),
    (_record(j=746822.2), False, "does not perform: mean J_track = 7.468e+05 % ≥ 100 %"),
    (_record(j="nan"), False, "does not perform: mean J_track = nan"),
])
def test_verdict_criteria(record, passed, reason):
    judged = verdict(record, SPEC)
    assert judged["passed"] is passed
    if reason is None:
        assert judged["reasons"] == [] and judged["failed_checks"] == []
    else:
        assert any(r.startswith(reason) for r in judged["reasons"]), judged["reasons"]


def test_the_performance_limit_is_the_pipelines():
    """Criterion 2's limit is configuration: a tighter ``evaluation.performance_limit`` fails a
    loop the default (100 %) passes, and the CLI exits 3 on a loop that does not perform."""
    strict = SPEC.model_copy(update={"evaluation": SPEC.evaluation.model_copy(update={"performance_limit": 4.0})})
    assert verdict(_record(j=5.0), SPEC)["passed"]
    judged = verdict(_record(j=5.0), strict)
    assert not judged["passed"] and not judged["criteria"]["performs"]
    assert judged["reasons"] == [("does not perform: mean J_track = 5 % ≥ 4 % (no better than a zero output, "
                                  "or than no control)")]
    assert cli.failing(judged, _record(j=5.0)["evaluation"]["scenarios"])
    assert not cli.failing(verdict(_record(j=5.0), SPEC), _record(j=5.0)["evaluation"]["scenarios"])


def test_an_own_model_whose_design_destabilizes_it_exits_3_naming_the_unstable_loop(tmp_path, capsys):
    """The case that used to say `status: ok`: a 30-state model of one's own (15 modes at 1 %
    damping, a rotated basis), balanced truncation to r = 4 and an aggressive LQR. The loop
    on the full model is unstable, the simulation stays bounded because the inputs saturate."""
    import numpy as np
    import scipy.io as sio

    rng = np.random.default_rng(1)
    n = 30
    A = np.zeros((n, n))
    for i, w in enumerate(np.sort(rng.uniform(0.5, 30.0, n // 2))):
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[0.0, w], [-w, -0.02 * w]]
    T = np.linalg.qr(rng.standard_normal((n, n)))[0]
    sio.savemat(tmp_path / "own.mat", {"A": T @ A @ T.T, "B": rng.standard_normal((n, 2)),
                                       "C": rng.standard_normal((2, n))})
    pipe = tmp_path / "own.yaml"
    pipe.write_text(f"""name: own
system: {{plugin: matrix_file, params: {{path: {tmp_path / 'own.mat'}, input_limits: 5.0}}}}
rom: {{plugin: balanced_truncation, params: {{order: 4}}}}
control: {{plugin: lqr, params: {{rho: 0.001}}}}
evaluation: {{duration: 10.0, plot: false, scenarios: [{{name: nominal}}]}}
""")
    code = cli.main(["run", str(pipe), "--out", str(tmp_path / "out"), "--cache-dir", str(tmp_path / "c")])
    out = capsys.readouterr().out
    assert code == cli.EXIT_CHECKS
    assert "control: full_order_spectral_radius = " in out and "destabilizes the full-order plant" in out
    assert "verdict: FAILED — bounded only by saturation: the full-order closed loop has ρ = " in out
    record = json.loads((tmp_path / "out" / "run.json").read_text())
    assert record["evaluation"]["scenarios"][0]["stable"] and not record["verdict"]["criteria"]["stable"]
