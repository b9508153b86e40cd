"""Pipeline specification: JSON Schema, located validation, and YAML ≡ Python-built pipelines."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from aurora_flow import api
from aurora_flow.pipeline import parse_pipeline
from aurora_flow.spec import (
    ControlSpec,
    DataSpec,
    EvaluationSpec,
    PipelineSpec,
    PluginRef,
    ReferenceSpec,
    ROMSpec,
    ScenarioSpec,
    SpecError,
    SystemSpec,
)
from aurora_flow.testing import small_pipeline_yaml

REPO = Path(__file__).resolve().parents[2]
SECTIONS = {"system", "data", "rom", "control", "evaluation", "supervision", "llm", "executor", "cache"}


def _refs(node):
    if isinstance(node, dict):
        for key, value in node.items():
            if key == "$ref":
                yield value
            else:
                yield from _refs(value)
    elif isinstance(node, list):
        for item in node:
            yield from _refs(item)


def test_schema_command_prints_a_json_schema_with_every_section():
    proc = subprocess.run([sys.executable, "-m", "aurora_flow.cli", "schema"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    schema = json.loads(proc.stdout)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert schema["type"] == "object" and schema["additionalProperties"] is False
    assert SECTIONS <= set(schema["properties"])
    assert {"system", "rom", "control"} <= set(schema["required"])
    for ref in set(_refs(schema)):  # every reference resolves inside the document
        assert ref.startswith("#/$defs/") and ref.split("/")[-1] in schema["$defs"], ref
    for name in ("DataSpec", "ROMSpec", "ScenarioSpec", "ROMValidationSpec"):
        assert schema["$defs"][name]["additionalProperties"] is False
    assert schema["$defs"]["DataSpec"]["properties"]["duration"]["anyOf"][0]["exclusiveMinimum"] == 0.0


def test_schema_is_valid_under_the_metaschema_when_jsonschema_is_available():
    jsonschema = pytest.importorskip("jsonschema")
    schema = api.json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.validate(yaml.safe_load((REPO / "pipelines" / "demo.yaml").read_text()), schema)


def test_demo_pipeline_validates():
    pipeline = api.validate(REPO / "pipelines" / "demo.yaml")
    assert pipeline.spec.name == "heat2d-demo" and pipeline.spec.system.plugin == "heat2d"
    assert len(pipeline.spec.evaluation.scenarios) == 3


def _python_spec() -> PipelineSpec:
    return PipelineSpec(
        name="from-python",
        system=SystemSpec(plugin="heat2d", params={"n": 10, "conductivity": 0.01}),
        data=DataSpec(excitation=PluginRef(plugin="auto"), amplitude=0.5, duration=10.0),
        rom=ROMSpec(plugin="pod_galerkin", params={"energy": 0.995}),
        control=ControlSpec(plugin="lqr"),
        evaluation=EvaluationSpec(
            duration=10.0, noise_std=0.005, plot=False,
            reference=ReferenceSpec(kind="step", amplitude=1.0, start=1.0),
            scenarios=[ScenarioSpec(name="nominal"),
                       ScenarioSpec(name="conductivity-20pct", perturbation={"conductivity": 0.8}),
                       ScenarioSpec(name="conductivity+20pct", perturbation={"conductivity": 1.2})],
        ),
    )


def test_python_built_pipeline_equals_yaml(tmp_path: Path):
    pipe = tmp_path / "p.yaml"
    pipe.write_text(small_pipeline_yaml("from-yaml", n=10))
    from_yaml = api.run(pipe, no_cache=True)
    from_python = api.run(_python_spec(), no_cache=True)
    assert from_yaml.ok and from_python.ok
    j_yaml = {s["name"]: s["j_track"] for s in from_yaml.result["evaluation"]["scenarios"]}
    j_python = {s["name"]: s["j_track"] for s in from_python.result["evaluation"]["scenarios"]}
    assert j_yaml == j_python and len(j_yaml) == 3
    # same nodes, same fingerprints: the two front ends build the same graph
    assert [(n["id"], n["fingerprint"]) for n in from_yaml.result["nodes"]] == \
        [(n["id"], n["fingerprint"]) for n in from_python.result["nodes"]]


def test_python_spec_errors_are_pydantic_and_plugin_errors_are_spec_errors():
    with pytest.raises(ValueError, match="greater than 0"):
        DataSpec(duration=-1.0)
    spec = _python_spec().model_copy(update={"rom": ROMSpec(plugin="pod_galerkin", params={"order": 0})})
    with pytest.raises(SpecError) as info:
        api.validate(spec)
    (issue,) = info.value.issues
    assert issue.path == "rom.params.order" and issue.filename == "<python>" and "≥ 1" in issue.message


def test_defaults_follow_the_paper_thresholds():
    spec = parse_pipeline(small_pipeline_yaml()).spec
    assert spec.data.quality.snr_db_min == 40.0 and spec.data.quality.condition_max == 1e3
    assert spec.rom.validation.spectral_radius_max == 0.98 and spec.rom.validation.l2_error_max == 0.05
    assert spec.control.verification.gain_margin_db_min == 6.0
    assert spec.control.verification.phase_margin_deg_min == 30.0


def test_non_mapping_and_empty_documents():
    with pytest.raises(SpecError, match="must be a mapping"):
        parse_pipeline("- a\n- b\n", "list.yaml")
    with pytest.raises(SpecError) as info:
        parse_pipeline("", "empty.yaml")
    assert {i.path for i in info.value.issues} == {"system", "rom", "control"}


def test_nested_positions_in_lists(tmp_path: Path):
    text = small_pipeline_yaml().replace("{name: conductivity+20pct,", "{name: conductivity+20pct, seed: x,")
    with pytest.raises(SpecError) as info:
        parse_pipeline(text, "p.yaml")
    (issue,) = info.value.issues
    line = next(i for i, row in enumerate(text.splitlines(), 1) if "seed: x" in row)
    assert (issue.path, issue.line) == ("evaluation.scenarios[2].seed", line)
    assert issue.column == text.splitlines()[line - 1].index("x,") + 1


def test_spec_and_plugin_problems_are_reported_together():
    from aurora_flow.pipeline import parse_pipeline
    from aurora_flow.spec import SpecError

    text = (
        "system: {plugin: heat2d, params: {n: 20}}\n"
        "rom: {plugin: pod_galerkin, params: {order: -1}}\n"
        "control: {plugin: lqr}\n"
        "evaluation: {duraton: 3}\n"
    )
    with pytest.raises(SpecError) as info:
        parse_pipeline(text, "p.yaml")
    messages = [str(i) for i in info.value.issues]
    assert any(m.startswith("p.yaml:4:14: evaluation.duraton: unknown key") for m in messages), messages
    assert any(m.startswith("p.yaml:2:45: rom.params.order: must be ≥ 1") for m in messages), messages


def test_shipped_pipelines_load_by_name_and_an_unknown_name_lists_them(tmp_path, monkeypatch):
    from aurora_flow.pipeline import load_pipeline, shipped_pipelines
    from aurora_flow.spec import SpecError

    shipped = shipped_pipelines()
    assert {"demo", "cdplayer", "expert/cdplayer", "panda"} <= set(shipped)
    assert shipped["demo"].read_text() == (REPO / "pipelines" / "demo.yaml").read_text()
    monkeypatch.chdir(tmp_path)  # no file called "demo" here: the name is the shipped pipeline
    assert load_pipeline("demo").spec.name == "heat2d-demo"
    with pytest.raises(SpecError, match="no shipped pipeline of that name .*demo"):
        load_pipeline("nosuch")


def test_the_api_reads_a_pipeline_from_yaml_text_a_dict_or_a_file_alike(tmp_path: Path):
    import yaml

    from aurora_flow.testing import small_pipeline_yaml

    text = small_pipeline_yaml("sources", n=8)
    path = tmp_path / "p.yaml"
    path.write_text(text)
    from_file, from_text, from_dict = api.validate(path), api.validate(text), api.validate(yaml.safe_load(text))
    assert from_file.spec == from_text.spec == from_dict.spec
    assert (from_text.filename, from_dict.filename) == ("<string>", "<python>")
    bad = yaml.safe_load(text)
    bad["rom"]["params"]["order"] = -1
    with pytest.raises(SpecError) as err:
        api.validate(bad)
    assert [i.path for i in err.value.issues] == ["rom.params.order"]
    with pytest.raises(SpecError, match="must be a mapping"):
        api.validate(["not", "a", "pipeline"])


def test_the_schema_knows_each_plugins_params():
    jsonschema = pytest.importorskip("jsonschema")
    validator = jsonschema.Draft202012Validator(api.json_schema())
    demo = yaml.safe_load((REPO / "pipelines" / "demo.yaml").read_text())
    assert list(validator.iter_errors(demo)) == []
    for section, params in (("control", {"rhoo": 2.0}), ("system", {"n": "fifty"}), ("rom", {"energy": 2.0})):
        bad = json.loads(json.dumps(demo))
        bad[section]["params"] = params
        assert list(validator.iter_errors(bad)), (section, params)
    other = json.loads(json.dumps(demo))
    other["control"] = {"plugin": "linear_mpc", "params": {"horizon": 20}}
    assert list(validator.iter_errors(other)) == []
