"""Start-up: ``aurora --help``, ``validate`` and ``plugins`` import no heavy numerics package.

They load every plugin module, so a plugin (or an algorithm it imports) that imports scipy,
networkx, cvxpy, matplotlib, control or casadi at module level costs every command its import
time (``benchmarks/bench_startup.py`` measures it). Such imports belong in the functions that
use them; the code fingerprint still sees them there (:func:`aurora_flow.fingerprint.code_closure`).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

DEMO = Path(__file__).resolve().parents[2] / "pipelines" / "demo.yaml"
HEAVY = ("scipy", "networkx", "cvxpy", "matplotlib", "control", "casadi")


@pytest.mark.parametrize("argv", [["--help"], ["validate", str(DEMO)], ["plugins"]], ids=["help", "validate", "plugins"])
def test_light_commands_import_no_heavy_package(argv):
    code = ("import sys\n"
            "from aurora_flow.cli import main\n"
            f"try:\n    code = main({argv!r})\nexcept SystemExit as exc:\n    code = exc.code\n"
            "assert code == 0, code\n"
            f"heavy = sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY!r})\n"
            "assert not heavy, heavy\n")
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    out = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
