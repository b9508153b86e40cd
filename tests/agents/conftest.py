import pytest


@pytest.fixture
def benchmark_data_or_none(request):
    """The benchmark directory when present (some system plugins need it), else None."""
    try:
        return str(request.getfixturevalue("benchmark_dir"))
    except pytest.skip.Exception:
        return None
