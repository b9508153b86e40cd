"""Shared pytest fixtures: where the benchmark matrices live, and skip rules."""

from __future__ import annotations

import os
from pathlib import Path

# One BLAS thread per test process: on a 2-core machine, multithreaded BLAS under pytest
# (and its subprocesses, which inherit the environment) oversubscribes the cores and makes
# dense solves several times slower, not faster.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import pytest

_REPO = Path(__file__).resolve().parents[1]


def benchmark_data_dir() -> Path | None:
    """Directory holding the SLICOT/Oberwolfach matrices, or ``None``.

    Looked up in ``AURORA_DATA_DIR`` first, then ``../shared/benchmarks`` beside the
    repository (where CI lays it out). The files are never committed to the project.
    """
    candidates = []
    if os.environ.get("AURORA_DATA_DIR"):
        candidates.append(Path(os.environ["AURORA_DATA_DIR"]))
    candidates.append(_REPO.parent / "shared" / "benchmarks")
    for candidate in candidates:
        if (candidate / "cdplayer.mat").is_file():
            return candidate
    return None


@pytest.fixture(scope="session", autouse=True)
def _benchmark_data_env() -> None:
    """Let pipelines run in tests (and their subprocesses) find the benchmark matrices."""
    found = benchmark_data_dir()
    if found is not None and not os.environ.get("AURORA_DATA_DIR"):
        os.environ["AURORA_DATA_DIR"] = str(found)


@pytest.fixture(scope="session")
def benchmark_dir() -> Path:
    """Benchmark data directory; skips the test with a clear reason when absent."""
    found = benchmark_data_dir()
    if found is None:
        pytest.skip(
            "benchmark matrices not found: set AURORA_DATA_DIR or place ../shared/benchmarks "
            "beside the repository (cdplayer.mat, building.mat, iss1r.mat, iss12a.mat, rail_*/)"
        )
    return found


@pytest.fixture
def bwrap():
    """Skip (outside CI) or fail (in CI, where .ci/run installs it) when bubblewrap cannot run:
    generated code is only ever run under it (or an explicitly accepted weak sandbox)."""
    import shutil

    from aurora_flow.sandbox import isolation

    exe = isolation.bwrap_path()
    problem = "bwrap not found (Debian package 'bubblewrap')" if exe is None else isolation._probe(exe)
    if problem:
        if os.environ.get("CI"):
            pytest.fail(f"CI must run the sandbox under bubblewrap: {problem}")
        pytest.skip(f"bubblewrap cannot run here: {problem}")
    return shutil.which("bwrap")
