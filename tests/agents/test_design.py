"""Offline Central Agent: the rule-based backend designs valid pipelines that run."""

import numpy as np
import pytest

from aurora_flow import api
from aurora_flow.design import design
from aurora_flow.pipeline import parse_pipeline
from aurora_flow.registry import default_registry

# plain descriptions of the paper's linear benchmarks (skipped when the system plugin is not registered)
BENCHMARKS = [
    ("heat2d", "Thermal regulation of a 2-D heat plate with four heaters."),
    ("cdplayer", "Track the radial position of the CD player's swing arm (input-output problem)."),
    ("building", "Suppress vibration of the building (Los Angeles hospital model)."),
    ("iss1r", "Attitude tracking of the ISS 1R structural model."),
    ("iss12a", "Robust attitude control of the ISS 12A component."),
    ("steel_profile", "Thermal regulation during cooling of a steel profile (FEM heat equation), 7 inputs."),
]


@pytest.mark.parametrize("system, text", BENCHMARKS, ids=[b[0] for b in BENCHMARKS])
def test_rule_based_design_recognizes_and_is_valid(system, text, benchmark_data_or_none):
    if system not in default_registry().names("system"):
        pytest.skip(f"system plugin {system!r} not registered")
    result = design(text, data_dir=benchmark_data_or_none)
    assert result.profile.system == system
    assert result.pipeline.spec.rom.plugin in default_registry().names("rom_method")
    parse_pipeline(result.yaml_text)  # the written YAML is itself valid
    assert "# ROM:" in result.yaml_text and "# Controller:" in result.yaml_text


def test_decision_tree_rules():
    reg = default_registry()
    pde = design("Thermal regulation of a 2-D heat plate with four heaters.")
    assert pde.profile.origin == "PDE" and pde.choice.rom_method == "pod_galerkin"
    constrained = design("Heat plate with heaters; the input is constrained, saturation must be respected.")
    mpc = next((n for n in ("linear_mpc", "mpc") if n in reg.names("controller")), None)
    assert constrained.choice.controller == (mpc or "lqr")
    assert "MPC" in constrained.choice.controller_rationale


def test_unknown_system_is_a_clear_error():
    with pytest.raises(ValueError, match="no registered system"):
        design("A submarine nobody registered.")


def test_designed_heat_pipeline_runs(tmp_path):
    result = design("Thermal regulation of a 2-D heat plate with four heaters.")
    text = result.yaml_text.replace("plugin: heat2d\n  params: {}", "plugin: heat2d\n  params: {n: 12}")
    path = tmp_path / "pipe.yaml"
    path.write_text(text)
    outcome = api.run(path, out=tmp_path / "out", no_cache=True)
    assert outcome.ok, [n for n in outcome.result["nodes"] if n["status"] != "executed"]
    # the designed pipeline iterates Algorithm 1's Phase 1 and writes its final design
    assert outcome.result["design_loop"]["iterations"][0]["diagnosis"] == "initial design"
    assert (tmp_path / "out" / "design.yaml").exists()


def test_cli_design_writes_a_valid_pipeline(tmp_path):
    from aurora_flow.cli import main

    out = tmp_path / "p.yaml"
    rc = main(["-q", "design", "Thermal regulation of a 2-D heat plate with four heaters.", "--out", str(out),
               "--cache-dir", str(tmp_path / "c")])
    assert rc == 0 and main(["validate", str(out)]) == 0


def test_cli_design_does_not_overwrite_without_force(tmp_path, capsys):
    from aurora_flow.cli import EXIT_USAGE, main

    out = tmp_path / "p.yaml"
    out.write_text("# mine\n")
    args = ["-q", "design", "Thermal regulation of a 2-D heat plate.", "--out", str(out), "--cache-dir", str(tmp_path / "c")]
    assert main(args) == EXIT_USAGE
    assert out.read_text() == "# mine\n" and "add --force" in capsys.readouterr().err
    assert main([*args, "--force"]) == 0 and out.read_text() != "# mine\n"


def test_own_model_file_to_designed_pipeline_to_run(tmp_path, capsys):
    """A user's .mat file → `aurora design --own-model` → `aurora run`: the pipeline names the
    file through matrix_file and its header states what was read from it."""
    import json

    import numpy as np
    import scipy.io

    from aurora_flow.cli import EXIT_CHECKS, EXIT_OK, EXIT_USAGE, main

    rng = np.random.default_rng(0)
    n = 12
    A = -np.eye(n) + 0.3 * rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.2) * np.eye(n)
    scipy.io.savemat(tmp_path / "mine.mat", {"A": A, "B": rng.standard_normal((n, 2)), "C": rng.standard_normal((2, n))})
    out = tmp_path / "mine.yaml"
    assert main(["-q", "design", "regulate my system", "--own-model", str(tmp_path / "mine.mat"), "--out", str(out),
                 "--cache-dir", str(tmp_path / "c")]) == EXIT_OK
    text = out.read_text()
    assert "plugin: matrix_file" in text and f"path: {tmp_path / 'mine.mat'}" in text
    assert f"read from {tmp_path / 'mine.mat'}: N = 12, m = 2, p = 2" in text and "open loop stable" in text
    same = tmp_path / "same.yaml"  # --model with an existing model file is the same request
    assert main(["-q", "design", "regulate my system", "--model", str(tmp_path / "mine.mat"), "--out", str(same),
                 "--cache-dir", str(tmp_path / "c")]) == EXIT_OK
    assert same.read_text() == text
    code = main(["-q", "run", str(out), "--out", str(tmp_path / "run"), "--cache-dir", str(tmp_path / "c")])
    assert code in (EXIT_OK, EXIT_CHECKS)
    record = json.loads((tmp_path / "run" / "run.json").read_text())
    assert record["status"] == "ok" and record["system"]["n_states"] == 12
    assert all(s["stable"] for s in record["evaluation"]["scenarios"])
    assert main(["-q", "design", "x", "--own-model", str(tmp_path / "mine.mat"), "--system", "heat2d",
                 "--out", str(tmp_path / "other.yaml")]) == EXIT_USAGE
    assert "cannot go with --system heat2d" in capsys.readouterr().err and not (tmp_path / "other.yaml").exists()
    assert main(["-q", "design", "x", "--system", "matrix_file", "--out", str(tmp_path / "other.yaml")]) == EXIT_USAGE
    assert "give the file with --own-model FILE" in capsys.readouterr().err


def test_a_description_no_system_matches_is_bad_input(tmp_path, capsys):
    from aurora_flow.cli import EXIT_USAGE, main

    assert main(["-q", "design", "a blue teapot singing", "--out", str(tmp_path / "p.yaml"),
                 "--cache-dir", str(tmp_path / "c")]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert "no registered system matches" in err and "--own-model FILE" in err and not (tmp_path / "p.yaml").exists()
    assert main(["-q", "design", "my plant: 30 states, 2 inputs, 2 outputs, with input limits", "--out",
                 str(tmp_path / "p.yaml"), "--cache-dir", str(tmp_path / "c")]) == EXIT_USAGE
    assert "read: N = 30, m = 2, p = 2, linear ODE, constrained" in capsys.readouterr().err


def test_designed_horizons_follow_the_time_scales_within_the_step_budget():
    from aurora_flow.design import STEP_BUDGET, horizons

    slow = {"data": {}, "evaluation": {}}
    said = horizons(slow, {"dominant_time_constant": 320.8, "sample_time": 0.005})
    assert slow["data"]["duration"] == slow["evaluation"]["duration"] == STEP_BUDGET * 0.005
    assert "capped at the 30,000-sample budget" in said["evaluation"] and "769,9" in said["evaluation"]
    fast = {"data": {}, "evaluation": {}}
    said = horizons(fast, {"dominant_time_constant": 5.0, "sample_time": 0.05})
    assert (fast["data"]["duration"], fast["evaluation"]["duration"]) == (50.0, 60.0)
    assert said["data"] == "duration: 10 τ_dom = 50 s (1,000 samples at Ts = 0.05 s)"
    assert horizons({"data": {}, "evaluation": {}}, None) == {}


def test_a_stated_evaluation_is_kept_and_a_sine_reference_gets_its_harmonic_feedforward(tmp_path):
    """The evaluation the problem states is the designed pipeline's (duration kept), and when
    every scenario follows a sine of one period the LQR's reference_period is that period; a
    step, or sines of two periods, leave it unset."""
    sine = {"kind": "sine", "amplitude": 1.0, "period": 8.0}
    stated = {"duration": 30.0, "reference": sine,
              "scenarios": [{"name": "nominal"}, {"name": "half", "reference": {**sine, "amplitude": 0.5}}]}
    text = "Thermal regulation of a 2-D heat plate with four heaters."
    result = design(text, evaluation=stated, cache_dir=tmp_path)
    spec = result.pipeline.spec
    assert spec.evaluation.duration == 30.0 and [s.name for s in spec.evaluation.scenarios] == ["nominal", "half"]
    assert result.pipeline.params[("control",)].reference_period == 8.0
    assert any(n.startswith("reference_period = 8 s") for n in result.notes)
    two = {**stated, "scenarios": [{"name": "a"}, {"name": "b", "reference": {**sine, "period": 4.0}}]}
    for evaluation in (two, {"scenarios": [{"name": "nominal"}]}):
        other = design(text, evaluation=evaluation, cache_dir=tmp_path)
        assert other.pipeline.params[("control",)].reference_period is None


def test_a_rom_that_fits_consecutive_samples_gets_every_sample_of_its_experiment(tmp_path):
    """SINDy, DMDc and EDMDc fit one-step pairs or derivatives: their designed pipelines keep
    every sample (data.max_snapshots: all), which the data stage then does; other methods keep
    the default subsampling."""
    from aurora_flow.design import _snapshot_rule
    from aurora_flow.stages.data import _subsample

    registry = default_registry()
    assert all(registry.get("rom_method", m).consecutive_snapshots for m in ("sindy", "dmdc", "edmdc"))
    for method, expected in (("sindy", "all"), ("dmdc", "all"), ("pod_galerkin", None)):
        spec = {"rom": {"plugin": method}, "data": {}}
        notes = _snapshot_rule(spec, registry)
        assert spec["data"].get("max_snapshots") == expected and bool(notes) == (expected is not None)
    designed = design("DMD of the heat plate", cache_dir=tmp_path)
    assert designed.pipeline.spec.rom.plugin == "dmdc" and designed.pipeline.spec.data.max_snapshots == "all"
    X = np.arange(30.0).reshape(2, 15)
    assert _subsample(X, None) is X and _subsample(X, 10).shape == (2, 10)


def test_the_api_designs_for_a_python_control_statespace_as_for_its_file(tmp_path):
    import control
    import numpy as np

    from aurora_flow import api
    from aurora_flow.errors import UsageError

    rng = np.random.default_rng(1)
    n = 8
    A = -np.eye(n) + 0.2 * rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.3) * np.eye(n)
    sys = control.ss(A, rng.standard_normal((n, 2)), rng.standard_normal((2, n)), np.zeros((2, 2)))
    result = api.design("regulate my plant", model=sys, model_path=tmp_path / "plant.npz", cache_dir=tmp_path / "c")
    assert result.pipeline.spec.system.plugin == "matrix_file" and result.profile.n_states == n
    with np.load(tmp_path / "plant.npz") as saved:
        np.testing.assert_array_equal(saved["A"], A)
    same = api.design("regulate my plant", model=(A, sys.B, sys.C), model_path=tmp_path / "plant.npz",
                      cache_dir=tmp_path / "c")
    assert same.yaml_text == result.yaml_text
    as_system = api.design("regulate my plant", system=sys, model_path=tmp_path / "plant.npz", cache_dir=tmp_path / "c")
    assert as_system.yaml_text == result.yaml_text
    outcome = api.run(result.yaml_text, cache_dir=tmp_path / "c")
    assert outcome.ok and all(s["stable"] for s in outcome.result["evaluation"]["scenarios"])
    with pytest.raises(UsageError, match="needs model_path"):
        api.design("x", model=sys)
    with pytest.raises(UsageError, match="discrete-time"):
        api.design("x", model=control.c2d(sys, 0.1), model_path=tmp_path / "d.npz")


def test_cli_design_takes_the_evaluation_it_must_pass(tmp_path, capsys):
    """`aurora design --evaluation FILE`: the section (or a pipeline file's section) is the
    designed pipeline's; a bad one is located in its file and nothing is written."""
    import yaml

    from aurora_flow.cli import EXIT_USAGE, main
    from aurora_flow.pipeline import load_pipeline

    section = tmp_path / "evaluation.yaml"
    section.write_text("reference: {kind: sine, amplitude: 0.5, period: 40.0}\n"
                       "scenarios:\n  - {name: nominal}\n  - {name: hot, perturbation: {conductivity: 1.2}}\n")
    out = tmp_path / "p.yaml"
    args = ["-q", "design", "Thermal regulation of a 2-D heat plate with four heaters.", "--cache-dir", str(tmp_path / "c")]
    assert main([*args, "--out", str(out), "--evaluation", str(section)]) == 0
    evaluation = load_pipeline(out).spec.evaluation
    assert [s.name for s in evaluation.scenarios] == ["nominal", "hot"]
    assert evaluation.reference.kind == "sine" and evaluation.reference.period == 40.0

    pipeline_file = tmp_path / "whole.yaml"  # a pipeline file: its evaluation section is taken
    pipeline_file.write_text(yaml.safe_dump({"name": "x", "evaluation": yaml.safe_load(section.read_text())}))
    again = tmp_path / "q.yaml"
    assert main([*args, "--out", str(again), "--evaluation", str(pipeline_file)]) == 0
    assert [s.name for s in load_pipeline(again).spec.evaluation.scenarios] == ["nominal", "hot"]

    bad = tmp_path / "bad.yaml"
    bad.write_text("scenarios:\n  - {name: nominal}\n  - {name: late, seed: -x}\n")
    capsys.readouterr()
    assert main([*args, "--out", str(tmp_path / "r.yaml"), "--evaluation", str(bad)]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert f"{bad}:3:24: scenarios[1].seed" in err
    assert not (tmp_path / "r.yaml").exists()
