"""``aurora`` command line: located errors (exit 2, nothing written), commands, exit codes.

Most cases call :func:`aurora_flow.cli.main` in-process (fast); a few run
``python -m aurora_flow.cli`` in a subprocess to check the real entry point.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from aurora_flow import cli
from aurora_flow.testing import small_pipeline_yaml

BASE = small_pipeline_yaml("cli-test", n=8)


def _locate(text: str, line_contains: str, token: str, occurrence: int = 0) -> tuple[int, int]:
    """1-based (line, column) of ``token`` on the ``occurrence``-th line containing ``line_contains``."""
    hits = [i for i, line in enumerate(text.splitlines()) if line_contains in line]
    index = hits[occurrence]
    return index + 1, text.splitlines()[index].index(token) + 1


def _first_data_duration(text: str, new: str) -> str:
    head, tail = text.split("  duration: 10.0", 1)
    return head + new + tail


CASES = {
    # name: (mutate, (line_contains, token), path, message)
    "unknown_key": (lambda t: t.replace("  amplitude: 0.5", "  amplitud: 0.5"), ("amplitud:", "amplitud"),
                    "data.amplitud", "unknown key 'amplitud'; did you mean 'amplitude'?"),
    "wrong_type": (lambda t: _first_data_duration(t, "  duration: ten"), ("duration: ten", "ten"),
                   "data.duration", "expected a number, got 'ten'"),
    "missing_field": (lambda t: t.replace("  plugin: pod_galerkin\n", ""), ("{energy: 0.995}", "params"),
                      "rom.plugin", "required field is missing"),
    "unknown_plugin": (lambda t: t.replace("plugin: lqr", "plugin: lqrr"), ("lqrr", "lqrr"),
                       "control.plugin", "unknown controller plugin 'lqrr'; did you mean 'lqr'?"),
    "negative_order": (lambda t: t.replace("{energy: 0.995}", "{energy: 0.995, order: -1}"), ("order: -1", "-1"),
                       "rom.params.order", "must be ≥ 1 (got -1)"),
    "plugin_param_type": (lambda t: t.replace("  params: {}", "  params: {rho: abc}"), ("rho: abc", "abc"),
                          "control.params.rho", "expected a number, got 'abc'"),
    "plugin_param_unknown": (lambda t: t.replace("  params: {}", "  params: {rhoo: 2}"), ("rhoo", "rhoo"),
                             "control.params.rhoo", "unknown key 'rhoo'; did you mean 'rho'?"),
    "bad_literal": (lambda t: t.replace("kind: step", "kind: ramp"), ("kind: ramp", "ramp"),
                    "evaluation.reference.kind", "must be one of"),
    "nonpositive_scale": (lambda t: t.replace("conductivity: 0.8}", "conductivity: -0.8}"), ("-0.8", "{conductivity: -0.8"),
                          "evaluation.scenarios[1].perturbation", ""),
    "unknown_section": (lambda t: t + "sytem: {}\n", ("sytem:", "sytem"), "sytem", "unknown key 'sytem'; did you mean 'system'?"),
    # checked against the system plugin's outline and across scenarios (what failed at run time before)
    "duplicate_scenario": (lambda t: t.replace("{name: conductivity+20pct,", "{name: nominal,"),
                           ("{name: nominal, perturbation", "nominal"), "evaluation.scenarios[2].name",
                           "duplicate scenario name 'nominal' (scenarios[0] has it already)"),
    "unknown_parameter": (lambda t: t.replace("{conductivity: 1.2}", "{conductivty: 1.2}"), ("conductivty: 1.2", "1.2"),
                          "evaluation.scenarios[2].perturbation.conductivty",
                          "system 'heat2d' has no parameter 'conductivty'; did you mean 'conductivity'?"),
    "order_above_n": (lambda t: t.replace("{energy: 0.995}", "{energy: 0.995, order: 80}"), ("order: 80", "80"),
                      "rom.params.order", "order 80 exceeds the system's N = 64"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_pipeline_is_located_exit_2_and_writes_nothing(case, tmp_path: Path, capsys):
    mutate, (line_contains, token), path, message = CASES[case]
    text = mutate(BASE)
    assert text != BASE
    pipe = tmp_path / "bad.yaml"
    pipe.write_text(text)
    line, col = _locate(text, line_contains, token)
    out, cache = tmp_path / "out", tmp_path / "cache"
    code = cli.main(["run", str(pipe), "--out", str(out), "--cache-dir", str(cache)])
    err = capsys.readouterr().err
    assert code == 2, err
    if case == "nonpositive_scale":  # model-level check, located at the scenario's perturbation mapping
        assert f"{pipe}:" in err and "perturbation scale for 'conductivity' must be > 0" in err
    else:
        assert f"error: {pipe}:{line}:{col}: {path}: {message}" in err, err
    assert "Traceback" not in err
    assert not out.exists() and not cache.exists()


def test_yaml_syntax_error_is_located(tmp_path: Path, capsys):
    text = _first_data_duration(BASE, "  duration: [10.0")
    pipe = tmp_path / "bad.yaml"
    pipe.write_text(text)
    line, _ = _locate(text, "duration: [10.0", "[")
    assert cli.main(["run", str(pipe), "--out", str(tmp_path / "out"), "--cache-dir", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    located = err.split(f"{pipe}:", 1)[1]
    assert int(located.split(":")[0]) in (line, line + 1) and "YAML syntax error" in err
    assert not (tmp_path / "out").exists() and not (tmp_path / "c").exists()


def test_duplicate_key_is_an_error(tmp_path: Path, capsys):
    pipe = tmp_path / "dup.yaml"
    pipe.write_text(BASE.replace("  amplitude: 0.5\n", "  amplitude: 0.5\n  amplitude: 0.6\n"))
    assert cli.main(["validate", str(pipe)]) == 2
    line, col = _locate(pipe.read_text(), "amplitude: 0.6", "amplitude")
    assert f"{pipe}:{line}:{col}: YAML syntax error: duplicate key 'amplitude'" in capsys.readouterr().err


def test_every_problem_is_reported_at_once(tmp_path: Path, capsys):
    pipe = tmp_path / "bad.yaml"
    pipe.write_text(BASE.replace("plugin: lqr", "plugin: lqrr").replace("{energy: 0.995}", "{energy: 2.0}"))
    assert cli.main(["validate", str(pipe)]) == 2
    err = capsys.readouterr().err
    assert "rom.params.energy: must be ≤ 1.0" in err and "control.plugin: unknown controller plugin" in err


def test_missing_file_exit_2(tmp_path: Path, capsys):
    assert cli.main(["validate", str(tmp_path / "nope.yaml")]) == 2
    assert "cannot read pipeline file" in capsys.readouterr().err


def test_validate_plugins_and_schema(tmp_path: Path, capsys):
    pipe = tmp_path / "ok.yaml"
    pipe.write_text(BASE)
    assert cli.main(["validate", str(pipe)]) == 0
    assert "valid pipeline 'cli-test'" in capsys.readouterr().out
    assert cli.main(["plugins", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {"kind", "name", "version", "distribution", "module", "description"} <= set(rows[0])
    assert cli.main(["plugins"]) == 0
    assert "pod_galerkin" in capsys.readouterr().out


def test_run_json_and_cache_commands(tmp_path: Path, capsys):
    pipe = tmp_path / "ok.yaml"
    pipe.write_text(BASE)
    cache = str(tmp_path / "cache")
    assert cli.main(["run", str(pipe), "--out", str(tmp_path / "out"), "--cache-dir", cache, "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record == json.loads((tmp_path / "out" / "run.json").read_text())
    assert cli.main(["cache", "info", "--cache-dir", cache, "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["entries"] == 7 and info["nodes"]["rom"] == 1
    assert cli.main(["cache", "clear", "--cache-dir", cache]) == 0
    assert "removed" in capsys.readouterr().out
    assert cli.main(["run", str(pipe), "--out", str(tmp_path / "o2"), "--cache-dir", cache, "--rerun", "nosuch"]) == 2
    assert "no stage or node named 'nosuch'" in capsys.readouterr().err
    assert cli.main(["run", str(pipe), "--out", str(tmp_path / "o2"), "--cache-dir", cache, "--rerun", "contrl"]) == 2
    err = capsys.readouterr().err
    assert "error: no stage or node named 'contrl'; did you mean 'control'?" in err and '"' not in err


def test_python_m_entry_point_and_debug_traceback(tmp_path: Path):
    pipe = tmp_path / "bad.yaml"
    pipe.write_text(BASE.replace("{energy: 0.995}", "{energy: 0.995, order: -1}"))
    env = dict(os.environ, OMP_NUM_THREADS="1")
    base = [sys.executable, "-m", "aurora_flow.cli"]
    proc = subprocess.run([*base, "run", str(pipe), "--out", str(tmp_path / "o")], capture_output=True, text=True,
                          env=env, timeout=120)
    assert proc.returncode == 2 and "rom.params.order: must be ≥ 1" in proc.stderr and "Traceback" not in proc.stderr
    proc = subprocess.run([*base, "run", str(pipe), "--out", str(tmp_path / "o"), "--debug"], capture_output=True,
                          text=True, env=env, timeout=120)
    assert proc.returncode == 2 and "Traceback" in proc.stderr and "rom.params.order" in proc.stderr
    assert not (tmp_path / "o").exists()
    proc = subprocess.run([*base, "--version"], capture_output=True, text=True, env=env, timeout=60)
    assert proc.returncode == 0 and proc.stdout.startswith("aurora-flow ")


def test_a_reader_that_leaves_early_ends_the_command_quietly():
    """`aurora schema | head -1`: the reader closes the pipe; the command stops writing and exits
    0 without a BrokenPipeError traceback."""
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "aurora_flow.cli", "schema"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before anything is written
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err.decode()
    assert b"BrokenPipe" not in err and b"Traceback" not in err


def test_interrupt_is_one_line_and_exit_130(tmp_path: Path, capsys, monkeypatch):
    from aurora_flow import api

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(api, "run", interrupted)
    pipe = tmp_path / "p.yaml"
    pipe.write_text(BASE)
    assert cli.main(["run", str(pipe), "--out", str(tmp_path / "out")]) == 130
    err = capsys.readouterr().err
    assert "interrupted;" in err and "re-run the same command to resume" in err and "Traceback" not in err


def test_plan_creates_no_cache_folder_and_a_run_leaves_no_stale_figure(tmp_path: Path):
    from aurora_flow import api

    pipe = tmp_path / "p.yaml"
    pipe.write_text(BASE)
    _, entries = api.plan(pipe, cache_dir=tmp_path / "nowhere")
    assert {e.status for e in entries} == {"new"} and not (tmp_path / "nowhere").exists()
    out = tmp_path / "out"
    out.mkdir()
    (out / "tracking.png").write_bytes(b"a previous run's figure")
    api.run(pipe, out=out, cache_dir=tmp_path / "c")  # BASE has plot: false
    assert not (out / "tracking.png").exists() and (out / "run.json").exists()


def test_progress_has_a_bar_per_stage_naming_the_running_node(monkeypatch):
    from rich.text import Text

    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    progress = cli._progress(quiet=False)
    hook = progress.__enter__()
    try:
        for node in ("system", "evaluation[nominal-1]", "evaluation[mass+20pct]"):
            hook("planned", node, 0, 3)
        hook("cached", "system", 1, 3)
        hook("running", "evaluation[nominal-1]", 1, 3)
        tasks = {cli.stage_of(Text.from_markup(t.description).plain.split()[0]): t for t in progress._bar.tasks}
        assert tasks["system"].total == 1 and tasks["system"].finished
        evaluation = tasks["evaluation"]
        assert evaluation.total == 2 and evaluation.completed == 0 and evaluation.started
        assert "running evaluation[nominal-1]" in Text.from_markup(evaluation.description).plain
        hook("executed", "evaluation[nominal-1]", 2, 3)
        assert evaluation.completed == 1 and "running" not in Text.from_markup(evaluation.description).plain
    finally:
        progress.__exit__(None, None, None)


def test_plan_columns_stay_aligned_for_long_node_ids(tmp_path: Path, capsys):
    pipe = tmp_path / "p.yaml"
    pipe.write_text(BASE.replace("name: nominal", "name: a-scenario-name-longer-than-the-old-column"))
    assert cli.main(["plan", str(pipe), "--cache-dir", str(tmp_path / "c")]) == cli.EXIT_OK
    lines = capsys.readouterr().out.splitlines()
    assert any("a-scenario-name-longer-than-the-old-column" in line for line in lines)
    columns = {line.index(" new") for line in lines}  # the status column starts at one offset
    assert len(columns) == 1


def test_plugins_params_lists_types_defaults_and_descriptions(capsys):
    assert cli.main(["plugins", "--params", "heat2d"]) == cli.EXIT_OK
    out = capsys.readouterr().out
    assert out.startswith("system heat2d:")
    row = next(line for line in out.splitlines() if line.strip().startswith("n "))
    assert row.split()[:3] == ["n", "int", "50"] and "interior grid points" in row
    assert cli.main(["plugins", "--params", "matrix_file", "--json"]) == cli.EXIT_OK
    (found,) = json.loads(capsys.readouterr().out)
    path = next(f for f in found["fields"] if f["name"] == "path")
    assert path["required"] and found["schema"]["required"] == ["path"]
    assert cli.main(["plugins", "--params", "lqrr"]) == cli.EXIT_USAGE
    assert "unknown plugin 'lqrr'; did you mean 'lqr'?" in capsys.readouterr().err
