import os
import sys
from pathlib import Path

import pytest

# before anything imports litellm (pytest.importorskip does): no price-list download
os.environ.setdefault("LITELLM_LOCAL_MODEL_COST_MAP", "True")

sys.path.insert(0, str(Path(__file__).parent))

FAKE_KEY = "sk-test-FAKEKEY-0123456789abcdef"


@pytest.fixture
def fake_key(monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", FAKE_KEY)
    return FAKE_KEY


@pytest.fixture
def server():
    from fake_openai_server import FakeOpenAIServer

    with FakeOpenAIServer() as srv:
        yield srv
