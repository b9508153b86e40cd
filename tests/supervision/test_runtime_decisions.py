"""The supervised runtime's decisions against the paper's rules, on a real C3 trial of the small
heat plate: the retune direction of a C3 response and Theorem 1's dwell withholding a switch."""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from test_runtime import PIPELINE, _spec  # noqa: E402

from aurora_flow import api  # noqa: E402
from aurora_flow.supervision import scenario as supervised  # noqa: E402
from aurora_flow.supervision.categories import CATEGORIES  # noqa: E402
from aurora_flow.supervision.runtime import LoopSettings, SupervisedLoop  # noqa: E402

RHO0 = PIPELINE["control"]["params"]["rho"]


@pytest.fixture(scope="module")
def c3_trial(tmp_path_factory):
    """An actuator-limit cut (C3 by saturation) answered with the certificate of today's Lyapunov
    matrices, whose dwell (≈ 220 steps) is longer than the time between two C3 responses."""
    out = api.run(_spec("aurora", dwell_certificate="lyapunov"), cache_dir=tmp_path_factory.mktemp("c3"))
    node = out.assembly.graph.nodes["evaluation[conductivity+20pct]"]["node"]
    inputs = {k: out.nodes[k].output.artifact for k in ("system", "data", "rom", "control")}
    cfg = dict(node.config) | {"fault": {"category": "C3", "seed": 0, "magnitude": 1, "post_windows": 60},
                               "scenario": {"name": "c3", "perturbation": {}, "reference": None, "seed": 0}}
    res = supervised.run(cfg, inputs)
    return res.report["supervision"] | {"deployment_times": res.artifact.deployments, "Ts": inputs["control"].sample_time,
                                        "window_step": res.artifact.series["step"],
                                        "window_diagnosis": res.artifact.series["diagnosis"]}


def test_saturation_retunes_toward_cheaper_control_effort(c3_trial):
    """C3 with s̄_w > 0.3: ρ ← 0.7ρ (the input weight R = ρ·R₀ lowered, so the loop may use the
    authority left), once per response, until c3_max_attempts."""
    retunes = [e for e in c3_trial["events"] if e["response"].startswith("retune")]
    assert [e["evidence"]["cause"] for e in retunes] == ["saturation"] * len(retunes)
    assert {e["response"] for e in retunes} == {"retune_rho_down"}
    labels = [e["nodes"]["executed"][0].split("[")[0] for e in retunes]
    expected = [f"control@rho={RHO0 * 0.7 ** (i + 1):.6g}" for i in range(len(retunes))]
    assert labels == expected and len(retunes) == LoopSettings().c3_max_attempts


def test_a_margin_deficit_retunes_toward_more_robust_control():
    """C3 from a margin deficit: ρ ← 1.3ρ (higher input weight, a gentler loop); saturation
    ρ ← 0.7ρ, and so does insufficient gain (``c3_gain_cause``: more gain). The direction is
    read from the diagnosis' cause."""
    factors = []
    loop = SimpleNamespace(s=LoopSettings(), design="design",
                           rd=SimpleNamespace(retune=lambda design, factor: factors.append(factor)))
    for cause in ("margins", "saturation", "gain"):
        SupervisedLoop._respond(loop, "retune", {"cause": cause})
    assert factors == [1.3, 0.7, 0.7]
    events = CATEGORIES["C3"].response.events
    assert events["margins"] == "retune_rho_up" and events["saturation"] == events["gain"] == "retune_rho_down"


def test_a_redesign_inside_the_dwell_time_is_withheld_until_it_elapses(c3_trial):
    """Theorem 1: a switch j is deployed only τ_d,j steps after switch j − 1. A redesign ready
    earlier is withheld (the old controller keeps running) and deployed at exactly
    t_last + steps, not before."""
    switches = c3_trial["switches"]
    deployed = [s for s in switches if s["kind"] == "deployed"]
    withheld = [s for s in switches if s["kind"] == "withheld"]
    assert len(deployed) >= 2 and withheld, "the trial must contain a switch the dwell time delays"
    last = 0
    for s in switches:
        if s["kind"] == "withheld":
            assert s["earliest_step"] == last + s["dwell"]["steps"] > s["step"]
        if s["kind"] == "deployed":
            assert s["step"] >= last + s["dwell"]["steps"]
            last = s["step"]
    # the loop itself switched exactly when the supervisor deployed, not when a redesign was ready
    assert c3_trial["deployed"] == [s["label"] for s in deployed]
    assert c3_trial["deployment_times"] == pytest.approx([s["step"] * c3_trial["Ts"] for s in deployed])
    # the withheld redesign deploys exactly when its dwell has elapsed
    w = withheld[0]
    assert any(s["kind"] == "deployed" and s["label"] == w["label"] and s["step"] == w["earliest_step"]
               for s in switches)


def test_a_deployment_restarts_the_persistence_counts(c3_trial):
    """The classifier restarts when a new design deploys: windows of the old loop do not count
    toward a diagnosis of the new one, so the first decisive diagnosis after a deployment needs
    c3_windows windows closed at or after it."""
    from aurora_flow.supervision.classifier import is_decisive

    windows = list(zip(c3_trial["window_step"], c3_trial["window_diagnosis"]))
    need = LoopSettings().thresholds.c3_windows
    deployed = [s["step"] for s in c3_trial["switches"] if s["kind"] == "deployed"]
    assert deployed
    for step in deployed:
        after = [cat for k, cat in windows if k >= step]
        first = next((i for i, cat in enumerate(after) if is_decisive(cat)), None)
        assert first is None or first + 1 >= need, (step, after[: need + 1])
