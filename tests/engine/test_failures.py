"""Failures are data: a failing node is ``failed`` with its error, descendants ``skipped``,
exit code 1, and nothing of theirs enters the cache."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import ClassVar

import pytest

from aurora_flow import api, registry
from aurora_flow.cache import ResultCache
from aurora_flow.contracts import ControllerPlugin, NoParams, PluginParams
from aurora_flow.hookspecs import hookimpl
from aurora_flow.testing import small_pipeline_yaml

EVALUATIONS = ["evaluation[nominal]", "evaluation[conductivity-20pct]", "evaluation[conductivity+20pct]"]


class ExplodingController(ControllerPlugin):
    name: ClassVar[str] = "exploding_test_controller"
    version: ClassVar[str] = "0.0.1"
    Params: ClassVar[type[PluginParams]] = NoParams

    def design(self, rom, data, system, params):
        raise RuntimeError("synthesis blew up on purpose")


class _TestPlugins:
    @hookimpl
    def aurora_controllers(self):
        return [ExplodingController()]


@pytest.fixture
def exploding_registry():
    """The process-wide registry with the test-only controller; restored afterwards."""
    reg = registry.default_registry()
    reg.register_module(_TestPlugins(), distribution="aurora-flow-tests")
    yield reg
    registry.default_registry.cache_clear()


def _cached(cache_dir: Path) -> set[str]:
    with ResultCache(cache_dir) as cache:
        return set(cache.info().nodes)


def test_raising_plugin_fails_its_node_and_skips_descendants(exploding_registry, tmp_path: Path):
    pipe = tmp_path / "p.yaml"
    pipe.write_text(small_pipeline_yaml("exploding", n=8, controller="exploding_test_controller"))
    events: list[tuple[str, str, int, int]] = []
    outcome = api.run(pipe, cache_dir=tmp_path / "cache", out=tmp_path / "out",
                      progress=lambda *event: events.append(event))
    assert not outcome.ok
    total = len(outcome.nodes)
    ends = [e for e in events if e[0] not in ("planned", "running")]  # one per node, counted as it ends
    assert [e[2:] for e in ends] == [(k, total) for k in range(1, total + 1)]
    assert {e[1] for e in ends if e[0] == "skipped"} == set(EVALUATIONS)
    record = json.loads((tmp_path / "out" / "run.json").read_text())
    assert record["status"] == "failed"
    nodes = {n["id"]: n for n in record["nodes"]}
    assert nodes["control"]["status"] == "failed"
    assert "RuntimeError: synthesis blew up on purpose" in nodes["control"]["error"]
    for node_id in EVALUATIONS:
        assert nodes[node_id]["status"] == "skipped" and "upstream" in nodes[node_id]["error"]
    assert record["control"] is None and record["evaluation"]["scenarios"] == []
    assert _cached(tmp_path / "cache") == {"system", "data", "rom"}


def test_failed_checks_exit_1_and_are_reported(tmp_path: Path):
    pipe = tmp_path / "p.yaml"
    text = small_pipeline_yaml("enforced", n=8).replace(
        "  validation: {enforce: false}", "  validation: {enforce: true, l2_error_max: 1.0e-12}")
    pipe.write_text(text)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-m", "aurora_flow.cli", "--quiet", "run", str(pipe), "--out",
                           str(tmp_path / "out"), "--cache-dir", str(tmp_path / "cache")],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 1, proc.stderr
    assert "error: node rom failed: rom: pod_galerkin ROM of order" in proc.stderr
    assert "Traceback" not in proc.stderr
    record = json.loads((tmp_path / "out" / "run.json").read_text())
    nodes = {n["id"]: n for n in record["nodes"]}
    assert nodes["rom"]["status"] == "failed"
    assert any(c["name"] == "l2_error" and not c["passed"] for c in nodes["rom"]["failed_checks"])
    assert {nodes[i]["status"] for i in ["control", *EVALUATIONS]} == {"skipped"}
    assert _cached(tmp_path / "cache") == {"system", "data"}
    # the failure is not cached: relaxing the threshold recomputes rom and runs through
    pipe.write_text(text.replace("enforce: true, l2_error_max: 1.0e-12", "enforce: false"))
    again = api.run(pipe, cache_dir=tmp_path / "cache")
    assert again.ok and again.nodes["rom"].status == "executed" and again.nodes["data"].status == "cached"
