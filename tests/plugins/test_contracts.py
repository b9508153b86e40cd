"""The plugin contract checks of :mod:`aurora_flow.testing`, run on every registered plugin.

Plugins are taken from the registry at collection time, so a plugin added later (built-in or
installed third-party) is checked automatically. System plugins whose benchmark data are
absent skip with the reason. Plugins with required params get them here (``matrix_file``: a
small .mat file of the tiny rod; ``replay``: a transcript recorded for the kit's questions), so
their checks run. The second half shows the checks can fail: deliberately broken plugins are
reported with the rule they break.
"""

from __future__ import annotations

import functools
import json
import os
import tempfile
from pathlib import Path
from types import SimpleNamespace
from typing import ClassVar

import numpy as np
import pytest
import scipy.io
from pydantic import BaseModel

from aurora_flow import testing
from aurora_flow.contracts import ExcitationSignal, NoParams, PluginParams
from aurora_flow.registry import default_registry

_BENCHMARKS = Path(__file__).resolve().parents[2].parent / "shared" / "benchmarks"
if "AURORA_DATA_DIR" not in os.environ and (_BENCHMARKS / "cdplayer.mat").is_file():
    os.environ["AURORA_DATA_DIR"] = str(_BENCHMARKS)

# Slow offline: the dask executor starts a LocalCluster (several seconds; exercised in
# tests/engine too); the litellm backend retries an unreachable endpoint with backoff before
# falling back.
_SLOW = {("executor", "dask"), ("llm_backend", "litellm")}


@functools.cache
def _fixture_dir() -> Path:
    """One temporary directory per test process for the contract-param files (removed at exit)."""
    holder = tempfile.TemporaryDirectory(prefix="aurora-contract-")
    _fixture_dir.holder = holder  # type: ignore[attr-defined]  # keep it alive until exit
    return Path(holder.name)


@functools.cache
def _matrix_file_params() -> dict:
    """The tiny rod (A sparse, B, C) saved as .mat; its diffusivity scales A (term operator A)."""
    rod = testing.tiny_system()
    path = _fixture_dir() / "tiny_rod.mat"
    scipy.io.savemat(path, {"A": rod.A, "B": rod.B, "C": rod.C})
    return {"path": str(path), "name": "tiny_rod", "origin": "PDE", "input_limits": 5.0,
            "parameters": [{"name": "diffusivity", "nominal": 0.1, "unit": "m²/s",
                            "terms": [{"matrix": "A", "function": "linear", "variable": "A"}]}]}


class _ScriptedTextBackend:
    """A text backend that answers with the reply it is given, to record a transcript."""

    name = "scripted"
    reply = ""

    def complete_text(self, messages, params):
        from aurora_flow.llm import CallRecord

        return self.reply, CallRecord(self.name, "scripted-model")


@functools.cache
def _replay_params() -> dict:
    """A transcript of the kit's choose questions, recorded through LLMClient + Transcript (the
    path a live run takes); each recorded answer is the last option."""
    from aurora_flow.agent_schemas import choice_reply_model
    from aurora_flow.llm import LLMClient, Transcript, choice_messages

    path = _fixture_dir() / "choose.jsonl"
    backend = _ScriptedTextBackend()
    client = LLMClient(backend, SimpleNamespace(model="scripted-model"), transcript=Transcript(path))
    for question, options, context in testing.LLM_CHOOSE_CASES:
        backend.reply = json.dumps({"choice": options[-1], "rationale": f"recorded answer: {options[-1]}"})
        client.json(choice_messages(question, options, context), choice_reply_model(list(options)))
    return {"transcript": str(path)}


#: Params for the plugins whose Params have required fields (written lazily, on first use).
CONTRACT_PARAMS = {("system", "matrix_file"): _matrix_file_params, ("llm_backend", "replay"): _replay_params}


def _with_contract_params(plugin):
    given = CONTRACT_PARAMS.get((plugin.kind, plugin.name))
    return plugin if given is None else testing.with_params(plugin, given)


_PLUGINS = [_with_contract_params(info.plugin) for info in default_registry().infos()]


@testing.parametrize_with_checks([p for p in _PLUGINS if (p.kind, p.name) not in _SLOW])
def test_registered_plugin_contract(plugin, check):
    check(plugin)


@pytest.mark.slow
@testing.parametrize_with_checks([p for p in _PLUGINS if (p.kind, p.name) in _SLOW])
def test_registered_plugin_contract_slow(plugin, check):
    check(plugin)


def test_every_kind_has_a_builtin_plugin():
    kinds = {p.kind for p in _PLUGINS}
    assert kinds == {"system", "excitation", "rom_method", "controller", "llm_backend", "executor", "stage"}


def test_parametrize_ids_are_readable():
    mark = testing.parametrize_with_checks([default_registry().get("excitation", "prbs")])
    ids = [param.id for param in mark.args[1]]
    assert "excitation:prbs-check_params_model" in ids
    assert "excitation:prbs-check_excitation_seeds" in ids


def test_plugins_with_required_params_are_checked_not_skipped():
    """matrix_file and replay have required params: with CONTRACT_PARAMS every check runs."""
    for kind, name in CONTRACT_PARAMS:
        plugin = next(p for p in _PLUGINS if (p.kind, p.name) == (kind, name))
        assert testing.check_plugin(plugin) == [], (kind, name)
        bare = default_registry().get(kind, name)
        assert any(p.startswith("skipped:") and "required fields" in p for p in testing.check_plugin(bare))


def test_replay_answers_the_kit_questions_from_the_transcript():
    """The replayed Decision is the recorded one (last option), not merely some option."""
    plugin = default_registry().get("llm_backend", "replay")
    params = plugin.Params(**_replay_params())
    for question, options, context in testing.LLM_CHOOSE_CASES:
        decision = plugin.choose(question, list(options), dict(context), params)
        assert decision.choice == options[-1] and decision.rationale == f"recorded answer: {options[-1]}"


def test_tiny_fixtures_are_consistent():
    system = testing.tiny_system()
    data = testing.tiny_dataset(system)
    rom = testing.tiny_rom(system, data, order=4)
    assert data.train.X.shape == (system.n, 301) and data.train.U.shape == (300, system.m)
    assert rom.Ad.shape == (4, 4) and rom.Bd.shape == (4, system.m)
    assert np.max(np.abs(np.linalg.eigvals(rom.Ad))) < 1.0  # Galerkin of a symmetric negative A is stable
    assert testing.check_plugin(default_registry().get("controller", "lqr")) == []


# --------------------------------------------------------------------------- the checks can fail


class _LoudParams(PluginParams):
    band: float = 0.5


class _LoudExcitation(testing.PLUGIN_BASES["excitation"]):  # ignores the amplitude and the seed
    name: ClassVar[str] = "loud"
    randomized: ClassVar[bool] = True
    version: ClassVar[str] = "0.0.1"
    Params: ClassVar[type[PluginParams]] = _LoudParams

    def generate(self, params, n_inputs, n_steps, sample_time, seed, amplitude):
        return ExcitationSignal(np.full((n_steps, n_inputs), 10.0), sample_time)


class _LaxParams(BaseModel):  # no extra="forbid"
    x: int = 1


class _BadName(testing.PLUGIN_BASES["excitation"]):
    name: ClassVar[str] = "Bad-Name"
    version: ClassVar[str] = ""
    Params: ClassVar[type[BaseModel]] = _LaxParams

    def generate(self, params, n_inputs, n_steps, sample_time, seed, amplitude):
        return ExcitationSignal(np.zeros((n_steps + 1, n_inputs)), sample_time)


def test_check_plugin_reports_amplitude_and_seed_violations():
    problems = testing.check_plugin(_LoudExcitation())
    joined = "\n".join(problems)
    assert "check_excitation_signal" in joined and "exceeds the amplitude" in joined
    assert "check_excitation_seeds" in joined and "same signal" in joined
    _LoudExcitation.randomized = False
    try:
        assert not any("check_excitation_seeds" in p for p in testing.check_plugin(_LoudExcitation()))
    finally:
        _LoudExcitation.randomized = True
    assert not any(p.startswith("check_params_model") for p in problems)


class _NoVersion(_LoudExcitation):
    name: ClassVar[str] = "no_version"
    version: ClassVar[str] = " "


def test_check_plugin_reports_generic_violations():
    joined = "\n".join(testing.check_plugin(_BadName()))
    assert "lower-case identifier" in joined
    assert "extra='forbid'" in joined
    assert "U must have shape" in joined
    assert "version must be a non-empty string" in "\n".join(testing.check_plugin(_NoVersion()))


class _WrongMetaSystem(testing.PLUGIN_BASES["system"]):
    name: ClassVar[str] = "wrong_meta"
    version: ClassVar[str] = "0.0.1"
    Params: ClassVar[type[PluginParams]] = NoParams

    def build(self, params, data_dir=None):
        from dataclasses import replace

        system = testing.tiny_system()
        meta = replace(system.metadata, n_states=system.n + params_shift(self))
        param = system.parameters[0]
        frozen = replace(param, terms=(replace(param.terms[0], operator=param.terms[0].operator * 0.0),))
        return replace(system, metadata=meta, parameters=(frozen,))


def params_shift(plugin) -> int:
    return 0 if isinstance(plugin, _NegativeTauSystem) else 1


class _NegativeTauSystem(_WrongMetaSystem):
    name: ClassVar[str] = "negative_tau"

    def build(self, params, data_dir=None):
        from dataclasses import replace

        system = super().build(params, data_dir)
        return replace(system, metadata=replace(system.metadata, dominant_time_constant=-1.0))


class _MissingDataSystem(_WrongMetaSystem):
    name: ClassVar[str] = "missing_data"

    def build(self, params, data_dir=None):
        from aurora_flow.datasets import DataNotFoundError

        raise DataNotFoundError("benchmark file 'cdplayer.mat' of dataset 'cdplayer' not found")


def test_system_checks_detect_inconsistent_metadata_and_inert_parameters():
    joined = "\n".join(testing.check_plugin(_WrongMetaSystem()))
    assert "metadata (n, m, p)" in joined
    assert "left A, B and E unchanged" in joined
    assert "dominant_time_constant must be finite and > 0" in "\n".join(testing.check_plugin(_NegativeTauSystem()))


def test_missing_data_is_a_skip_not_a_violation():
    problems = testing.check_plugin(_MissingDataSystem())
    assert problems and all(p.startswith("skipped:") for p in problems if "system" in p)
    with pytest.raises(testing.CheckSkipped, match="not available"):
        testing.check_system_build(_MissingDataSystem())


def test_a_stage_whose_module_does_not_run_violates_the_contract():
    """The stage check imports the declared module and finds its run(config, inputs)."""
    from aurora_flow.contracts import StagePlugin

    class Broken(StagePlugin):
        name = "broken_stage"
        version = "1"
        Params = NoParams
        module = "aurora_flow.contracts"  # importable, but no run()

    class Missing(Broken):
        module = "aurora_flow.no_such_stage_module"

    assert any("no callable run" in p for p in testing.check_plugin(Broken()))
    assert any("no module named" in p for p in testing.check_plugin(Missing()))
