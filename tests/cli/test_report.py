"""The run report (``report.html``), ``aurora report DIR`` and the figures' rules.

The report is checked for what a reader needs (verdict, every scenario and check, inline
figures, escaped text) and, where Chromium is installed, rendered headless: the page loads
offline and its script runs. CI installs Chromium (``.ci/run``); elsewhere that case skips.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from aurora_flow import cli, report
from aurora_flow.plots import _axis_label, _shown_outputs, zoom_end
from aurora_flow.testing import small_pipeline_yaml

PLOTTED = small_pipeline_yaml("report-test", n=8).replace("plot: false", "plot: true")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from aurora_flow import api

    root = tmp_path_factory.mktemp("report")
    pipe = root / "p.yaml"
    pipe.write_text(PLOTTED)
    api.run(pipe, out=root / "out", cache_dir=root / "cache")
    return root / "out"


def test_a_run_writes_a_self_contained_report(run_dir: Path):
    record = json.loads((run_dir / "run.json").read_text())
    page = (run_dir / "report.html").read_text()
    assert "data:image/png;base64," in page and (run_dir / "tracking.png").exists()
    assert "http://" not in page and "https://" not in page  # nothing is fetched
    for sc in record["evaluation"]["scenarios"]:
        assert f"<td>{sc['name']}</td>" in page
    for stage in ("data", "rom", "control"):
        for check in record[stage].get("checks") or record[stage].get("validation") or record[stage]["verification"]:
            assert f"<td>{check['name']}</td>" in page
    assert ("passed: stable closed loop" in page) == record["verdict"]["passed"]
    for node in record["nodes"]:
        assert f"<td>{node['id']}</td>" in page


def test_report_command_rebuilds_the_page_and_names_a_missing_run(run_dir: Path, tmp_path: Path, capsys):
    (run_dir / "report.html").unlink()
    assert cli.main(["report", str(run_dir)]) == cli.EXIT_OK
    assert (run_dir / "report.html").exists()
    assert cli.main(["report", str(tmp_path)]) == cli.EXIT_USAGE
    assert "no run.json" in capsys.readouterr().err and not (tmp_path / "report.html").exists()


def test_text_from_the_run_is_escaped(run_dir: Path):
    record = json.loads((run_dir / "run.json").read_text())
    record["decisions"] = [{"question": "q", "choice": "<b>x</b>", "rationale": "<script>alert(1)</script>"}]
    page = report.render(record)
    assert "<script>alert(1)</script>" not in page and "&lt;script&gt;alert(1)&lt;/script&gt;" in page


def test_a_failing_verdict_lists_the_failed_check_and_nodes_show_their_cache_state(run_dir: Path):
    record = json.loads((run_dir / "run.json").read_text())
    record["verdict"] = {"passed": False, "reasons": ["the loop closed on the full model is unstable"],
                         "criteria": {"stable": False, "rom_accurate": True, "constraints": True},
                         "failed_checks": [{"stage": "control", "name": "full_order_spectral_radius", "value": 1.142,
                                            "threshold": 1.0, "comparison": "<",
                                            "meaning": "the controller destabilizes the full-order plant"}],
                         "accepted": []}
    record["nodes"][-1] |= {"status": "cached", "early_cutoff": True}
    page = report.render(record)
    assert "FAILED: the loop closed on the full model is unstable" in page
    assert "<td>cached (early cut-off)</td>" in page
    assert "<td>full_order_spectral_radius</td>" in page and "1.142" in page and "destabilizes" in page


def _chromium() -> str:
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found is None:
        if os.environ.get("CI") == "true":
            pytest.fail("Chromium is required under CI (.ci/run installs the Debian package)")
        pytest.skip("Chromium is not installed (Debian: apt-get install chromium)")
    return found


CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync")


def test_report_renders_in_headless_chromium(run_dir: Path, tmp_path: Path):
    chromium = _chromium()
    common = [chromium, *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}"]
    url = (run_dir / "report.html").resolve().as_uri()
    dom = subprocess.run([*common, "--dump-dom", url], capture_output=True, text=True, timeout=120, check=True).stdout
    assert "<h2 id=\"verdict\">Verdict</h2>" in dom and "data:image/png;base64," in dom
    shot = tmp_path / "report.png"
    subprocess.run([*common, "--window-size=1200,1600", f"--screenshot={shot}", url], capture_output=True,
                   timeout=120, check=True)
    import matplotlib.image as mpimg

    pixels = mpimg.imread(shot)
    assert pixels.shape[:2] == (1600, 1200)
    assert np.std(pixels[..., :3]) > 0.05  # text, tables and the figure, not a blank page


# --------------------------------------------------------------------------- figure rules


def test_zoom_ends_after_a_step_settles_and_never_for_a_periodic_reference():
    t = np.linspace(0.0, 50.0, 2001)
    rng = np.random.default_rng(0)
    step = np.where(t >= 1.0, 1.0 - np.exp(-(t - 1.0) / 0.5), 0.0) + 0.005 * rng.standard_normal(t.size)
    end = zoom_end(t, [step[:, None]])
    assert 1.0 + 3 * 0.5 < end < 0.2 * t[-1]  # past the 5 % settling time (≈ 3 τ), far before the horizon
    assert zoom_end(t, [np.sin(2 * np.pi * 0.5 * t)[:, None]]) == t[-1]


def test_rate_outputs_are_not_drawn_and_a_common_unit_labels_the_axis():
    system = {"output_rates": [[2, 0], [3, 1]], "output_units": ["rad", "rad", "rad/s", "rad/s"]}
    assert _shown_outputs(system, 4) == [0, 1]
    assert _axis_label("output", system["output_units"], [0, 1]) == "output [rad]"
    assert _axis_label("output", system["output_units"], [0, 2]) == "output"
    assert _axis_label("output", (), [0]) == "output"
