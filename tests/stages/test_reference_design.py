"""The reference design J* (``evaluation.reference_design: full_order``, Criterion 3).

What is checked, exactly:

- a ROM of full order that is a similarity transform of the model (modal truncation keeping
  every mode), with the LQR's projection estimator (whose design is coordinate-free), gives the
  same J_track as the full-order design on every scenario: J/J* = 1 to round-off;
- a truncated ROM gives J/J* ≠ 1, the run record carries ``j_star`` and ``j_ratio`` per scenario
  and their means, and the reference nodes are kept out of the design's own scores;
- the reference nodes are cached like any other, and turning the reference on changes no
  fingerprint of the design's own nodes;
- ``full_order`` refuses a nonlinear model and a model too large to design densely, by name.
"""

from __future__ import annotations

import pytest

from aurora_flow import api
from aurora_flow.testing import small_pipeline_yaml, tiny_semilinear_system, tiny_system

N_GRID = 5  # heat2d 5×5: N = 25


def _pipeline(tmp_path, rom: str, rom_params: str, reference: bool = True):
    text = small_pipeline_yaml("ref-design", n=N_GRID, rom=rom, rom_params=rom_params, data_duration=10.0,
                               eval_duration=10.0)
    text = text.replace("  params: {}\n", "  params: {estimator: projection}\n", 1)
    if reference:
        text = text.replace("evaluation:\n", "evaluation:\n  reference_design: full_order\n", 1)
    path = tmp_path / f"{rom}-{reference}.yaml"
    path.write_text(text)
    return path


def test_full_order_similarity_rom_scores_exactly_j_star(tmp_path):
    outcome = api.run(_pipeline(tmp_path, "modal_truncation", f"{{order: {N_GRID**2}}}"), no_cache=True)
    assert outcome.ok, [n.error for n in outcome.nodes.values() if n.error]
    evaluation = outcome.result["evaluation"]
    assert len(evaluation["scenarios"]) == 3
    for sc in evaluation["scenarios"]:
        assert sc["j_ratio"] == pytest.approx(1.0, abs=1e-6)
    assert evaluation["j_ratio"] == pytest.approx(1.0, abs=1e-6)
    assert outcome.result["reference_design"]["rom"]["order"] == N_GRID**2


def test_truncated_rom_is_measured_against_j_star(tmp_path):
    cache = tmp_path / "cache"
    with_ref = api.run(_pipeline(tmp_path, "modal_truncation", "{order: 4}"), cache_dir=cache)
    evaluation = with_ref.result["evaluation"]
    ratios = [sc["j_ratio"] for sc in evaluation["scenarios"]]
    assert all(isinstance(r, float) for r in ratios) and abs(evaluation["j_ratio"] - 1.0) > 1e-3
    stars = [sc["j_star"] for sc in evaluation["scenarios"]]
    assert evaluation["j_star_mean"] == pytest.approx(sum(stars) / len(stars))
    assert evaluation["j_track_mean"] == pytest.approx(
        sum(sc["j_track"] for sc in evaluation["scenarios"]) / len(ratios))
    assert {n["id"] for n in with_ref.result["nodes"]} >= {"reference_rom", "reference_control",
                                                            "reference_evaluation[nominal]"}

    again = api.run(_pipeline(tmp_path, "modal_truncation", "{order: 4}"), cache_dir=cache)
    assert {n.status for n in again.nodes.values()} == {"cached"}
    without = api.run(_pipeline(tmp_path, "modal_truncation", "{order: 4}", reference=False), cache_dir=cache)
    assert {n.status for n in without.nodes.values()} == {"cached"}  # the design's nodes did not change
    assert "j_star_mean" not in without.result["evaluation"] and "reference_design" not in without.result


def test_full_order_refuses_nonlinear_models_and_stands_in_for_oversized_ones():
    from aurora_flow_plugins.rom_methods.full_order import FullOrder, FullOrderParams

    from aurora_flow.stages.rom import validate
    from aurora_flow.testing import tiny_dataset

    data = tiny_dataset()
    with pytest.raises(TypeError, match="nonlinear"):
        FullOrder().reduce(tiny_semilinear_system(), data, FullOrderParams(), data.sample_time)
    stand_in = FullOrder().reduce(tiny_system(), data, FullOrderParams(max_states=10, stand_in_order=12),
                                  data.sample_time)
    assert stand_in.order == 12 and "balanced_truncation r = 12 (N = 40 > max_states = 10)" in stand_in.info["stand_in"]
    checks = {c.name: c for c in validate(stand_in, tiny_system(), data, {
        "spectral_radius_max": 0.98, "l2_error_max": 0.05, "hinf_relative_max": 0.1, "energy_min": 0.99})}
    assert checks["l2_error"].value < 1e-3 and checks["hinf_relative"].value < 1e-3  # its distance, shown


def test_compare_puts_j_star_beside_the_modes(tmp_path):
    result = api.compare(_pipeline(tmp_path, "modal_truncation", "{order: 4}"), modes=["none"],
                         cache_dir=tmp_path / "cache")
    assert set(result["mean"]) == {"none", "j_star"}
    run = api.run(_pipeline(tmp_path, "modal_truncation", "{order: 4}"), cache_dir=tmp_path / "cache")
    for row, sc in zip(result["scenarios"], run.result["evaluation"]["scenarios"]):
        assert row["j_star"]["j_track"] == sc["j_star"] and row["none"]["j_track"] == sc["j_track"]
    # the run's verdict, node tally, design cost and system, per mode, for aurora bench
    assert result["runs"]["none"]["verdict"] == run.result["verdict"]["passed"]
    assert result["runs"]["none"]["design_seconds"] == api.design_seconds(run.nodes)
    assert sum(result["runs"]["none"]["nodes"].values()) == len(run.nodes)
    assert result["system"] == run.result["system"] == api.system_report(_pipeline(tmp_path, "modal_truncation",
                                                                                   "{order: 4}"))
    assert {row["j_track_kind"] for row in result["scenarios"]} == {sc.get("j_track_kind", "paper") for sc in
                                                                     run.result["evaluation"]["scenarios"]}
