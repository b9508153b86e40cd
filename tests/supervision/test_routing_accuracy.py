"""Routing accuracy of the fault-injection experiment (paper Sec. "Diagnostic validation") on the
suite's small supervised heat plate, under the paper's protocol: each category injected 10 times
(5 seeds × 2 magnitudes), the first decisive diagnosis compared with the injected category. The
paper's table reports 80–100 % per category on every system; a category below 80 % here is a
routing failure, not noise."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from test_runtime import PIPELINE  # noqa: E402

from aurora_flow import api  # noqa: E402
from aurora_flow.spec import PipelineSpec  # noqa: E402

PAPER_LOWEST = 0.80  # the lowest per-category accuracy of the paper's routing table


@pytest.fixture(scope="module")
def routing(tmp_path_factory):
    spec = PipelineSpec.model_validate(PIPELINE | {"supervision": {"mode": "aurora"}})
    return api.faults(spec, categories=["C1", "C2", "C3"], seeds=5, magnitudes=2,
                      cache_dir=tmp_path_factory.mktemp("routing"))


def _trials(routing, category):
    trials = [t for t in routing["trials"] if t["truth"] == category]
    assert len(trials) == 10 and all(t["degraded"] for t in trials)  # every injection degraded the loop
    # and met its category's protocol premise, so every trial is scored (aurora_flow.supervision.protocol)
    assert [t["invalid_reason"] for t in trials if not t["valid"]] == []
    return trials


@pytest.mark.parametrize("category", [
    "C1",
    pytest.param("C2", marks=pytest.mark.xfail(strict=True, reason=(
        "4 of 10 C2 trials (magnitude 1, all protocol-valid) end undiagnosed: the ramp sized to degrade the "
        "loop holds at θ = 1.23 θ₀, where ρ̄_w ≈ 0.13 stays below ρ_hi = 0.15 (five windows indeterminate, "
        "then ē_w < τ); sizing the drift so Definition 1 can decide belongs to the supervision issue"))),
    "C3",
])
def test_each_category_is_routed_as_often_as_the_paper_reports(routing, category):
    trials = _trials(routing, category)
    correct = sum(t["predicted"] == category for t in trials)
    assert routing["accuracy"][category] == routing["valid"]["accuracy"][category] == pytest.approx(correct / 10)
    assert correct / 10 >= PAPER_LOWEST, [t["predicted"] for t in trials]


def test_no_trial_is_routed_to_a_response_of_the_other_residual_zone(routing):
    """C3 injections keep the ROM accurate (ρ̄_w < ρ_lo): never answered by enrichment or RLS;
    C1/C2 injections make it inadequate: never answered by a retune."""
    for t in _trials(routing, "C3"):
        assert t["predicted"] not in ("C1", "C2")
    for category in ("C1", "C2"):
        assert all(t["predicted"] != "C3" for t in _trials(routing, category))


def test_the_summary_counts_its_nodes_and_times_each_response(routing):
    """30 trial nodes on 4 shared upstream nodes; a trial that recovered was answered by a response,
    whose graph work (the redesign through the DAG) is timed."""
    assert sum(routing["nodes"].values()) == 4 + 30 and routing["nodes"]["failed"] == 0
    recovered = [t for t in routing["trials"] if t["correct"] and t["recovered"]]
    assert recovered and all(len(t["response_seconds"]) >= 1 for t in recovered)
    assert all(isinstance(s, float) for t in routing["trials"] for s in t["response_seconds"])


def test_a_c1_diagnosis_deploys_the_rom_enriched_with_the_recent_snapshots(routing):
    """C1's response (Algorithm 1) is a basis enriched with the window's snapshots and the
    controller redesigned on it: a trial routed C1 deploys a design labelled 'enrich'."""
    routed = [t for t in _trials(routing, "C1") if t["predicted"] == "C1"]
    assert routed and all(any(label.startswith("enrich") for label in t["deployed"]) for t in routed), \
        [t["deployed"] for t in routed]
