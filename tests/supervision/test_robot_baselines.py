"""RLS-A on the robots' nonlinear ROMs, run on the shipped pipelines' perturbed scenarios:
the Panda's Lagrangian ROM estimates its mass and damping scales from the reduced inverse
dynamics, the quadrotor's EDMDc predictor its dictionary operators; each redesign deploys at
once (the classical baseline has no dwell)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from aurora_flow import api

PIPELINES = Path(__file__).resolve().parents[2] / "pipelines"


def _runs(robot: str, tmp_path: Path, modes: tuple[str, ...]) -> dict[str, dict[str, dict]]:
    """The shipped pipeline's perturbed scenarios under each supervision mode, one cache."""
    spec = yaml.safe_load((PIPELINES / f"{robot}.yaml").read_text())
    spec["evaluation"]["scenarios"] = [s for s in spec["evaluation"]["scenarios"] if s.get("perturbation")]
    spec["evaluation"]["plot"] = False
    out = {}
    for mode in modes:
        spec["supervision"] = dict(spec.get("supervision") or {}) | {"mode": mode}
        outcome = api.run(yaml.safe_dump(spec), cache_dir=tmp_path / "cache")
        assert outcome.ok, [n.error for n in outcome.nodes.values() if n.error]
        out[mode] = {s["name"]: s for s in outcome.result["evaluation"]["scenarios"]}
    return out


@pytest.mark.slow  # about 3 min: the Panda's 16 stabilized experiments, 4 static and 4 RLS-A scenarios at 5 kHz
def test_rls_a_on_the_panda_estimates_the_changed_mass_or_damping_and_tracks_better(tmp_path):
    pytest.importorskip("pinocchio", reason="pinocchio (PyPI 'pin') is not installed")
    runs = _runs("panda", tmp_path, ("none", "rls"))
    for name, scenario in runs["rls"].items():
        (changed, scale), = scenario["perturbation"].items()
        other = "damping" if changed == "mass" else "mass"
        redesigns = [e for e in scenario["supervision"]["events"] if e["response"] == "rls_redesign"]
        assert redesigns, name
        estimate = redesigns[0]["evidence"]
        assert estimate[changed] == pytest.approx(scale, rel=0.02), (name, estimate)  # measured within 0.8 %
        assert estimate[other] == pytest.approx(1.0, rel=0.02), (name, estimate)
        assert redesigns[0]["switch"][0]["kind"] == "deployed"
        assert scenario["stable"]
    static = sum(s["j_track"] for s in runs["none"].values())
    adaptive = sum(s["j_track"] for s in runs["rls"].values())
    assert adaptive < 0.8 * static, (adaptive, static)


@pytest.mark.slow  # about 2 min: 16 open-loop flights, the EDMDc fit, 4 RLS-A scenarios of 6 s with NMPC
def test_rls_a_on_the_quadrotor_updates_the_edmdc_operators_without_a_dwell(tmp_path):
    """Every perturbed flight gets RLS redesigns of the dictionary operators, each deployed at
    once; a redesign that destabilizes the loop is scored unstable, not a failed run."""
    pytest.importorskip("casadi")
    runs = _runs("quadrotor", tmp_path, ("rls",))
    for name, scenario in runs["rls"].items():
        redesigns = [e for e in scenario["supervision"]["events"] if e["response"] == "rls_redesign"]
        assert redesigns, name
        built = redesigns[0]["nodes"]["executed"] + redesigns[0]["nodes"]["cached"]
        assert any(n.startswith("rom@rls[") for n in built), built  # the EDMDc ROM at the estimate
        switch = redesigns[0]["switch"][0]
        assert switch["kind"] == "deployed" and switch["reason"] == "dwell not enforced (τ_d recorded)"
        assert switch["dwell"]["steps"] > 1000  # Theorem 1 would have withheld it for seconds
        assert scenario["stable"] != math.isinf(float(scenario["j_track"])), (name, scenario["j_track"])
