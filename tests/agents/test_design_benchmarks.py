"""`aurora design` (rule-based backend) on a description of each linear benchmark: the pipeline it
writes is valid (system preflighted) and runs end to end. Durations are shortened, only the
nominal scenario is kept and the design loop is dropped so the runs stay small; the full runs are
marked slow."""

import pytest
import yaml

from aurora_flow import api
from aurora_flow.design import design

# (system, description, data duration, evaluation duration) — seconds, shortened for test time only
BENCHMARKS = [
    ("cdplayer", "Track the radial position of the CD player's swing arm (input-output problem).", 2.0, 2.0),
    ("building", "Suppress vibration of the building (Los Angeles hospital model).", 10.0, 10.0),
    ("iss1r", "Attitude tracking of the ISS 1R structural model.", 20.0, 20.0),
    ("iss12a", "Robust attitude control of the ISS 12A component.", 10.0, 10.0),
    ("steel_profile", "Thermal regulation during cooling of a steel profile (FEM heat equation), 7 inputs.",
     600.0, 600.0),
]
IDS = [b[0] for b in BENCHMARKS]


def _designed(tmp_path, benchmark_dir, system, text, data_s, eval_s):
    result = design(text, data_dir=str(benchmark_dir))
    assert result.profile.system == system, result.profile
    doc = yaml.safe_load(result.yaml_text)
    doc["data"]["duration"] = data_s
    doc["evaluation"]["duration"] = eval_s
    doc["evaluation"]["scenarios"] = doc["evaluation"]["scenarios"][:1]
    doc["evaluation"]["plot"] = False
    assert doc.pop("design_loop") == {"iterations": 10}  # designed once here: the loop has its own tests
    path = tmp_path / f"{system}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return result, path


@pytest.mark.parametrize("system, text, data_s, eval_s", BENCHMARKS, ids=IDS)
def test_designed_benchmark_pipeline_validates(tmp_path, benchmark_dir, system, text, data_s, eval_s):
    result, path = _designed(tmp_path, benchmark_dir, system, text, data_s, eval_s)
    api.validate(path)  # spec, plugin params and the system preflight (data files found)
    assert len(result.pipeline.spec.evaluation.scenarios) >= 1


def test_designed_building_pipeline_runs(tmp_path, benchmark_dir):
    _, path = _designed(tmp_path, benchmark_dir, *BENCHMARKS[1])
    outcome = api.run(path, out=tmp_path / "out", no_cache=True)
    assert outcome.ok, [(n["id"], n.get("error", "")[:300]) for n in outcome.result["nodes"] if n["status"] != "executed"]


@pytest.mark.slow
@pytest.mark.parametrize("system, text, data_s, eval_s", [b for b in BENCHMARKS if b[0] != "building"],
                         ids=[i for i in IDS if i != "building"])
def test_designed_benchmark_pipeline_runs(tmp_path, benchmark_dir, system, text, data_s, eval_s):
    _, path = _designed(tmp_path, benchmark_dir, system, text, data_s, eval_s)
    outcome = api.run(path, out=tmp_path / "out", no_cache=True)
    assert outcome.ok, [(n["id"], n.get("error", "")[:300]) for n in outcome.result["nodes"] if n["status"] != "executed"]
