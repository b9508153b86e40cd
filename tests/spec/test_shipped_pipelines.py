"""Every pipeline the repository ships validates, with or without the benchmark data beside it
(validation reads no matrix it would have to download: a missing file is a note)."""

from __future__ import annotations

from pathlib import Path

import pytest

from aurora_flow import api

SHIPPED = sorted((Path(__file__).resolve().parents[2] / "pipelines").rglob("*.yaml"))


def test_the_repository_ships_pipelines():
    names = {p.stem for p in SHIPPED}
    assert {"demo", "iss1r", "iss1r_mass_event", "panda", "quadrotor", "tiago"} <= names, sorted(names)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(p.parents[1] if p.parent.name == "expert" else p.parent)))
def test_shipped_pipeline_validates(path, monkeypatch, tmp_path):
    monkeypatch.setenv("AURORA_DATA_DIR", str(tmp_path))  # no data: the network is not touched either
    pipeline = api.validate(path)
    assert pipeline.spec.name
