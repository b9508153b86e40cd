"""The DAG engine on whole pipelines: cold vs cached runs, ``--rerun``, ``plan`` causes,
killed runs resuming and concurrent runs sharing one cache directory.

A small variant of ``pipelines/demo.yaml`` (:func:`aurora_flow.testing.small_pipeline_yaml`)
keeps these fast; the full demo's cold/cached pair is marked ``slow``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from aurora_flow import api
from aurora_flow.cache import ResultCache
from aurora_flow.testing import small_pipeline_yaml

REPO = Path(__file__).resolve().parents[2]
EVALUATIONS = ["evaluation[nominal]", "evaluation[conductivity-20pct]", "evaluation[conductivity+20pct]"]
ALL_NODES = ["system", "data", "rom", "control", *EVALUATIONS]


def _statuses(outcome: api.RunOutcome) -> dict[str, str]:
    return {node_id: node.status for node_id, node in outcome.nodes.items()}


def _env(**extra: str) -> dict[str, str]:
    return dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1", **extra)


def _cli(*args: str, **popen: object) -> list[str]:
    return [sys.executable, "-m", "aurora_flow.cli", *args]


@pytest.fixture
def pipe(tmp_path: Path) -> Path:
    path = tmp_path / "small.yaml"
    path.write_text(small_pipeline_yaml("small-demo", n=14, data_duration=15.0, eval_duration=15.0))
    return path


def test_cold_then_cached_run(pipe: Path, tmp_path: Path):
    cache = tmp_path / "cache"
    cold = api.run(pipe, cache_dir=cache, out=tmp_path / "out1")
    assert cold.ok and set(_statuses(cold).values()) == {"executed"}
    warm = api.run(pipe, cache_dir=cache, out=tmp_path / "out2")
    assert _statuses(warm) == dict.fromkeys(ALL_NODES, "cached")
    assert sum(n.seconds for n in warm.nodes.values()) < sum(n.seconds for n in cold.nodes.values())
    one = json.loads((tmp_path / "out1" / "run.json").read_text())
    two = json.loads((tmp_path / "out2" / "run.json").read_text())
    assert one["evaluation"]["scenarios"] == two["evaluation"]["scenarios"]
    assert [n["fingerprint"] for n in one["nodes"]] == [n["fingerprint"] for n in two["nodes"]]
    # a cached node keeps the seconds it took when it was computed: a design's cost survives the cache
    for node_id in ALL_NODES:
        assert warm.nodes[node_id].computed_seconds == pytest.approx(cold.nodes[node_id].seconds)
        assert cold.nodes[node_id].computed_seconds is None
    assert [n.get("computed_seconds") for n in two["nodes"]] == pytest.approx([n["seconds"] for n in one["nodes"]],
                                                                             abs=1e-6)
    assert api.design_seconds(warm.nodes) == pytest.approx(api.design_seconds(cold.nodes), abs=1e-3)
    assert api.node_tally(warm.nodes.values()) == {"executed": 0, "cached": len(ALL_NODES), "failed": 0,
                                                   "skipped": 0}


def test_rerun_control_with_an_unchanged_artifact_cuts_off_the_evaluations(pipe: Path, tmp_path: Path):
    cache = tmp_path / "cache"
    first = api.run(pipe, cache_dir=cache)
    again = api.run(pipe, cache_dir=cache, rerun=["control"])
    statuses = _statuses(again)
    assert {k for k, v in statuses.items() if v == "executed"} == {"control"}
    assert {k for k, v in statuses.items() if v == "cached"} == {"system", "data", "rom", *EVALUATIONS}
    cut = {n["id"] for n in again.result["nodes"] if n.get("early_cutoff")}
    assert cut == set(EVALUATIONS)  # run.json says why they were not recomputed
    assert again.result["evaluation"] == first.result["evaluation"]  # deterministic recomputation


def test_rerun_whose_artifact_changed_re_executes_the_dependents(pipe: Path, tmp_path: Path):
    from aurora_flow.graph import fingerprints
    from aurora_flow.stages.central import assemble

    cache = tmp_path / "cache"
    api.run(pipe, cache_dir=cache)
    pipeline = api.validate(pipe)
    fp = fingerprints(assemble(pipeline).graph)["control"]
    with ResultCache(cache) as store:  # a stale control artifact under the same key
        output = store.get(fp)
        store.put(fp, type(output)(output.artifact, {**output.report, "stale": True}), 0.0)
    again = api.run(pipe, cache_dir=cache, rerun=["control"])
    statuses = _statuses(again)
    assert {k for k, v in statuses.items() if v == "executed"} == {"control", *EVALUATIONS}
    assert not any(n.get("early_cutoff") for n in again.result["nodes"])


def test_rerun_of_an_unknown_stage_is_a_usage_error_before_any_work(pipe: Path, tmp_path: Path):
    with pytest.raises(KeyError, match="no stage or node named 'bogus'"):
        api.run(pipe, cache_dir=tmp_path / "cache", out=tmp_path / "out", rerun=["bogus"])
    assert not (tmp_path / "cache").exists() and not (tmp_path / "out").exists()


def test_plan_reports_params_and_upstream_causes(pipe: Path, tmp_path: Path):
    cache = tmp_path / "cache"
    api.run(pipe, cache_dir=cache)
    changed = tmp_path / "changed.yaml"
    changed.write_text(pipe.read_text().replace("{energy: 0.995}", "{energy: 0.995, order: 3}"))
    proc = subprocess.run(_cli("plan", str(changed), "--json", "--cache-dir", str(cache)),
                          capture_output=True, text=True, env=_env(), timeout=120)
    assert proc.returncode == 0, proc.stderr
    plan = {n["id"]: n for n in json.loads(proc.stdout)["nodes"]}
    assert plan["system"]["status"] == plan["data"]["status"] == "cached"
    assert plan["rom"]["status"] == "stale" and plan["rom"]["cause"] == ["params"]
    for node_id in ["control", *EVALUATIONS]:
        assert plan[node_id]["status"] == "stale" and plan[node_id]["cause"] == ["upstream"], node_id
    assert plan["control"]["upstream"] == ["data", "rom", "system"]
    # the unchanged pipeline is fully cached; a fresh cache knows nothing
    _, entries = api.plan(pipe, cache_dir=cache)
    assert {e.status for e in entries} == {"cached"}
    record = entries[0].to_dict()  # what `plan --json` prints per node
    assert set(record) == {"id", "stage", "plugin", "fingerprint", "cache_key", "status", "cause", "upstream"}
    assert (record["cache_key"], record["fingerprint"]) == (entries[0].fingerprint.key, entries[0].fingerprint.digest)
    _, entries = api.plan(changed, cache_dir=tmp_path / "fresh")
    assert {e.status for e in entries} == {"new"}


def test_plan_reports_a_code_change_of_a_stage_module(pipe: Path, tmp_path: Path):
    """A copy of the engine package ahead on PYTHONPATH: unchanged, every node is cached (the
    code hash reads the source, not its path); with one statement added to the ROM stage's
    module, the ROM node is stale for "code" and its dependents for "upstream"."""
    import shutil

    import aurora_flow

    cache = tmp_path / "cache"
    api.run(pipe, cache_dir=cache)
    site = tmp_path / "site"
    shutil.copytree(Path(aurora_flow.__file__).parent, site / "aurora_flow",
                    ignore=shutil.ignore_patterns("__pycache__"))

    def plan() -> dict[str, dict]:
        proc = subprocess.run(_cli("plan", str(pipe), "--json", "--cache-dir", str(cache)), capture_output=True,
                              text=True, env=_env(PYTHONPATH=str(site)), cwd=tmp_path, timeout=120)
        assert proc.returncode == 0, proc.stderr
        return {n["id"]: n for n in json.loads(proc.stdout)["nodes"]}

    assert {n["status"] for n in plan().values()} == {"cached"}
    rom_stage = site / "aurora_flow" / "stages" / "rom.py"
    rom_stage.write_text(rom_stage.read_text() + "\n_EDITED = True\n")
    entries = plan()
    assert entries["system"]["status"] == entries["data"]["status"] == "cached"
    assert entries["rom"]["status"] == "stale" and entries["rom"]["cause"] == ["code"]
    for node_id in ["control", *EVALUATIONS]:
        assert entries[node_id]["cause"] == ["upstream"], node_id


def test_concurrent_runs_share_one_cache(tmp_path: Path):
    pipe = tmp_path / "p.yaml"
    pipe.write_text(small_pipeline_yaml("concurrent", n=12))
    cache = tmp_path / "cache"
    procs = [subprocess.Popen(_cli("--quiet", "run", str(pipe), "--out", str(tmp_path / f"out{i}"), "--cache-dir",
                                   str(cache)), env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i in range(2)]
    results = [p.communicate(timeout=180) for p in procs]
    for proc, (_, err) in zip(procs, results):
        assert proc.returncode == 0, err
    records = [json.loads((tmp_path / f"out{i}" / "run.json").read_text()) for i in range(2)]
    assert records[0]["evaluation"]["scenarios"] == records[1]["evaluation"]["scenarios"]
    assert _statuses(api.run(pipe, cache_dir=cache)) == dict.fromkeys(ALL_NODES, "cached")


def _cached_nodes(cache_dir: Path) -> set[str]:
    if not (cache_dir / "cache.db").exists():
        return set()
    with ResultCache(cache_dir) as cache:
        return set(cache.info().nodes)


def test_killed_run_resumes_from_completed_nodes(tmp_path: Path):
    pipe = tmp_path / "p.yaml"
    # evaluation long enough that the run is still busy after the data node is stored
    pipe.write_text(small_pipeline_yaml("killed", n=16, data_duration=15.0, eval_duration=300.0))
    cache = tmp_path / "cache"
    proc = subprocess.Popen(_cli("--quiet", "run", str(pipe), "--out", str(tmp_path / "out"), "--cache-dir", str(cache)),
                            env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    try:
        while "data" not in _cached_nodes(cache):
            assert proc.poll() is None, "the run ended before its data node was cached"
            assert time.monotonic() < deadline, "timed out waiting for the data node"
            time.sleep(0.05)
    finally:
        proc.kill()
        proc.wait(timeout=30)
    if proc.returncode == 0:
        pytest.skip("the run finished before it could be killed")
    assert not (tmp_path / "out" / "run.json").exists()
    done = _cached_nodes(cache)
    assert {"system", "data"} <= done and not set(EVALUATIONS) <= done
    resumed = api.run(pipe, cache_dir=cache)
    assert resumed.ok
    statuses = _statuses(resumed)
    assert {k for k, v in statuses.items() if v == "cached"} == done
    assert {k for k, v in statuses.items() if v == "executed"} == set(ALL_NODES) - done


@pytest.mark.slow
def test_full_demo_cold_then_cached(tmp_path: Path):
    demo = REPO / "pipelines" / "demo.yaml"
    cache = tmp_path / "cache"
    timings = []
    for out in ("cold", "warm"):
        start = time.perf_counter()
        proc = subprocess.run(_cli("run", str(demo), "--out", str(tmp_path / out), "--cache-dir", str(cache), "--json"),
                              capture_output=True, text=True, env=_env(), timeout=600)
        timings.append(time.perf_counter() - start)
        assert proc.returncode == 0, proc.stderr
        record = json.loads(proc.stdout)
        expected = "executed" if out == "cold" else "cached"
        assert {n["status"] for n in record["nodes"]} == {expected}
    assert timings[1] < timings[0]


def test_progress_names_each_node_when_it_starts_and_when_it_ends(pipe: Path, tmp_path: Path, capsys):
    events: list[tuple[str, str]] = []
    counts: list[tuple[str, int, int]] = []

    def hook(event: str, node: str, done: int, total: int) -> None:
        events.append((event, node))
        counts.append((event, done, total))

    start = time.perf_counter()
    outcome = api.run(pipe, cache_dir=tmp_path / "cache", progress=hook)
    wall = time.perf_counter() - start
    planned = [node for event, node in events if event == "planned"]
    assert sorted(planned) == sorted(ALL_NODES) and events[:len(planned)] == [("planned", n) for n in planned]
    for node in ALL_NODES:
        assert events.index(("running", node)) < events.index(("executed", node))
    # "planned" counts nothing done yet; each node's end counts one more, out of all of them
    assert all(c[1:] == (0, len(ALL_NODES)) for c in counts if c[0] == "planned")
    assert [c[1:] for c in counts if c[0] == "executed"] == [(k, len(ALL_NODES)) for k in range(1, len(ALL_NODES) + 1)]
    assert all(0.0 < n.seconds < wall for n in outcome.nodes.values())  # each node's own time
    api.run(pipe, cache_dir=tmp_path / "cache", progress=True)  # the Python API's own printer
    err = capsys.readouterr().err
    assert "[1/7] system: cached" in err and "evaluation[nominal]: cached" in err and "planned" not in err


def test_an_unknown_rerun_target_is_named_with_the_closest_stage_or_node():
    """``--rerun`` of a name that is no stage and no node fails before any work, and the message
    suggests the closest name, saying for which target when several are unknown."""
    from aurora_flow.graph import UnknownNodeError

    stages, nodes = ["control", "data", "rom"], ["control", "data", "evaluation[a]", "rom"]
    assert str(UnknownNodeError(["contrl"], stages, nodes)) == (
        "no stage or node named 'contrl'; did you mean 'control'? (stages: control, data, rom)")
    assert str(UnknownNodeError(["contrl", "rmo", "zzz"], stages, nodes)) == (
        "no stage or node named 'contrl', 'rmo', 'zzz'; did you mean 'control' for 'contrl', 'rom' for 'rmo'? "
        "(stages: control, data, rom)")
