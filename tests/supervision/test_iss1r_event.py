"""The shipped ISS 1R C2 event (`pipelines/iss1r_mass_event.yaml`): the mass changes at 250 s,
after τ was set, on AURORA's ISS 1R design. +20 % stays below τ (no response); doubling the mass
crosses it and is diagnosed C2 (parametric drift) and answered with an RLS update."""

from __future__ import annotations

from pathlib import Path

import pytest

from aurora_flow import api

PIPELINE = Path(__file__).resolve().parents[2] / "pipelines" / "iss1r_mass_event.yaml"


@pytest.mark.slow
def test_mass_event_crosses_tau_only_when_doubled(benchmark_dir, tmp_path):
    out = api.run(PIPELINE, out=tmp_path, cache_dir=tmp_path / "cache")
    assert out.ok
    runs = {sc["name"]: sc for sc in out.result["evaluation"]["scenarios"]}
    for sc in runs.values():
        assert sc["supervision"]["tau_set_at"] < sc["change"]["at"] == 250.0
    for name in ("mass+20pct-step", "mass+20pct-ramp"):
        assert runs[name]["change"]["peak_e_bar_over_tau"] < 1.0
        assert runs[name]["supervision"]["events"] == []
    doubled = runs["mass-x2-step"]
    assert doubled["change"]["peak_e_bar_over_tau"] > 1.0
    first = next(e for e in doubled["supervision"]["events"] if e["response"] not in ("busy", "escalate"))
    assert (first["diagnosis"], first["response"]) == ("C2", "rls_update")
    assert first["step"] * 0.005 > 250.0
    assert (tmp_path / "supervision.png").stat().st_size > 10_000
