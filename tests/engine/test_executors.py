"""serial, process and dask executors give identical results on the demo's scenario grid."""

from __future__ import annotations

from pathlib import Path

import pytest

from aurora_flow import api
from aurora_flow.testing import small_pipeline_yaml


def _signature(outcome: api.RunOutcome) -> tuple:
    record = outcome.result
    scenarios = {s["name"]: s["j_track"] for s in record["evaluation"]["scenarios"]}
    prints = {n["id"]: n["fingerprint"] for n in record["nodes"]}
    return scenarios, prints


@pytest.fixture(scope="module")
def grid(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("executors") / "grid.yaml"
    path.write_text(small_pipeline_yaml("grid", n=10))
    return path


@pytest.fixture(scope="module")
def serial(grid: Path) -> tuple:
    outcome = api.run(grid, no_cache=True, executor="serial")
    assert outcome.ok
    return _signature(outcome)


@pytest.mark.parametrize("executor", ["process", pytest.param("dask", marks=pytest.mark.slow)])  # LocalCluster: ~10-30 s
def test_parallel_executors_match_serial(grid: Path, serial: tuple, executor: str):
    if executor == "dask":
        pytest.importorskip("distributed")
    outcome = api.run(grid, no_cache=True, executor=executor)
    assert outcome.ok and outcome.result["executor"] == executor
    scenarios, prints = _signature(outcome)
    assert prints == serial[1]
    assert scenarios.keys() == serial[0].keys()
    for name, value in scenarios.items():
        assert value == pytest.approx(serial[0][name], rel=1e-10, abs=0.0), name
    assert {n.status for n in outcome.nodes.values()} == {"executed"}


def test_executor_from_the_pipeline_and_cache_across_executors(grid: Path, tmp_path: Path, serial: tuple):
    pipe = tmp_path / "p.yaml"
    pipe.write_text(small_pipeline_yaml("grid", n=10, executor="process"))
    first = api.run(pipe, cache_dir=tmp_path / "cache")
    assert first.result["executor"] == "process" and _signature(first)[1] == serial[1]
    # the same nodes run by another executor are cache hits (executors are not part of fingerprints)
    second = api.run(pipe, cache_dir=tmp_path / "cache", executor="serial")
    assert {n.status for n in second.nodes.values()} == {"cached"}


def _blas_threads(_: object) -> int:
    from threadpoolctl import threadpool_info

    return max(pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas")


def test_process_workers_share_the_cores(monkeypatch: pytest.MonkeyPatch):
    """Each worker's BLAS pool gets ⌊CPUs / workers⌋ threads, not one per core (two workers'
    spinning OpenBLAS threads slowed an NMPC's per-sample QP about tenfold on two cores)."""
    import os

    from aurora_flow.executors import THREAD_VARIABLES, PoolParams, ProcessExecutor

    for var in THREAD_VARIABLES:  # the suite's conftest sets 1
        monkeypatch.delenv(var, raising=False)

    workers = 2
    counts = [n for _, n in ProcessExecutor().run_tasks(_blas_threads, [None] * workers, PoolParams(workers=workers))]
    assert counts == [max(1, (os.cpu_count() or 1) // workers)] * workers
