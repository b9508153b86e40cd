import os
import shutil

import pytest

from aurora_flow.sandbox import isolation


def _bwrap_problem() -> str:
    exe = isolation.bwrap_path()
    return "bwrap not found (Debian package 'bubblewrap')" if exe is None else isolation._probe(exe)


@pytest.fixture
def bwrap():
    """Skip (outside CI) or fail (in CI, where .ci/run installs it) when bubblewrap cannot run."""
    problem = _bwrap_problem()
    if problem:
        if os.environ.get("CI"):
            pytest.fail(f"CI must run the sandbox under bubblewrap: {problem}")
        pytest.skip(f"bubblewrap cannot run here: {problem}")
    return shutil.which("bwrap")
