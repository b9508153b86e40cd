"""``aurora bench``: the report has every table of the paper with the paper's column, every
number names its command, and a second bench is served from the cache.

The benchmarks' pipeline files are replaced by the suite's small supervised heat plate (under
the Building's key, with a mid-run change), so the real commands run in seconds; the bench on
the real Building is the slow case at the end."""

from __future__ import annotations

import json
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest
import yaml

sys.path.insert(0, str(Path(__file__).parents[1] / "supervision"))
from test_runtime import PIPELINE  # noqa: E402

from aurora_flow.algorithms.metrics import bootstrap_ci  # noqa: E402
from aurora_flow.bench import catalog, claims, tables  # noqa: E402
from aurora_flow.bench.run import bench  # noqa: E402
from aurora_flow.cli import main  # noqa: E402


class _Tables(HTMLParser):
    """Each <table id=…>'s header cells and body cells as text."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, dict[str, list]] = {}
        self._current: str | None = None
        self._in: str | None = None
        self._text: list[str] = []

    def handle_starttag(self, tag, attrs):
        if tag == "table":
            self._current = dict(attrs).get("id") or f"anonymous{len(self.tables)}"
            self.tables[self._current] = {"head": [], "cells": []}
        elif tag in ("th", "td") and self._current:
            self._in, self._text = tag, []

    def handle_endtag(self, tag):
        if tag in ("th", "td") and self._in == tag and self._current:
            self.tables[self._current]["head" if tag == "th" else "cells"].append("".join(self._text).strip())
            self._in = None
        elif tag == "table":
            self._current = None

    def handle_data(self, data):
        if self._in:
            self._text.append(data)


def results_of(base: Path) -> dict:
    return json.loads((base / "first" / "results.json").read_text(encoding="utf-8"))


def _pipelines(root: Path) -> Path:
    """A pipelines directory whose 'building' is the small heat plate, expert and design alike."""
    spec = PIPELINE | {"evaluation": PIPELINE["evaluation"] | {"scenarios": [
        {"name": "nominal"}, {"name": "conductivity+20pct", "perturbation": {"conductivity": 1.2}}]}}
    (root / "expert").mkdir(parents=True)
    for path in (root / "building.yaml", root / "expert" / "building.yaml"):
        path.write_text(yaml.safe_dump(spec), encoding="utf-8")
    return root


@pytest.fixture(scope="module")
def benched(tmp_path_factory):
    base = tmp_path_factory.mktemp("bench")
    pipelines = _pipelines(base / "pipelines")
    options = {"systems": "building", "quick": True, "pipelines": pipelines, "cache_dir": str(base / "cache"),
               "executor": "serial"}  # the small plant's runs cost less than starting worker processes
    first = bench(base / "first", **options)
    second = bench(base / "second", **options)
    return base, first, second


def test_report_has_every_table_with_the_papers_column(benched):
    base, first, _ = benched
    parser = _Tables()
    parser.feed((base / "first" / "report.html").read_text(encoding="utf-8"))
    for table_id in tables.TABLES:
        assert table_id in parser.tables, f"table {table_id} missing from report.html"
        head = parser.tables[table_id]["head"]
        assert any(h.endswith("(paper)") for h in head), (table_id, head)
    # the paper's numbers are in the paper's columns, beside ours
    j = parser.tables["j_track"]
    assert j["head"][:3] == ["System", "Expert", "Expert (paper)"]
    assert j["cells"][2].startswith(str(claims.J_TRACK["building"]["expert"]))
    routing = parser.tables["routing"]
    assert routing["cells"][routing["head"].index("Overall (paper)")].startswith(
        str(claims.ROUTING["building"]["overall"]))
    ablation = results_of(base)["tables"]["ablation"]["rows"]
    no_routing = next(r for r in ablation if r["variant"].startswith("B:"))["building"]
    assert isinstance(no_routing["ours"], float) and no_routing["paper"] == claims.ABLATION["no_routing"]["building"]
    systems = parser.tables["systems"]
    assert sum(c in {b.label for b in catalog.BENCHMARKS} for c in systems["cells"]) == len(claims.SYSTEMS)
    assert not [m for m in first["measurements"] if m["error"]], first["measurements"]


def test_every_number_names_the_command_that_produced_it(benched):
    base, first, _ = benched
    results = json.loads((base / "first" / "results.json").read_text(encoding="utf-8"))
    assert set(results["tables"]) == set(tables.TABLES)
    for table_id, tab in results["tables"].items():
        assert tab["commands"], table_id
    commands = {m["name"]: m["command"] for m in results["measurements"]}
    assert commands["compare-building"].startswith("aurora compare ")
    assert commands["faults-building"].startswith("aurora faults ") and "--seeds 1 --magnitudes 1" in \
        commands["faults-building"]
    # J_track is compare's mean, with the interval over the scenarios
    compare = json.loads((base / "first" / "measurements" / "compare-building.json").read_text())["result"]
    cell = results["tables"]["j_track"]["rows"][0]["aurora"]
    assert cell["ours"] == pytest.approx(compare["mean"]["aurora"]["all"])
    values = [row["aurora"]["j_track"] for row in compare["scenarios"]]
    assert cell["ci"] == pytest.approx(list(bootstrap_ci(values)))
    assert cell["diff"] == pytest.approx((cell["ours"] - cell["paper"]) / cell["paper"])
    assert (base / "first" / "figures" / "j_track.png").stat().st_size > 1000
    # the agent's design went through its design loop, and its final design is what was compared
    agent = json.loads((base / "first" / "measurements" / "agent-building-rule_based.json").read_text())["result"]
    loop = agent["agent"]["design_loop"]
    assert loop["iterations"] >= 1 and loop["j0"] >= loop["j_final"]
    run_dir = base / "first" / "runs" / "agent-building-rule_based"
    assert (run_dir / "design-loop" / "design.yaml").exists()
    assert "final design of its design loop" in (run_dir / "pipeline.yaml").read_text(encoding="utf-8")
    assert agent["mean"]["none"]["all"] == pytest.approx(loop["j_final"])


def test_a_second_bench_is_served_from_the_cache(benched):
    base, first, second = benched
    assert first["cache"].get("executed", 0) > 0
    assert second["cache"].get("executed", 0) == 0 and second["cache"]["cached"] > 0
    page = (base / "second" / "report.html").read_text(encoding="utf-8")
    assert "0 executed" in page and "100 % reused" in page
    assert second["tables"]["j_track"] == first["tables"]["j_track"]


def test_bootstrap_interval_of_a_mean():
    values = [1.0, 2.0, 3.0, 10.0]
    lo, hi = bootstrap_ci(values)
    assert lo < sum(values) / len(values) < hi
    assert min(values) <= lo and hi <= max(values)
    assert bootstrap_ci(values) == bootstrap_ci(values)  # seeded
    assert bootstrap_ci([4.0]) == (4.0, 4.0)
    wide, narrow = bootstrap_ci(values[:2] * 2), bootstrap_ci(values[:2] * 50)
    assert narrow[1] - narrow[0] < wide[1] - wide[0]
    with pytest.raises(ValueError, match="non-empty"):
        bootstrap_ci([])


def test_unknown_systems_tables_and_a_missing_pipelines_directory_are_refused(tmp_path, capsys):
    with pytest.raises(KeyError, match="unknown benchmark 'nope'"):
        catalog.select("building,nope", quick=False)
    assert [b.key for b in catalog.select(None, quick=True)] == ["building"]
    assert len(catalog.select(None, quick=False)) == 8
    assert main(["bench", "--out", str(tmp_path / "o"), "--tables", "j_track,nope",
                 "--pipelines", str(_pipelines(tmp_path / "p"))]) == 2
    assert "unknown table 'nope'" in capsys.readouterr().err
    assert main(["bench", "--out", str(tmp_path / "o"), "--pipelines", str(tmp_path / "missing")]) == 2
    assert "no pipelines directory" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_quick_bench_on_the_building(benchmark_dir, tmp_path):
    """`aurora bench --quick` as CI runs it: the shipped Building pipelines, every table."""
    repo = Path(__file__).parents[2]
    out = tmp_path / "bench"
    assert main(["bench", "--quick", "--out", str(out), "--pipelines", str(repo / "pipelines"),
                 "--cache-dir", str(tmp_path / "cache")]) == 0
    results = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert results["systems"] == ["building"] and not [m for m in results["measurements"] if m["error"]]
    row = results["tables"]["j_track"]["rows"][0]
    for method, _ in tables.METHODS:
        assert row[method]["stable"] is True and row[method]["ours"] > 0, (method, row[method])
    routing = results["tables"]["routing"]["rows"][0]
    assert routing["C1"]["note"].endswith("valid of 1") and routing["all_trials"] is not None
    assert results["tables"]["cost"]["rows"][0]["speedup"]["ours"] > 0


def test_each_table_plans_only_the_commands_it_needs(tmp_path):
    from aurora_flow.bench import measure

    pipelines = _pipelines(tmp_path / "p")
    settings = measure.Settings.for_run(True, None)

    def names(*wanted):
        return measure.plan(catalog.select("building", True), set(wanted), settings, pipelines, tmp_path, None,
                            None, measure.NodeCounter()).names()

    assert names("j_track") == ["compare-building", "expert-building", "agent-building-rule_based",
                                "responses-building"]
    assert names("adaptation") == ["efficiency-building", "robustness-building"]
    assert names("routing") == names("dwell") == ["faults-building"]
    assert names("ablation") == ["compare-building", "ablation-building"]
    assert names("systems") == []  # built alone, or read from a compare another table asked for
    assert names("cost") == ["compare-building", "agent-building-rule_based", "speedup-building"]
    settings = measure.Settings.for_run(True, None, agents={})  # --backends none
    assert names("cost") == ["compare-building", "speedup-building"]
    assert set(names(*tables.TABLES)) == {n for t in tables.TABLES for n in names(t)}


def test_the_plant_step_speedup_is_left_out_where_the_rom_step_is_below_the_timing_noise():
    from aurora_flow.bench.speedup import _plant_speedup

    assert _plant_speedup(100.0, 50.0, 10.0) == pytest.approx(90.0 / 40.0)
    assert _plant_speedup(100.0, 10.2, 10.0) is None  # 0.2 µs of 10.2: a difference of two timings
    assert _plant_speedup(100.0, 9.8, 10.0) is None


def test_the_systems_table_alone_builds_the_systems_and_records_its_command_line(tmp_path):
    out = tmp_path / "o"
    argv = ["bench", "--tables", "systems", "--out", str(out), "--pipelines", str(_pipelines(tmp_path / "p"))]
    assert main(argv) == 0
    results = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert results["command"] == "aurora " + " ".join(argv) and results["measurements"] == []
    rows = results["tables"]["systems"]["rows"]
    assert [r["system"] for r in rows] == [b.label for b in catalog.BENCHMARKS]
    # the 'building' key's pipeline here is the heat plate: its plugin is what the row reports
    assert rows[1]["N"]["ours"] == 100 and rows[1]["N"]["paper"] == claims.SYSTEMS["building"]["N"]
    assert rows[0]["note"].startswith("not built: SpecError") and "cdplayer.yaml" in rows[0]["note"]
