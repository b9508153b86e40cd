"""Ablation B (``supervision.routing: retrain``): without diagnostic routing every detected
degradation is answered by the whole design procedure on the plant as it is.

What is checked, on the suite's heat plate with its conductivity tripled mid-run: the targeted
supervisor answers with a category's own response and never retrains; the retraining one
answers each diagnosis it acts on with ``retrain``, whose graph work re-runs the system, data,
ROM and control nodes at the plant's current conductivity (3·κ₀); that design deploys, and
the Redesigner retrains on the pipeline's own data and ROM (cached) when no parameter moved,
giving the pipeline's controller, and refuses two moved parameters with a reason.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from test_runtime import PIPELINE  # the suite's supervised heat plate

from aurora_flow import api

#: conductivity ×3 at 45 s crosses τ; the monitor has set τ by then (80 s horizon)
STEP = {"name": "k3", "perturbation": {"conductivity": 3.0, "at": 45.0}}


def _events(routing: str, cache_dir) -> tuple[list[dict], dict]:
    d = copy.deepcopy(PIPELINE)
    d["evaluation"] = d["evaluation"] | {"duration": 80.0, "scenarios": [STEP]}
    out = api.run(d | {"supervision": {"mode": "aurora", "routing": routing}}, cache_dir=cache_dir)
    assert out.ok, [n.error for n in out.nodes.values() if n.error]
    (sc,) = out.result["evaluation"]["scenarios"]
    return sc["supervision"]["events"], sc


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("retrain-cache")


def test_targeted_routing_never_retrains(cache_dir):
    events, _ = _events("targeted", cache_dir)
    assert events and not [e for e in events if e["response"] == "retrain"]


def test_without_routing_a_degradation_reruns_the_whole_design_on_the_plant_as_it_is(cache_dir):
    events, sc = _events("retrain", cache_dir)
    acted = [e for e in events if e["diagnosis"] in ("C1", "C2", "C3", "escalate") and e["response"] != "busy"]
    assert acted and all(e["response"] == "retrain" for e in acted), [(e["diagnosis"], e["response"]) for e in events]
    first = acted[0]
    executed = set(first["nodes"]["executed"])
    assert {"system@retrain@conductivity=3", "data@retrain@conductivity=3", "rom@retrain@conductivity=3"} <= executed
    assert any(n.startswith("control@retrain@conductivity=3[") for n in executed)
    assert any(s.get("kind") == "deployed" for e in acted for s in e["switch"]), [e["switch"] for e in acted]
    assert any(label.startswith("retrain@conductivity=3") for label in sc["supervision"]["deployed"])


def test_retraining_with_no_parameter_moved_is_the_pipelines_design_and_two_moved_ones_are_refused(cache_dir):
    from aurora_flow.supervision.responses import Redesigner, node_definition

    out = api.run(copy.deepcopy(PIPELINE), cache_dir=cache_dir)
    graph = out.assembly.graph
    upstream = {n: node_definition(graph.nodes[n]["node"]) for n in ("system", "data", "rom", "control")}
    artifacts = {n: out.nodes[n].output.artifact for n in upstream}
    redesigner = Redesigner(upstream, artifacts, cache_dir=str(cache_dir), pipeline_name="retrain-test")
    try:
        design, work = redesigner.retrain({"conductivity": 1.0})
        # the pipeline's data and ROM; the controller recomputed, verified on the ROM like every redesign
        assert design is not None and set(work.cached) >= {"system", "data", "rom"}
        assert [n.split("[")[0] for n in work.executed] == ["control@retrain"] and design.rom_node == "rom"
        np.testing.assert_allclose(design.controller.closed_loop_matrix(), artifacts["control"].closed_loop_matrix())
        refused, work = redesigner.retrain({"conductivity": 1.2, "capacity": 0.9})
        assert refused is None and "the system stage perturbs one" in work.error
    finally:
        redesigner.close()
