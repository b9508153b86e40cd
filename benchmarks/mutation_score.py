"""Mutation score of the supervision, the evaluation stage, the DAG engine and the controllers'
runtime policies, with mutmut (``pip install -e .[mutation]``). Not part of the default test run.

mutmut 3 names a mutant after its file path and makes the tests import the mutated copy by putting
its ``mutants/`` directory first on ``sys.path``. That works for ``aurora_flow/``, but the
``plugins/`` folder is installed as ``aurora_flow_plugins`` (``[tool.setuptools] package-dir``):
run in the repository, mutmut would name the LQR mutants ``plugins.controllers.lqr.*`` while the
tests import ``aurora_flow_plugins.controllers.lqr`` through the editable finder, i.e. the
unmutated original, and every such mutant would read "no tests". So this script runs mutmut in a
staging directory (``--work-dir``, default ``.mutmut-work/``) holding a snapshot of

* ``aurora_flow/``, ``pipelines/`` and ``plugins/`` staged as ``aurora_flow_plugins/`` — taken
  from ``HEAD`` by default (``--library head``), because other sessions edit library files by hand
  for a while to probe the tests; ``--library worktree`` takes the working tree instead;
* ``tests/`` and ``pyproject.toml`` from the working tree (its ``[tool.mutmut]`` section is the
  configuration; the script narrows ``only_mutate`` to ``--modules``).

Before mutmut runs, the selected tests run once on the unmutated snapshot; tests that fail there
(someone is editing them) are deselected and listed, since mutmut refuses to start on a red suite.
The controllers are restricted to their policy classes (``POLICY_CLASSES``) by mutant name.

Usage::

    python benchmarks/mutation_score.py [--modules PATH ...] [--max-children 1] [--json-out FILE]

``--sample N`` runs a seeded random sample of N mutants per module instead of all of them (a
module of a thousand mutants takes a day; a sample of 40 gives its score within about ±10 %, the
Wilson interval in the JSON says how close).

``--modules`` takes repository paths (files or folders), e.g. ``aurora_flow/supervision/classifier.py
plugins/controllers/lqr.py``; the default is every file of ``only_mutate``. Progress goes to stderr;
stdout gets one JSON document: per module the mutant counts (total, killed, survived, timeout,
skipped, no_tests, suspicious, segfault, not_checked), the score and the surviving mutants (name,
line, the changed lines of the diff), then totals and timings. Score = (killed + timeout +
segfault) / (total - skipped - not_checked): a mutant no selected test reaches ("no_tests") counts
as not detected. See docs/mutation-testing.md.

The work directory is kept, so single mutants can be inspected there afterwards:
``cd .mutmut-work && ../.venv/bin/mutmut show NAME`` (or ``mutmut browse``).
"""

from __future__ import annotations

import argparse
import fnmatch
import io
import json
import math
import os
import random
import re
import shutil
import subprocess
import sys
import tarfile
import time
import tomllib
from datetime import datetime, timezone
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# The repository folder → the name it is imported under (and staged as).
STAGED_AS = {"aurora_flow": "aurora_flow", "plugins": "aurora_flow_plugins", "pipelines": "pipelines"}
# Files of which only one class is mutation-tested (the controllers' runtime policies): mutmut
# mutates the whole file, the script runs and scores the mutants of this class only.
POLICY_CLASSES = {
    "plugins/controllers/lqr.py": "LQRPolicy",
    "plugins/controllers/linear_mpc.py": "LinearMPCPolicy",
}
PLUGIN_MODULE = "_aurora_mutation_plugin"
# Loaded into every pytest session (the baseline, mutmut's stats/clean runs and each mutant):
# a fresh result cache per session, so a mutant can never be served a result that the unmutated
# code computed (the code hash of a mutated file is the same for all its mutants), and
# hypothesis without a deadline or an example database.
PLUGIN_SOURCE = '''\
"""Written by benchmarks/mutation_score.py."""
import json
import os
import shutil
import tempfile

_dirs = []
_failed = []
_collect_errors = []


def pytest_configure(config):
    base = os.environ.get("AURORA_MUTATION_TMP") or None
    if base:
        os.makedirs(base, exist_ok=True)
    path = tempfile.mkdtemp(prefix="cache-", dir=base)
    _dirs.append(path)
    os.environ["AURORA_CACHE_DIR"] = path
    try:
        from hypothesis import settings
    except ImportError:
        return
    settings.register_profile("aurora-mutation", deadline=None, database=None)
    settings.load_profile("aurora-mutation")


def pytest_runtest_logreport(report):
    if report.failed:
        _failed.append(report.nodeid)


def pytest_collectreport(report):
    if report.failed:
        _collect_errors.append(report.nodeid)


def pytest_sessionfinish(session, exitstatus):
    out = os.environ.get("AURORA_MUTATION_BASELINE_REPORT")
    if out:
        with open(out, "w") as f:
            json.dump({"failed": sorted(set(_failed)), "collect_errors": sorted(set(_collect_errors)),
                       "exitstatus": int(exitstatus)}, f)


def pytest_unconfigure(config):
    while _dirs:
        shutil.rmtree(_dirs.pop(), ignore_errors=True)
'''
STATUS_BY_EXIT_CODE = {  # mutmut.stats.status_by_exit_code (3.10), used if it cannot be imported
    1: "killed", 3: "killed", 0: "survived", 5: "no tests", 2: "check was interrupted by user",
    None: "not checked", 33: "no tests", 34: "skipped", 35: "suspicious", 36: "timeout",
    37: "caught by type check", -24: "timeout", 24: "timeout", 152: "timeout", 255: "timeout",
    -11: "segfault", -9: "segfault",
}
COUNTED = ("killed", "survived", "timeout", "skipped", "no_tests", "suspicious", "segfault",
           "caught_by_type_check", "check_was_interrupted_by_user", "not_checked")


def log(msg: str) -> None:
    print(f"[mutation_score {datetime.now():%H:%M:%S}] {msg}", file=sys.stderr, flush=True)


def git(*args: str) -> subprocess.CompletedProcess:
    """A read-only git command in the repository."""
    return subprocess.run(["git", *args], cwd=REPO, capture_output=True, check=False)


# ----------------------------------------------------------------------------- configuration
def mutmut_config() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["mutmut"]


def staged_path(repo_path: str) -> str:
    top, _, rest = repo_path.partition("/")
    return f"{STAGED_AS.get(top, top)}/{rest}" if rest else STAGED_AS.get(top, top)


def repo_path_of(staged: str) -> str:
    top, _, rest = staged.partition("/")
    back = {v: k for k, v in STAGED_AS.items()}
    return f"{back.get(top, top)}/{rest}" if rest else back.get(top, top)


def configured_files(cfg: dict) -> list[str]:
    """Repository paths of the .py files that ``only_mutate`` selects."""
    files = []
    for top in ("aurora_flow", "plugins"):
        for path in sorted((REPO / top).rglob("*.py")):
            rel = path.relative_to(REPO).as_posix()
            if "__pycache__" not in rel and any(fnmatch.fnmatch(staged_path(rel), p) for p in cfg["only_mutate"]):
                files.append(rel)
    return files


def select_files(cfg: dict, modules: list[str] | None) -> list[str]:
    configured = configured_files(cfg)
    if not modules:
        return configured
    chosen: list[str] = []
    for module in modules:
        m = module.strip("/").removesuffix("/")
        m = repo_path_of(m)  # accept the staged spelling aurora_flow_plugins/... too
        hits = [f for f in configured if f == m or f.startswith(m + "/")]
        if not hits and (REPO / m).is_file() and m.endswith(".py"):
            hits = [m]  # a file outside only_mutate: allowed, mutated as a whole
        if not hits:
            raise SystemExit(f"--modules {module}: no such file or folder among {configured}")
        chosen += [h for h in hits if h not in chosen]
    return chosen


def dotted(repo_file: str) -> str:
    name = staged_path(repo_file).removesuffix(".py").replace("/", ".")
    return name.removesuffix(".__init__")


def mutant_globs(repo_file: str) -> list[str]:
    """mutmut mutant-name patterns of a file (``module.x_func__mutmut_N``, ``module.xǁClassǁmethod__mutmut_N``)."""
    module = dotted(repo_file)
    cls = POLICY_CLASSES.get(repo_file)
    return [f"{module}.xǁ{cls}ǁ*"] if cls else [f"{module}.x_*", f"{module}.xǁ*"]


def toml_list(values: list[str]) -> str:
    return "[" + ", ".join(json.dumps(v, ensure_ascii=False) for v in values) + "]"


def staged_pyproject(cfg: dict, files: list[str], extra_selection: list[str]) -> str:
    """The repository's pyproject.toml with its [tool.mutmut] section rewritten for this run."""
    text = (REPO / "pyproject.toml").read_text()
    lines = [
        "[tool.mutmut]",
        "# written by benchmarks/mutation_score.py from the repository's [tool.mutmut]",
        f"source_paths = {toml_list(cfg['source_paths'])}",
        f"only_mutate = {toml_list([staged_path(f) for f in files])}",
        f"also_copy = {toml_list([*cfg.get('also_copy', []), PLUGIN_MODULE + '.py'])}",
        f"pytest_add_cli_args = {toml_list([*cfg.get('pytest_add_cli_args', []), '-p', PLUGIN_MODULE])}",
        "pytest_add_cli_args_test_selection = "
        f"{toml_list([*cfg['pytest_add_cli_args_test_selection'], *extra_selection])}",
    ]
    skip = {"source_paths", "only_mutate", "also_copy", "pytest_add_cli_args", "pytest_add_cli_args_test_selection"}
    for key, value in cfg.items():
        if key not in skip:
            lines.append(f"{key} = {json.dumps(value)}")
    section = "\n".join(lines) + "\n"
    match = re.search(r"^\[tool\.mutmut\][^\n]*\n(?:(?!^\[).*\n?)*", text, flags=re.M)
    if match is None:
        return text.rstrip("\n") + "\n\n" + section
    return text[: match.start()] + section + "\n" + text[match.end():].lstrip("\n")


# ----------------------------------------------------------------------------- snapshot
def library_changes() -> list[str]:
    """Tracked library files whose working-tree content differs from HEAD."""
    out = git("diff", "--name-only", "HEAD", "--", *STAGED_AS)
    return out.stdout.decode().split() if out.returncode == 0 else []


def untracked_library_files() -> list[str]:
    out = git("status", "--porcelain", "--untracked-files=all", "--", *STAGED_AS)
    if out.returncode != 0:
        return []
    return [ln[3:] for ln in out.stdout.decode().splitlines() if ln.startswith("?? ") and ln.endswith(".py")]


def stage(work: Path, library: str) -> dict:
    """Copy the sources, tests and pipelines into ``work`` (see the module docstring)."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    changed = library_changes()
    info: dict = {"library": library, "library_files_differing_from_head": changed}
    if library == "head":
        archive = git("archive", "--format=tar", "HEAD", *STAGED_AS)
        if archive.returncode != 0:
            raise SystemExit(f"git archive HEAD failed: {archive.stderr.decode()}")
        with tarfile.open(fileobj=io.BytesIO(archive.stdout)) as tar:
            tar.extractall(work / "_head", filter="data")
        for top, name in STAGED_AS.items():
            shutil.move(str(work / "_head" / top), str(work / name))
        shutil.rmtree(work / "_head")
        untracked = untracked_library_files()
        for rel in untracked:  # new modules cannot be a hand edit of an existing one
            target = work / staged_path(rel)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / rel, target)
        info["untracked_library_files_copied"] = untracked
        rev = git("rev-parse", "HEAD")
        info["head"] = rev.stdout.decode().strip() if rev.returncode == 0 else None
    else:
        for top, name in STAGED_AS.items():
            shutil.copytree(REPO / top, work / name, ignore=ignore)
        after = library_changes()
        info["library_files_differing_from_head"] = sorted(set(changed) | set(after))
        if changed != after:
            log(f"warning: library files changed while copying: {sorted(set(changed) ^ set(after))}")
    shutil.copytree(REPO / "tests", work / "tests", ignore=ignore)
    (work / f"{PLUGIN_MODULE}.py").write_text(PLUGIN_SOURCE)
    if info["library_files_differing_from_head"]:
        log(f"library files differing from HEAD ({'not used' if library == 'head' else 'used'}): "
            f"{info['library_files_differing_from_head']}")
    return info


# ----------------------------------------------------------------------------- runs
def environment(work: Path, python_path: Path) -> dict[str, str]:
    env = dict(os.environ)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(var, "1")
    # Subprocesses the tests start (``python -m aurora_flow.cli`` ...) import the staged copy too,
    # never the editable install of the live tree.
    env["PYTHONPATH"] = str(python_path) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["AURORA_MUTATION_TMP"] = str(work / "tmp")
    if not env.get("AURORA_DATA_DIR") and (REPO.parent / "shared" / "benchmarks" / "cdplayer.mat").is_file():
        env["AURORA_DATA_DIR"] = str(REPO.parent / "shared" / "benchmarks")  # what tests/conftest.py finds
    env.pop("MUTANT_UNDER_TEST", None)
    return env


def baseline(work: Path, selection: list[str], extra_args: list[str]) -> dict:
    """Run the selected tests once on the unmutated snapshot; return what failed."""
    report = work / "baseline.json"
    env = environment(work, work) | {"AURORA_MUTATION_BASELINE_REPORT": str(report)}
    cmd = [sys.executable, "-m", "pytest", "-q", "--rootdir=.", "-p", PLUGIN_MODULE,
           "--continue-on-collection-errors", *extra_args, *selection]
    start = time.monotonic()
    proc = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True)
    seconds = time.monotonic() - start
    (work / "baseline.log").write_text(proc.stdout + proc.stderr)
    data = json.loads(report.read_text()) if report.exists() else {"failed": [], "collect_errors": []}
    data["seconds"] = round(seconds, 1)
    data["summary"] = (proc.stdout.strip().splitlines() or [""])[-1]
    if proc.returncode not in (0, 1) or (proc.returncode == 1 and not data["failed"] and not data["collect_errors"]):
        raise SystemExit(f"baseline pytest run failed (exit {proc.returncode}), see {work / 'baseline.log'}")
    return data


def failed_tests_in_log(log_path: Path) -> list[str]:
    """Node ids of the tests that failed in mutmut's stats or clean run (pytest's short summary)."""
    text = log_path.read_text(errors="replace").replace("\r", "\n")
    if "failed to collect stats" not in text and "Failed to run clean test" not in text:
        return []
    return sorted({m.group(1) for m in re.finditer(r"^(?:FAILED|ERROR) (\S+::\S+)", text, flags=re.M)})


def mutmut_executable() -> str:
    exe = Path(sys.executable).parent / "mutmut"
    return str(exe) if exe.exists() else (shutil.which("mutmut") or "mutmut")


def run_mutmut(work: Path, globs: list[str], max_children: int, log_path: Path) -> tuple[int, float]:
    cmd = [mutmut_executable(), "run", "--max-children", str(max_children), *globs]
    log(f"running in {work}: {' '.join(cmd)}  (output: {log_path})")
    # Exists before the interpreter starts: a PYTHONPATH entry that is missing at start-up is
    # cached as "no finder" and the mutated copy would never be imported from it.
    (work / "mutants").mkdir(exist_ok=True)
    start = time.monotonic()
    with open(log_path, "w") as out:
        proc = subprocess.run(cmd, cwd=work, env=environment(work, work / "mutants"), stdout=out,
                              stderr=subprocess.STDOUT)
    return proc.returncode, time.monotonic() - start


# ----------------------------------------------------------------------------- results
def diff_lines(work: Path, name: str, staged: str) -> list[str]:
    """The changed lines of ``mutmut show NAME`` (mutmut's own diff code, in-process)."""
    try:
        from mutmut.mutation.diff_apply import get_diff_for_mutant

        text = get_diff_for_mutant(name, path=staged)
    except Exception:  # noqa: BLE001 - another mutmut version: ask its CLI
        proc = subprocess.run([mutmut_executable(), "show", name], cwd=work, capture_output=True, text=True)
        text = proc.stdout
    return [ln for ln in text.splitlines() if ln[:1] in "+-" and not ln.startswith(("+++", "---"))]


def mutant_meta(work: Path, repo_file: str) -> dict:
    """mutmut's record of a file's mutants (exit codes, spans, durations); empty before generation."""
    meta_path = work / "mutants" / (staged_path(repo_file) + ".meta")
    return json.loads(meta_path.read_text()) if meta_path.exists() else {"exit_code_by_key": {}}


def mutant_keys(meta: dict, repo_file: str) -> list[str]:
    """The scored mutants of a file (its policy class only, for a controller), in source order."""
    globs = mutant_globs(repo_file)
    return sorted((k for k in meta["exit_code_by_key"] if any(fnmatch.fnmatch(k, g) for g in globs)),
                  key=_mutant_sort_key)


def sampled_names(work: Path, files: list[str], per_module: int, seed: int) -> list[str]:
    """A seeded random sample of ``per_module`` mutants of each file (all of them when it has fewer)."""
    rng = random.Random(seed)
    names: list[str] = []
    for repo_file in files:
        keys = mutant_keys(mutant_meta(work, repo_file), repo_file)
        names += keys if len(keys) <= per_module else sorted(rng.sample(keys, per_module), key=_mutant_sort_key)
    return names


def wilson_interval(detected: int, n: int, z: float = 1.96) -> list[float] | None:
    """95 % Wilson score interval of a proportion detected/n (a sampled score's uncertainty)."""
    if n == 0:
        return None
    p = detected / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return [round(max(0.0, centre - half), 4), round(min(1.0, centre + half), 4)]


def collect(work: Path, files: list[str]) -> dict:
    cwd = os.getcwd()
    os.chdir(work)  # mutmut reads its configuration from the working directory
    try:
        try:
            from mutmut.stats import status_by_exit_code
        except Exception:  # noqa: BLE001
            status_by_exit_code = STATUS_BY_EXIT_CODE
        modules = {}
        for repo_file in files:
            staged = staged_path(repo_file)
            meta = mutant_meta(work, repo_file)
            keys = mutant_keys(meta, repo_file)
            counts = dict.fromkeys(COUNTED, 0)
            survivors = []
            spans = meta.get("source_span_by_key", {})
            durations = meta.get("durations_by_key", {})
            for key in keys:
                code = meta["exit_code_by_key"][key]
                status = status_by_exit_code.get(code, "suspicious") if isinstance(status_by_exit_code, dict) \
                    else status_by_exit_code[code]
                counts[status.replace(" ", "_")] = counts.get(status.replace(" ", "_"), 0) + 1
                if status in ("survived", "no tests"):
                    survivors.append({"name": key, "status": status,
                                      "line": spans[key][0] if key in spans else None,
                                      "diff": diff_lines(work, key, staged)})
            name = repo_file + (f"::{POLICY_CLASSES[repo_file]}" if repo_file in POLICY_CLASSES else "")
            modules[name] = {"total": len(keys), **counts, "score": _score(counts, len(keys)),
                             "score_interval_95": wilson_interval(*_tally(counts, len(keys))),
                             "mutant_seconds": round(sum(durations.get(k, 0.0) for k in keys), 1),
                             "survivors": survivors}
        return modules
    finally:
        os.chdir(cwd)


def estimate(work: Path, files: list[str]) -> dict:
    """Per module: mutants, how many no selected test reaches, and the seconds their covering tests
    took in mutmut's stats run summed over the mutants (the run time if every mutant survived)."""
    stats = json.loads((work / "mutants" / "mutmut-stats.json").read_text())
    tests_by_function, duration = stats["tests_by_mangled_function_name"], stats["duration_by_test"]
    modules = {}
    for repo_file in files:
        keys = mutant_keys(mutant_meta(work, repo_file), repo_file)
        per_mutant = [sum(duration.get(t, 0.0) for t in tests_by_function.get(k.partition("__mutmut_")[0], ()))
                      for k in keys]
        name = repo_file + (f"::{POLICY_CLASSES[repo_file]}" if repo_file in POLICY_CLASSES else "")
        modules[name] = {"mutants": len(keys), "no_tests": sum(1 for k in keys
                                                                 if not tests_by_function.get(k.partition("__mutmut_")[0])),
                         "all_survive_seconds": round(sum(per_mutant), 1),
                         "max_mutant_seconds": round(max(per_mutant, default=0.0), 1)}
    return modules


def _mutant_sort_key(key: str) -> tuple[str, int]:
    base, _, n = key.rpartition("__mutmut_")
    return base, int(n) if n.isdigit() else 0


def _tally(counts: dict, total: int) -> tuple[int, int]:
    """(detected, scored): killed + timeout + segfault, and total − skipped − not_checked."""
    return (counts["killed"] + counts["timeout"] + counts["segfault"],
            total - counts["skipped"] - counts["not_checked"])


def _score(counts: dict, total: int) -> float | None:
    detected, scored = _tally(counts, total)
    return round(detected / scored, 4) if scored else None


# ----------------------------------------------------------------------------- main
def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modules", nargs="+", metavar="PATH", help="repository files/folders (default: all configured)")
    parser.add_argument("--max-children", type=int, default=1, help="mutmut worker processes (default 1)")
    parser.add_argument("--json-out", type=Path, help="also write the JSON here")
    parser.add_argument("--work-dir", type=Path, default=REPO / ".mutmut-work", help="staging directory (wiped)")
    parser.add_argument("--library", choices=("head", "worktree"), default="head",
                        help="library sources from HEAD (default) or from the working tree")
    parser.add_argument("--no-baseline", action="store_true",
                        help="skip the unmutated pre-run (mutmut then stops if a selected test fails)")
    parser.add_argument("--estimate", action="store_true",
                        help="only generate the mutants and run mutmut's stats run: per module the mutant count "
                             "and the test seconds if every mutant survived (plans a run; no mutant is tested)")
    parser.add_argument("--report", action="store_true",
                        help="run nothing: the scores of the mutants an earlier or running run in --work-dir has "
                             "checked so far (the others count as not_checked and are left out of the score)")
    parser.add_argument("--sample", type=int, metavar="N",
                        help="run a seeded random sample of N mutants per module, not all of them")
    parser.add_argument("--seed", type=int, default=0, help="seed of --sample (default 0)")
    args = parser.parse_args()
    if args.sample is not None and (args.sample < 1 or args.estimate or args.report):
        parser.error("--sample takes N >= 1 and does not go with --estimate or --report")

    cfg = mutmut_config()
    files = select_files(cfg, args.modules)
    globs = [g for f in files for g in mutant_globs(f)]
    started = datetime.now(timezone.utc).astimezone()
    t0 = time.monotonic()
    work = args.work_dir.resolve()
    if work == REPO or REPO.is_relative_to(work):
        raise SystemExit("--work-dir must not be the repository or above it")
    if args.report:
        if not (work / "mutants").is_dir():
            raise SystemExit(f"{work} holds no mutmut run (no mutants/ folder)")
        modules = collect(work, files)
        totals = {k: sum(m[k] for m in modules.values()) for k in ("total", *COUNTED)}
        text = json.dumps({"report_of": str(work), "at": started.isoformat(timespec="seconds"), "modules": modules,
                           "total": {**totals, "score": _score(totals, totals["total"])}}, indent=1, ensure_ascii=False)
        if args.json_out:
            args.json_out.write_text(text + "\n")
        print(text)
        return 0
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    log(f"{len(files)} module(s): {', '.join(files)}")
    snapshot = stage(work, args.library)
    selection = list(cfg["pytest_add_cli_args_test_selection"])
    (work / "pyproject.toml").write_text(staged_pyproject(cfg, files, []))

    extra: list[str] = []
    base = None
    if not args.no_baseline:
        log("baseline: the selected tests on the unmutated snapshot")
        base = baseline(work, selection, list(cfg.get("pytest_add_cli_args", [])))
        for node in base["failed"]:
            extra += ["--deselect", node]
        for node in base["collect_errors"]:
            extra += ["--ignore", node.split("::")[0]]
        log(f"baseline: {base['summary']} in {base['seconds']} s; deselected {len(base['failed'])} failing "
            f"test(s), ignored {len(base['collect_errors'])} file(s) that do not collect")
        (work / "pyproject.toml").write_text(staged_pyproject(cfg, files, extra))

    log_path = args.json_out.with_suffix(".mutmut.log") if args.json_out else work / "mutmut.log"
    # A test can pass on the snapshot and fail in mutmut's stats or clean run, where the code carries
    # mutmut's trampolines and lives in mutants/: e.g. one that compares the code hash computed in
    # process with that of a subprocess which imports the installed plugins. mutmut stops then;
    # such a test is deselected (and listed) and mutmut started again, up to three times.
    instrumented: list[str] = []

    def mutmut(names: list[str]) -> tuple[int, float]:
        seconds = 0.0
        for _ in range(4):
            code, took = run_mutmut(work, names, args.max_children, log_path)
            seconds += took
            failed = [t for t in failed_tests_in_log(log_path) if t not in instrumented]
            if code == 0 or not failed or len(instrumented) >= 3:
                return code, seconds
            log(f"mutmut stopped: {failed} fail(s) under mutmut's instrumentation; deselected, starting again")
            instrumented.extend(failed)
            extra.extend(a for t in failed for a in ("--deselect", t))
            (work / "pyproject.toml").write_text(staged_pyproject(cfg, files, extra))
        return code, seconds

    if args.estimate:
        # A name that matches no mutant: mutmut generates the mutants, runs its stats, then stops.
        code, mutmut_seconds = mutmut(["__estimate_only__"])
        if not (work / "mutants" / "mutmut-stats.json").exists():
            raise SystemExit(f"mutmut did not get through its stats run, see {log_path}")
        modules = estimate(work, files)
        result = {"started": started.isoformat(timespec="seconds"), "estimate": True,
                  "command": " ".join([Path(sys.executable).name, *sys.argv]), "snapshot": snapshot,
                  "tests": {"selection": selection,
                            "deselected_failing_on_unmutated_code": base["failed"] if base else None,
                            "deselected_failing_under_mutmut": instrumented},
                  "modules": modules,
                  "total": {k: round(sum(m[k] for m in modules.values()), 1)
                            for k in ("mutants", "no_tests", "all_survive_seconds")},
                  "seconds": {"wall": round(time.monotonic() - t0, 1), "baseline": base["seconds"] if base else None,
                              "generation_and_stats": round(mutmut_seconds, 1)}}
        text = json.dumps(result, indent=1, ensure_ascii=False)
        if args.json_out:
            args.json_out.write_text(text + "\n")
        print(text)
        return 0
    sample = None
    if args.sample is not None:
        # generate the mutants and the stats (a name that matches none), then run the sample only
        _, generation_seconds = mutmut(["__estimate_only__"])
        names = sampled_names(work, files, args.sample, args.seed)
        sample = {"per_module": args.sample, "seed": args.seed, "names": names,
                  "generation_seconds": round(generation_seconds, 1)}
        log(f"sample: {len(names)} mutant(s), seed {args.seed}")
        globs = names
    code, mutmut_seconds = mutmut(globs)
    modules = collect(work, files)
    totals = dict.fromkeys(("total", *COUNTED), 0)
    for m in modules.values():
        for k in totals:
            totals[k] += m[k]
    tested = sum(m["total"] - m["not_checked"] - m["skipped"] - m["no_tests"] for m in modules.values())
    mutant_seconds = sum(m["mutant_seconds"] for m in modules.values())
    result = {
        "started": started.isoformat(timespec="seconds"),
        "finished": datetime.now(timezone.utc).astimezone().isoformat(timespec="seconds"),
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "mutmut_exit_code": code,
        "mutmut_log": str(log_path),
        "work_dir": str(work),
        "max_children": args.max_children,
        "snapshot": snapshot,
        "tests": {"selection": selection,
                  "deselected_failing_on_unmutated_code": base["failed"] if base else None,
                  "deselected_failing_under_mutmut": instrumented,
                  "ignored_not_collecting": base["collect_errors"] if base else None},
        "sample": sample,
        "modules": modules,
        "total": {**totals, "score": _score(totals, totals["total"])},
        "seconds": {"wall": round(time.monotonic() - t0, 1),
                    "baseline": base["seconds"] if base else None,
                    "mutmut": round(mutmut_seconds, 1),
                    "mutants": round(mutant_seconds, 1),
                    "per_tested_mutant": round(mutant_seconds / tested, 2) if tested else None,
                    "mutmut_overhead": round(mutmut_seconds - mutant_seconds, 1)},
    }
    if code != 0:
        tail = log_path.read_text(errors="replace").replace("\r", "\n").splitlines()[-15:]
        result["mutmut_log_tail"] = tail
        log(f"mutmut exited with {code}; last lines of {log_path}:\n" + "\n".join(tail))
    text = json.dumps(result, indent=1, ensure_ascii=False)
    if args.json_out:
        args.json_out.write_text(text + "\n")
    print(text)
    return 0 if code == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
