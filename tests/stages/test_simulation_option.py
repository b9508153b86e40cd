"""The pipeline's ``simulation`` setting reaches the Data and Evaluation stages."""

import pytest

from aurora_flow import api
from aurora_flow.spec import ControlSpec, DataSpec, EvaluationSpec, PipelineSpec, PluginRef, ROMSpec, SystemSpec


def _spec(method: str) -> PipelineSpec:
    return PipelineSpec(
        name=f"sim-{method}",
        simulation=method,
        system=SystemSpec(plugin="heat2d", params={"n": 10}),
        data=DataSpec(excitation=PluginRef(plugin="prbs"), duration=10.0),
        rom=ROMSpec(plugin="pod_galerkin"),
        control=ControlSpec(plugin="lqr"),
        evaluation=EvaluationSpec(duration=15.0, plot=False),
    )


def test_exact_and_implicit_simulation_agree_and_differ_in_fingerprint(tmp_path):
    results = {m: api.run(_spec(m), cache_dir=tmp_path / "cache") for m in ("zoh", "bdf2")}
    j = {m: r.result["evaluation"]["j_track_mean"] for m, r in results.items()}
    assert j["zoh"] == pytest.approx(j["bdf2"], rel=0.05)
    fp = {m: {n["id"]: n["fingerprint"] for n in r.result["nodes"]} for m, r in results.items()}
    assert fp["zoh"]["data"] != fp["bdf2"]["data"]
    assert fp["zoh"]["system"] == fp["bdf2"]["system"]


def test_supervised_evaluation_steps_the_plant_with_the_pipeline_method(tmp_path, monkeypatch):
    """The supervised runtime steps the full-order plant through the scenario runner, with the
    pipeline's method too."""
    import aurora_flow.stages.plant as plant

    seen = []
    real = plant.make_stepper

    def spy(*args, **kwargs):
        seen.append(kwargs.get("method"))
        return real(*args, **kwargs)

    monkeypatch.setattr(plant, "make_stepper", spy)
    spec = _spec("bdf2").model_copy(update={"supervision": {"mode": "rls"}})
    api.run(PipelineSpec.model_validate(spec.model_dump()), cache_dir=tmp_path / "cache")
    assert seen and set(seen) == {"bdf2"}
