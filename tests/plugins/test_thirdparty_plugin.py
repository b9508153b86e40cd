"""End to end through the entry-point path: a separately packaged plugin distribution.

``tests/thirdparty/aurora_flow_example_plugin`` is built and installed with
``pip install --no-deps --no-build-isolation --target <tmp>`` (the venv is not touched);
``aurora`` then runs in a subprocess with ``PYTHONPATH=<tmp>``, lists the plugins with their
distribution, and runs a pipeline that uses them (``excitation: auto`` resolves to the ROM
plugin's ``preferred_excitation``, the third-party ``chirp``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from aurora_flow import testing

SOURCE = Path(__file__).resolve().parents[1] / "thirdparty" / "aurora_flow_example_plugin"
DIST = "aurora-flow-example-plugin"

sys.path.insert(0, str(SOURCE))
try:
    import aurora_flow_example_plugin as example
finally:
    sys.path.remove(str(SOURCE))


@testing.parametrize_with_checks([example.Chirp(), example.RandomOrtho(), example.Duffing()])
def test_example_plugins_meet_the_contract(plugin, check):
    check(plugin)


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """The example distribution installed into a fresh --target directory."""
    root = tmp_path_factory.mktemp("thirdparty")
    src, target = root / "src", root / "site"
    shutil.copytree(SOURCE, src, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--no-index", "-q",
         "--target", str(target), str(src)],
        capture_output=True, text=True, timeout=180,
    )
    if proc.returncode != 0 and "No module named" in proc.stderr and ("setuptools" in proc.stderr or "wheel" in proc.stderr):
        pytest.skip(f"building the example plugin needs setuptools and wheel in this environment: {proc.stderr[-300:]}")
    assert proc.returncode == 0, proc.stderr
    assert any(target.glob("aurora_flow_example_plugin-*.dist-info/entry_points.txt"))
    return target


def _aurora(args: list[str], site: Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(site), OMP_NUM_THREADS="1", AURORA_CACHE_DIR=str(cwd / "cache"))
    return subprocess.run([sys.executable, "-m", "aurora_flow.cli", *args], capture_output=True, text=True,
                          env=env, cwd=cwd, timeout=300)


def test_installed_plugin_is_listed_with_its_distribution(installed, tmp_path):
    proc = _aurora(["plugins", "--json"], installed, tmp_path)
    assert proc.returncode == 0, proc.stderr
    rows = {(r["kind"], r["name"]): r for r in json.loads(proc.stdout)}
    for key in (("excitation", "chirp"), ("rom_method", "random_ortho"), ("system", "duffing_chain")):
        assert rows[key]["distribution"] == DIST
        assert rows[key]["distribution_version"] == "0.2.0"
        assert rows[key]["module"] == "aurora_flow_example_plugin"
    assert rows[("rom_method", "pod_galerkin")]["distribution"] == "aurora-flow"


def test_installed_plugin_runs_in_a_pipeline(installed, tmp_path):
    pipe = tmp_path / "thirdparty.yaml"
    pipe.write_text(testing.small_pipeline_yaml("thirdparty", rom="random_ortho", rom_params="{order: 4, seed: 3}"))
    proc = _aurora(["run", str(pipe), "--out", str(tmp_path / "out"), "--quiet"], installed, tmp_path)
    assert proc.returncode == 0, proc.stderr
    record = json.loads((tmp_path / "out" / "run.json").read_text())
    assert record["status"] == "ok"
    assert [d["choice"] for d in record["decisions"]] == ["chirp"]
    assert record["data"]["excitation"] == "chirp"
    assert record["rom"]["method"] == "random_ortho" and record["rom"]["order"] == 4
    nodes = {n["id"]: n for n in record["nodes"]}
    assert nodes["rom"]["plugin"] == "random_ortho" and nodes["rom"]["cache_key"].split("/")[3] == "random_ortho@0.2.0"
    assert len(record["evaluation"]["scenarios"]) == 3


def test_without_the_distribution_the_plugin_is_unknown(tmp_path):
    pipe = tmp_path / "thirdparty.yaml"
    pipe.write_text(testing.small_pipeline_yaml("thirdparty", rom="random_ortho", rom_params="{order: 4}"))
    proc = _aurora(["validate", str(pipe)], tmp_path / "empty", tmp_path)
    assert proc.returncode == 2
    assert f"{pipe}:10:11: rom.plugin: unknown rom_method plugin 'random_ortho'" in proc.stderr


def test_a_third_party_nonlinear_system_runs_with_pod_deim_and_nmpc(installed, tmp_path):
    pytest.importorskip("casadi")
    pipe = tmp_path / "duffing.yaml"
    pipe.write_text("""name: duffing
system: {plugin: duffing_chain, params: {masses: 4}}
data: {excitation: {plugin: multisine}, amplitude: 0.5, validation_experiments: 3, duration: 40.0}
rom: {plugin: pod_deim, params: {order: 6, deim_order: 4}}
control: {plugin: nonlinear_mpc, params: {horizon: 15, rho: 0.1}}
evaluation:
  duration: 30.0
  plot: false
  reference: {kind: step, amplitude: 0.3, start: 1.0}
  scenarios: [{name: nominal}, {name: harder, perturbation: {hardening: 1.2}}]
""")
    proc = _aurora(["run", str(pipe), "--out", str(tmp_path / "out"), "--quiet"], installed, tmp_path)
    record = json.loads((tmp_path / "out" / "run.json").read_text())
    assert proc.returncode == (3 if record["verdict"]["failed_checks"] else 0), proc.stderr  # 3: failed checks
    assert record["status"] == "ok" and record["system"]["linear"] is False
    assert {c["name"] for c in record["rom"]["validation"]} >= {"nrmse", "linearization_error"}
    assert all(s["stable"] for s in record["evaluation"]["scenarios"])
