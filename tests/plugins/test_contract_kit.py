"""The contract kit's skip rule (:mod:`aurora_flow.testing`): only absent benchmark data and a
missing optional package skip; every other error raised inside plugin code fails the check.

Why: a skip is silent in CI. If a bug that happens to raise ``ImportError`` or
``FileNotFoundError`` were a skip, a broken plugin would look compliant.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
from typing import ClassVar

import numpy as np
import pytest
from pydantic import Field

from aurora_flow import testing
from aurora_flow.contracts import ExcitationPlugin, ExcitationSignal, NoParams, PluginParams, StagePlugin, SystemPlugin
from aurora_flow.datasets import DataNotFoundError

#: A top-level package name that is not installed (checked in :func:`_absent`).
ABSENT = "aurora_flow_surely_absent_optional_pkg"


def _absent() -> str:
    assert importlib.util.find_spec(ABSENT) is None
    return ABSENT


class _Raising(ExcitationPlugin):
    """An excitation whose ``generate`` runs ``self.fail()``: the error is raised in plugin code."""

    name: ClassVar[str] = "raising"
    version: ClassVar[str] = "0.0.1"
    Params: ClassVar[type[PluginParams]] = NoParams

    def __init__(self, fail) -> None:
        self.fail = fail

    def generate(self, params, n_inputs, n_steps, sample_time, seed, amplitude):
        self.fail()
        return ExcitationSignal(np.zeros((n_steps, n_inputs)), sample_time)


def _import_installed_submodule():
    import numpy.surely_no_such_submodule  # noqa: F401  # numpy is installed: a bug, not an extra


def _hand_raised_import_error():
    raise ImportError("cannot import name 'helper' from 'aurora_flow.contracts'")


def _open_unrelated_file():
    open("/nonexistent/aurora/config.yaml")  # noqa: SIM115


def _import_absent_package():
    __import__(_absent())


def _friendly_import_error():
    try:
        __import__(f"{_absent()}.sub")
    except ImportError as exc:
        raise ImportError(f"this plugin needs the '{ABSENT}' extra: pip install ...") from exc


def _absent_distribution():  # as aurora_flow.algorithms.robots.urdf.share_dir does
    try:
        importlib.metadata.distribution(_absent().replace("_", "-"))
    except importlib.metadata.PackageNotFoundError as exc:
        raise ImportError("the distribution is not installed (pip install 'aurora-flow[robots]')") from exc


def _missing_benchmark():
    raise DataNotFoundError("benchmark file 'cdplayer.mat' of dataset 'cdplayer' not found")


FAILING = {"installed_submodule": _import_installed_submodule, "hand_raised_import_error": _hand_raised_import_error,
           "unrelated_file": _open_unrelated_file}
SKIPPING = {"absent_package": _import_absent_package, "friendly_import_error": _friendly_import_error,
            "absent_distribution": _absent_distribution, "missing_benchmark": _missing_benchmark}


@pytest.mark.parametrize("fail", FAILING.values(), ids=FAILING.keys())
def test_other_import_or_file_errors_in_plugin_code_fail_the_check(fail):
    plugin = _Raising(fail)
    with pytest.raises(testing.ContractViolation, match="which is not"):
        testing.check_excitation_signal(plugin)
    problems = [p for p in testing.check_plugin(plugin) if "check_excitation" in p]
    assert problems and not any(p.startswith("skipped:") for p in problems)


@pytest.mark.parametrize("fail", SKIPPING.values(), ids=SKIPPING.keys())
def test_missing_optional_package_or_benchmark_data_skips(fail):
    plugin = _Raising(fail)
    with pytest.raises(testing.CheckSkipped):
        testing.check_excitation_signal(plugin)
    problems = [p for p in testing.check_plugin(plugin) if "check_excitation" in p]
    assert problems and all(p.startswith("skipped:") for p in problems)


def test_under_pytest_a_violation_fails_and_a_missing_package_skips():
    """parametrize_with_checks turns CheckSkipped into pytest.skip and nothing else."""
    def wrapped(plugin):
        mark = testing.parametrize_with_checks([plugin])
        return next(param.values[1] for param in mark.args[1] if param.id.endswith("check_excitation_signal"))

    bad = _Raising(_import_installed_submodule)
    try:  # pytest.skip raises a BaseException that pytest.raises would let through as a skip
        wrapped(bad)(bad)
    except pytest.skip.Exception as exc:
        pytest.fail(f"a violation became a skip: {exc}")
    except testing.ContractViolation:
        pass
    else:
        pytest.fail("no violation reported")
    optional = _Raising(_import_absent_package)
    with pytest.raises(pytest.skip.Exception, match=ABSENT):
        wrapped(optional)(optional)


class _MissingFileSystem(SystemPlugin):
    """A system whose build opens a file that is not benchmark data."""

    name: ClassVar[str] = "missing_file_system"
    version: ClassVar[str] = "0.0.1"
    Params: ClassVar[type[PluginParams]] = NoParams

    def build(self, params, data_dir=None):
        return np.load("/nonexistent/aurora/cache/operator.npy")


def test_a_system_build_failing_on_a_non_benchmark_file_is_a_violation():
    with pytest.raises(testing.ContractViolation, match="FileNotFoundError"):
        testing.check_system_build(_MissingFileSystem())


def test_a_stage_module_importing_a_missing_submodule_of_an_installed_package_is_a_violation(tmp_path, monkeypatch):
    (tmp_path / "stage_needs_numpy_sub.py").write_text("import numpy.surely_no_such_submodule\n")
    (tmp_path / "stage_needs_extra.py").write_text(f"import {_absent()}\n")
    monkeypatch.syspath_prepend(str(tmp_path))

    class Stage(StagePlugin):
        name = "kit_stage"
        version = "1"
        Params = NoParams
        module = "stage_needs_numpy_sub"

    class OptionalStage(Stage):
        module = "stage_needs_extra"

    with pytest.raises(testing.ContractViolation, match="installed"):
        testing.check_stage_module(Stage())
    with pytest.raises(testing.CheckSkipped, match=ABSENT):
        testing.check_stage_module(OptionalStage())


class _PathParams(PluginParams):
    path: str = Field(min_length=1, description="input file")


class _NeedsPath(_Raising):
    name: ClassVar[str] = "needs_path"
    Params: ClassVar[type[PluginParams]] = _PathParams

    def __init__(self) -> None:
        super().__init__(lambda: None)
        self.seen: list[str] = []

    def generate(self, params, n_inputs, n_steps, sample_time, seed, amplitude):
        self.seen.append(params.path)
        return ExcitationSignal(np.tile(amplitude, (n_steps, 1)) * np.sign(np.sin(np.arange(n_steps) + seed))[:, None],
                                sample_time)


def test_with_params_runs_the_checks_a_required_field_would_skip():
    bare = _NeedsPath()
    assert all(p.startswith("skipped:") for p in testing.check_plugin(bare) if "check_excitation" in p)
    calls = []
    plugin = testing.with_params(bare, lambda: calls.append(1) or {"path": "given.txt"})
    testing.check_excitation_signal(plugin)
    assert plugin.seen and set(plugin.seen) == {"given.txt"} and calls == [1]  # the callable runs once
    with pytest.raises(Exception, match="path"):  # invalid contract params are an error, not a skip
        testing.check_excitation_signal(testing.with_params(_NeedsPath(), {"path": ""}))
