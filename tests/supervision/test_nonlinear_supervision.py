"""Online supervision on a nonlinear plant and ROM: a small Burgers flow (N = 100) with a
POD-DEIM ROM and NMPC. The monitor predicts with the ROM's own step, the C2 drift (a viscosity
ramp) is routed, the responses that project a linear model escalate with their reason, gain
scheduling re-identifies the ROM on the plant at each scheduled θ, and the mode that needs a ROM
linear in its operators (RLS-A) and the C1 forcing say why they cannot run."""

from __future__ import annotations

import math

import pytest

from aurora_flow import api

pytest.importorskip("casadi")

PIPELINE = """\
name: burgers-supervised-small
system: {plugin: burgers, params: {n: 100, viscosity: 0.05}}
data: {excitation: {plugin: multisine}, amplitude: 0.5, validation_experiments: 3, duration: 20.0}
rom: {plugin: pod_deim, params: {order: 8, deim_order: 8}}
control: {plugin: nonlinear_mpc, params: {horizon: 10, mode: rti, rho: 0.1}}
evaluation:
  duration: 20.0
  reference: {kind: step, amplitude: 0.5, start: 0.5}
  noise_std: 0.002
  plot: false
  scenarios: [{name: nominal}]
supervision: {mode: MODE, settle_time_constants: 2.0}
"""


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory):
    root = tmp_path_factory.mktemp("nonlinear-supervision")

    def write(mode: str) -> str:
        path = root / f"{mode}.yaml"
        path.write_text(PIPELINE.replace("MODE", mode))
        return str(path)

    return write, root / "cache"


def test_the_supervised_loop_monitors_a_nonlinear_rom(pipeline):
    write, cache = pipeline
    out = api.run(write("aurora"), cache_dir=cache)
    assert out.result["status"] == "ok"
    scenario = out.result["evaluation"]["scenarios"][0]
    sup = scenario["supervision"]
    assert sup["mode"] == "aurora" and sup["windows"] > 20 and sup["tau"] is not None
    rho = sup["metrics"]["rho_bar"]
    assert 0.0 < rho["max"] < 0.15 and math.isfinite(rho["mean"])  # the ROM predicts the healthy loop


def test_a_viscosity_drift_is_routed_to_c2_and_its_linear_response_escalates(pipeline):
    write, cache = pipeline
    result = api.faults(write("aurora"), categories=["C2"], seeds=1, magnitudes=1, cache_dir=cache)
    (trial,) = result["trials"]
    assert trial["truth"] == "C2" and trial["predicted"] == "C2" and trial["degraded"]
    assert trial["ramp"]["parameter"] == "viscosity" and trial["ramp"]["in_span"]
    assert trial["recovered"] is False  # no response: POD-DEIM is not linear in its operators, RLS cannot update it


def test_what_cannot_run_on_a_nonlinear_model_says_why(pipeline):
    write, cache = pipeline
    result = api.faults(write("aurora"), categories=["C1"], seeds=1, magnitudes=1, cache_dir=cache)
    assert not result["trials"] and "needs a linear full-order model" in result["failed"][0]["error"]
    out = api.run(write("rls"), cache_dir=cache)
    errors = [n.error for n in out.nodes.values() if n.error]
    assert errors and "supervision.mode: rls" in errors[0] and "use mode aurora, gain_scheduled or none" in errors[0]


def test_gain_scheduling_re_identifies_the_rom_on_the_plant_at_each_theta(pipeline):
    """No operator to re-project: each scheduled design is the pipeline's data, rom and control
    on the plant at θ. At θ₀ that is the pipeline's own design (same J_track as static); at
    1.5 θ₀ the design fitted there tracks the changed plant better than the nominal one."""
    _, cache = pipeline
    text = PIPELINE.replace("scenarios: [{name: nominal}]",
                            "scenarios: [{name: nominal}, {name: viscous, perturbation: {viscosity: 1.5}}]")
    text = text.replace("supervision: {mode: MODE,", "supervision: {mode: MODE, gs_scales: [1.0, 1.5],")
    j = {}
    for mode in ("none", "gain_scheduled"):
        out = api.run(text.replace("MODE", mode), cache_dir=cache)
        assert out.result["status"] == "ok"
        j[mode] = {s["name"]: s for s in out.result["evaluation"]["scenarios"]}
    viscous = j["gain_scheduled"]["viscous"]["supervision"]
    assert viscous["deployed"] == ["viscosity=1.5"]
    (precompute,) = [e for e in viscous["events"] if e["response"] == "gain_schedule_precompute"]
    built = set(precompute["nodes"]["executed"]) | set(precompute["nodes"]["cached"])
    assert {"system@viscosity=1.5", "data@viscosity=1.5", "rom@viscosity=1.5"} <= built
    assert "system@viscosity=1" not in built  # θ₀: the pipeline's own nodes
    assert j["gain_scheduled"]["nominal"]["j_track"] == pytest.approx(j["none"]["nominal"]["j_track"], rel=1e-9)
    assert j["gain_scheduled"]["viscous"]["j_track"] < 0.8 * j["none"]["viscous"]["j_track"]  # measured 0.245 vs 0.394
