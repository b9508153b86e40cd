"""Start-up time of the light CLI commands: ``aurora --help``, ``aurora validate pipelines/demo.yaml``
and ``aurora plugins`` (target: 1 s each).

Each command runs ``--repeats`` times in a fresh process of this interpreter, through the
``aurora`` console script beside ``sys.executable`` (what users run; ``python -m
aurora_flow.cli`` where there is none), from an empty working directory so that nothing there
is imported; median and min wall seconds per command. The environment is inherited, including
``PYTHONDONTWRITEBYTECODE`` (``dont_write_bytecode`` in the output).

``--baseline-src DIR`` times an older checkout (e.g. ``git worktree add /tmp/base <commit>``)
in the same run: its ``aurora_flow`` and ``plugins`` are put first on ``PYTHONPATH`` (as
``aurora_flow`` and ``aurora_flow_plugins``; the entry points still come from the installed
distribution, whose module names are the same). The two sides alternate run by run, so
machine noise affects both alike; ``ratio_median`` is current / baseline.

Prints one JSON document. Usage: python benchmarks/bench_startup.py [--repeats 5] [--baseline-src DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_REPO = Path(__file__).resolve().parents[1]
TARGET_S = 1.0


def _runner() -> tuple[list[str], str]:
    """The argv prefix that starts the CLI, and how it was found."""
    script = Path(sys.executable).with_name("aurora")
    if script.is_file():
        return [str(script)], f"console script {script}"
    return [sys.executable, "-m", "aurora_flow.cli"], f"{sys.executable} -m aurora_flow.cli"


def _commands() -> dict[str, list[str]]:
    return {"--help": ["--help"], "validate": ["validate", str(_REPO / "pipelines" / "demo.yaml")],
            "plugins": ["plugins"]}


def _time(argv: list[str], env: dict[str, str], cwd: str) -> float:
    start = time.perf_counter()
    out = subprocess.run(argv, env=env, cwd=cwd, capture_output=True, text=True, check=False)
    seconds = time.perf_counter() - start
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} exited with {out.returncode}: {out.stderr[-2000:]}")
    return seconds


def _stats(samples: list[float]) -> dict[str, float | list[float]]:
    return {"median_s": round(statistics.median(samples), 4), "min_s": round(min(samples), 4),
            "samples": [round(s, 4) for s in samples]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--warmup", type=int, default=1, help="untimed runs per command and side (bytecode, disk cache)")
    parser.add_argument("--baseline-src", type=Path, metavar="DIR", help="an older checkout to time side by side")
    args = parser.parse_args()

    prefix, runner = _runner()
    with tempfile.TemporaryDirectory(prefix="bench-startup-") as tmp:
        sides = {"current": dict(os.environ)}
        if args.baseline_src is not None:
            src = args.baseline_src.resolve()
            site = Path(tmp) / "site"
            site.mkdir()
            (site / "aurora_flow").symlink_to(src / "aurora_flow")
            (site / "aurora_flow_plugins").symlink_to(src / "plugins")
            sides["baseline"] = dict(os.environ, PYTHONPATH=os.pathsep.join(
                [str(site), *filter(None, [os.environ.get("PYTHONPATH")])]))
        cwd = str(Path(tmp) / "cwd")
        os.mkdir(cwd)
        samples: dict[str, dict[str, list[float]]] = {side: {} for side in sides}
        for name, command in _commands().items():
            for side, env in sides.items():
                for _ in range(args.warmup):
                    _time(prefix + command, env, cwd)
                samples[side][name] = []
            for i in range(args.repeats):
                order = list(sides) if i % 2 == 0 else list(reversed(sides))  # alternate who goes first
                for side in order:
                    samples[side][name].append(_time(prefix + command, sides[side], cwd))

    result: dict[str, object] = {
        "benchmark": "CLI start-up (wall seconds per process)",
        "runner": runner,
        "python": sys.version.split()[0],
        "cpus": os.cpu_count(),
        # with PYTHONDONTWRITEBYTECODE set (inherited), every process compiles aurora_flow's sources anew
        "dont_write_bytecode": sys.dont_write_bytecode,
        "repeats": args.repeats,
        "target_s": TARGET_S,
        "current": {name: _stats(s) for name, s in samples["current"].items()},
        "within_target": {name: statistics.median(s) <= TARGET_S for name, s in samples["current"].items()},
    }
    if "baseline" in samples:
        result["baseline_src"] = str(args.baseline_src.resolve())
        result["baseline"] = {name: _stats(s) for name, s in samples["baseline"].items()}
        result["ratio_median"] = {name: round(statistics.median(s) / statistics.median(samples["baseline"][name]), 3)
                                  for name, s in samples["current"].items()}
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
