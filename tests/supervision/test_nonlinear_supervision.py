"""Online supervision on a nonlinear plant and ROM: a small Burgers flow (N = 100) with a
POD-DEIM ROM and NMPC. The monitor predicts with the ROM's own step, the C2 drift (a viscosity
ramp) is routed, the responses that project a linear model escalate with their reason, and the
modes that need [A_d B_d] and the C1 forcing say why they cannot run."""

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
    assert trial["recovered"] is False  # no response: the RLS update projects a linear model


def test_what_cannot_run_on_a_nonlinear_model_says_why(pipeline):
    write, cache = pipeline
    result = api.faults(write("aurora"), categories=["C1"], seeds=1, magnitudes=1, cache_dir=cache)
    assert not result["trials"] and "needs a linear full-order model" in result["failed"][0]["error"]
    out = api.run(write("rls"), cache_dir=cache)
    errors = [n.error for n in out.nodes.values() if n.error]
    assert errors and "supervision.mode: rls" in errors[0] and "use mode aurora or none" in errors[0]
