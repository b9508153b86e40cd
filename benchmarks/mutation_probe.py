"""Does the suite fail when one of the paper's supervisory rules is coded wrong?

Each probe is one plausible bug, written as an exact replacement in one library file: a
threshold comparison made non-strict, a persistence counter not reset, a dwell bound taken
from one loop, a retune direction swapped, a redesign deployed inside its dwell time. For each,
the script edits the file, runs the tests that cover it (``pytest -x``), and restores the file
byte for byte (also on Ctrl-C); the tests import the packages of the checkout the script sits
in, so a copy of the repository can be probed while the original is worked on. A probe is *killed* when the tests fail; it is not scored when
those tests already fail on the unmutated library. ``--tests-from REV``
runs the test files of an earlier commit against today's library, so the score of the suite
before and after a change is measured on the same probes.

Hand-written next to mutmut (``benchmarks/mutation_score.py``): mutmut's syntactic operators
cover every line, these probes name the rules of Definition 1, Theorem 1, Eq. (jtrack) and the
runtime one by one, so a survivor reads as "this rule has no test".

Usage: python benchmarks/mutation_probe.py [--tests-from REV] [--only ID ...] [--timeout S]
Prints one JSON document: per probe killed/survived and seconds, and the score.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tarfile
import tempfile
import time
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path

_REPO = Path(__file__).resolve().parents[1]
_SUP = ("tests/supervision",)


@dataclass(frozen=True)
class Probe:
    id: str
    file: str
    old: str
    new: str
    tests: tuple[str, ...]
    rule: str


PROBES = (
    Probe("lqr-policy-prior", "plugins/controllers/lqr.py",
          "u = u_ff - d.Kx @ (self.r_hat - r_ff)", "u = u_ff - d.Kx @ (self.prior - r_ff)",
          ("tests/plugins/test_controllers_lqr.py", "tests/stages"),
          "the LQR policy feeds back the filtered estimate r̂, not the prior"),
    Probe("c2-rising-nonstrict", "aurora_flow/supervision/categories.py",
          "all(b > a for a, b", "all(b >= a for a, b", _SUP,
          "C2: ρ̄_w increases strictly over c2_windows windows"),
    Probe("persistence-kept-on-healthy-window", "aurora_flow/supervision/classifier.py",
          "    def _restart(self) -> None:\n        self._persistence = dict.fromkeys(CATEGORIES, 0)\n",
          "    def _restart(self) -> None:\n", _SUP,
          "C1/C3 persistence counts consecutive windows: a healthy window restarts it"),
    Probe("persistence-kept-on-other-evidence", "aurora_flow/supervision/classifier.py",
          "self._persistence = dict.fromkeys(CATEGORIES, 0) | {category.name: count}",
          "self._persistence = self._persistence | {category.name: count}", _SUP,
          "C1/C3 persistence: a window with another category's evidence restarts it"),
    Probe("persistence-kept-on-indeterminate", "aurora_flow/supervision/classifier.py",
          "        self._persistence = dict.fromkeys(CATEGORIES, 0)\n        return self._indeterminate(",
          "        return self._indeterminate(", _SUP,
          "C1/C3 persistence: an indeterminate window restarts it"),
    Probe("rho-hi-nonstrict", "aurora_flow/supervision/classifier.py",
          "rho > t.rho_hi", "rho >= t.rho_hi", _SUP, "ROM inadequate iff ρ̄_w > ρ_hi"),
    Probe("rho-lo-nonstrict", "aurora_flow/supervision/classifier.py",
          "rho < t.rho_lo", "rho <= t.rho_lo", _SUP, "ROM accurate iff ρ̄_w < ρ_lo"),
    Probe("theta-c1-nonstrict", "aurora_flow/supervision/categories.py",
          "m.theta_max > math.radians(t.theta_thr_deg)", "m.theta_max >= math.radians(t.theta_thr_deg)", _SUP,
          "C1 by angle iff θ_prin > θ_thr"),
    Probe("theta-c2-strict", "aurora_flow/supervision/categories.py",
          "m.theta_max <= math.radians(t.theta_thr_deg)", "m.theta_max < math.radians(t.theta_thr_deg)", _SUP,
          "C2 needs θ_prin ≤ θ_thr"),
    Probe("rank-c1-strict", "aurora_flow/supervision/categories.py",
          "m.rank >= m.order + t.rank_margin(m.order)", "m.rank > m.order + t.rank_margin(m.order)", _SUP,
          "C1 by rank iff rank ≥ r + max(2, ⌈0.2r⌉)"),
    Probe("rank-c2-slack", "aurora_flow/supervision/categories.py",
          "m.rank <= m.order + t.c2_rank_slack", "m.rank <= m.order + t.c2_rank_slack + 1", _SUP,
          "C2 needs rank ≤ r + 1"),
    Probe("e-hi-nonstrict", "aurora_flow/supervision/categories.py",
          "if m.e_bar <= t.e_hi:", "if m.e_bar < t.e_hi:", _SUP, "C3 needs ē_w > e_hi"),
    Probe("e-hi-default", "aurora_flow/supervision/thresholds.py",
          "e_hi: float = Field(0.10, gt=0)", "e_hi: float = Field(0.12, gt=0)", _SUP,
          "the paper's default e_hi = 0.10"),
    Probe("rho-infinite-no-zone", "aurora_flow/supervision/classifier.py",
          'zone = "rom_inadequate" if rho > t.rho_hi', 'zone = "rom_inadequate" if math.isfinite(rho) and rho > t.rho_hi',
          _SUP, "a diverged prediction (ρ̄_w = +∞) is above ρ_hi"),
    Probe("instability-overlapping-windows", "aurora_flow/supervision/classifier.py",
          "(self.thresholds.instability_windows - 1) * windows_per_length + 1", "self.thresholds.instability_windows",
          _SUP, "instability is confirmed on windows that share no sample"),
    Probe("instability-nonstrict", "aurora_flow/supervision/classifier.py",
          "m.rho_hat > t.instability_rho", "m.rho_hat >= t.instability_rho", _SUP,
          "instability iff ρ̂_w > 1.02"),
    Probe("escalate-early", "aurora_flow/supervision/classifier.py",
          "if self._n_indet > self.thresholds.indeterminate_limit:",
          "if self._n_indet >= self.thresholds.indeterminate_limit:", _SUP,
          "escalate after more than 5 indeterminate windows"),
    Probe("dwell-lambda-new-loop", "aurora_flow/supervision/switching.py",
          "lam = max(spectral_radius(Acl_prev), spectral_radius(Acl_new))", "lam = spectral_radius(Acl_new)", _SUP,
          "Theorem 1: λ̄ bounds both loops"),
    Probe("dwell-poll-early", "aurora_flow/supervision/switching.py",
          "if self._pending is None or step < self._pending[2]:",
          "if self._pending is None or step < self._pending[2] - 1:", _SUP,
          "a withheld switch deploys when τ_d has elapsed, not before"),
    Probe("c3-direction-swapped", "aurora_flow/supervision/runtime.py",
          'factor = self.s.c3_increase if evidence.get("cause") == "margins" else self.s.c3_decrease',
          'factor = self.s.c3_decrease if evidence.get("cause") == "margins" else self.s.c3_increase', _SUP,
          "C3: ρ ← 0.7ρ on saturation, 1.3ρ on a margin deficit"),
    Probe("c3-gain-answered-with-less-gain", "aurora_flow/supervision/runtime.py",
          'factor = self.s.c3_increase if evidence.get("cause") == "margins" else self.s.c3_decrease',
          'factor = self.s.c3_increase if evidence.get("cause") in ("margins", "gain") else self.s.c3_decrease',
          _SUP, "C3 for insufficient gain: ρ ← 0.7ρ, more gain"),
    Probe("c3-gain-cause-on-by-default", "aurora_flow/supervision/thresholds.py",
          "c3_gain_cause: bool = Field(False,", "c3_gain_cause: bool = Field(True,", _SUP,
          "Definition 1 as written by default: no C3 without saturation or a margin deficit"),
    Probe("withheld-deployed-at-once", "aurora_flow/supervision/runtime.py",
          'self._withheld = event\n        elif ev.kind == "rejected"',
          'self._deploy(k, design, ev)\n        elif ev.kind == "rejected"', _SUP,
          "the runtime withholds a switch until its dwell time"),
    Probe("classifier-not-reset-on-deploy", "aurora_flow/supervision/runtime.py",
          "        self.theta_design = _operators(design.rom)\n        self.classifier.reset()\n",
          "        self.theta_design = _operators(design.rom)\n", _SUP,
          "a deployment restarts the persistence counts"),
    Probe("j-track-no-transient-exclusion", "aurora_flow/stages/evaluation.py",
          "return j_track(result.t, result.Y - offset, result.Y_ref - offset, t_trans=t_from)",
          'return j_track(result.t, result.Y - offset, result.Y_ref - offset, t_trans=signals.reference["start"])',
          ("tests/stages", "tests/engine"), "Eq. (jtrack) scores from T_trans = start + 2τ_dom"),
    Probe("t-trans-one-tau", "aurora_flow/stages/evaluation.py",
          'signals.reference["start"] + 2.0 * tau', 'signals.reference["start"] + 1.0 * tau',
          ("tests/stages", "tests/engine"), "T_trans = start + 2τ_dom"),
    Probe("plan-no-code-cause", "aurora_flow/graph.py",
          '                    cause.append("code")', "                    pass", ("tests/engine", "tests/cli"),
          "`aurora plan` names a code change as the cause"),
)


def _tests_root(rev: str | None, tmp: Path) -> Path:
    """The repository itself, or the tests/ folder of commit ``rev`` unpacked into ``tmp``."""
    if rev is None:
        return _REPO
    blob = subprocess.run(["git", "archive", rev, "tests"], cwd=_REPO, capture_output=True, check=True).stdout
    with tarfile.open(fileobj=BytesIO(blob)) as tar:
        tar.extractall(tmp, filter="data")
    return tmp


def _import_path(tmp: Path) -> dict[str, str]:
    """An environment whose PYTHONPATH imports this checkout's packages (the files the probes
    edit), whatever copy is installed: ``aurora_flow`` and ``aurora_flow_plugins`` (plugins/)."""
    site = tmp / "site"
    site.mkdir()
    (site / "aurora_flow").symlink_to(_REPO / "aurora_flow")
    (site / "aurora_flow_plugins").symlink_to(_REPO / "plugins")
    return dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")]))


def _pytest(tests: tuple[str, ...], root: Path, timeout: float, env: dict[str, str]) -> tuple[str, list[str]]:
    """("passed" | "failed", the first failing test ids) of ``pytest -x`` on ``tests`` under ``root``."""
    paths = [str(root / t) for t in tests if (root / t).exists()]
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-m", "not slow", "-p", "no:cacheprovider",
           "-c", str(_REPO / "pyproject.toml"), "--rootdir", str(root), *paths]
    try:
        proc = subprocess.run(cmd, cwd=root, capture_output=True, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        return "failed", ["timeout"]
    failed = [ln.split(" ")[1] for ln in proc.stdout.splitlines() if ln.startswith(("FAILED ", "ERROR "))]
    return ("passed" if proc.returncode == 0 else "failed"), failed


def _run_probe(probe: Probe, root: Path, timeout: float, env: dict[str, str]) -> dict:
    path = _REPO / probe.file
    original = path.read_bytes()
    text = original.decode()
    if text.count(probe.old) != 1:
        return {"id": probe.id, "status": "stale", "reason": f"{probe.file}: the text to mutate occurs "
                                                              f"{text.count(probe.old)} times"}
    start = time.perf_counter()
    try:
        path.write_text(text.replace(probe.old, probe.new))
        outcome, failed = _pytest(probe.tests, root, timeout, env)
    finally:
        path.write_bytes(original)
    return {"id": probe.id, "file": probe.file, "rule": probe.rule,
            "status": "survived" if outcome == "passed" else "killed",
            "killed_by": failed[:3], "seconds": round(time.perf_counter() - start, 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tests-from", metavar="REV", help="run the tests of this commit (default: the working tree)")
    parser.add_argument("--only", nargs="*", metavar="ID", help="probe ids to run (default: all)")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds per probe (a timeout counts as killed)")
    args = parser.parse_args()
    probes = [p for p in PROBES if not args.only or p.id in args.only]
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # restore the file on kill as on Ctrl-C
    with tempfile.TemporaryDirectory() as tmp:
        root = _tests_root(args.tests_from, Path(tmp))
        env = _import_path(Path(tmp))
        # a probe only counts where its tests pass on the unmutated library
        baseline = {tests: _pytest(tests, root, args.timeout, env) for tests in dict.fromkeys(p.tests for p in probes)}
        results = []
        for probe in probes:
            outcome, failed = baseline[probe.tests]
            if outcome != "passed":
                results.append({"id": probe.id, "status": "baseline_failed", "failing": failed[:3]})
            else:
                results.append(_run_probe(probe, root, args.timeout, env))
            print(f"{probe.id}: {results[-1]['status']}", file=sys.stderr, flush=True)
    scored = [r for r in results if r["status"] in ("killed", "survived")]
    killed = sum(r["status"] == "killed" for r in scored)
    print(json.dumps({"tests_from": args.tests_from or "working tree", "probes": results, "killed": killed,
                      "scored": len(scored), "score": killed / len(scored) if scored else None}, indent=1))


if __name__ == "__main__":
    main()
