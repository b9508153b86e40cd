"""litellm backend against a scripted OpenAI-compatible server on 127.0.0.1: JSON repair, 429 and
timeout retries, fallback to the decision tree, Code Agent revision, replay, and no key leaks."""

import json
from pathlib import Path

import pytest

pytest.importorskip("litellm")

from aurora_flow.code_agent import CodeTask, run_code_agent  # noqa: E402
from aurora_flow.design import design  # noqa: E402
from aurora_flow.llm import LLMCache, LLMClient, Transcript  # noqa: E402
from aurora_flow.registry import default_registry  # noqa: E402

DESCRIPTION = "Thermal regulation of a 2-D heat plate with four heaters and collocated sensors."
PROFILE = json.dumps({"system": "heat2d", "origin": "PDE", "linear": True, "objective": "thermal regulation",
                      "energy_dominant": True, "evidence": ["heat plate"]})
CHOICE = json.dumps({"rom_method": "pod_galerkin", "rom_params": {"energy": 0.995}, "rom_rationale": "PDE → POD",
                     "controller": "lqr", "controller_params": {"rho": 1.0}, "controller_rationale": "unconstrained",
                     "excitation": "prbs", "excitation_params": {}, "excitation_rationale": "PRBS for POD"})


def _params(server, **kw):
    return {"model": "openai/fake-model", "api_base": server.api_base, "timeout": 5.0, "backoff": 0.0,
            "max_retries": 2} | kw


def test_valid_json_design_records_tokens_and_caches(server, fake_key, tmp_path):
    server.script = [{"content": PROFILE}, {"content": f"```json\n{CHOICE}\n```"}]
    result = design(DESCRIPTION, backend="litellm", llm_params=_params(server), cache_dir=tmp_path / "c")
    assert (result.choice.rom_method, result.choice.controller) == ("pod_galerkin", "lqr")
    assert result.pipeline.spec.system.plugin == "heat2d"
    assert len(server.requests) == 2 and all(c.prompt_tokens > 0 for c in result.calls)
    again = design(DESCRIPTION, backend="litellm", llm_params=_params(server), cache_dir=tmp_path / "c")
    assert len(server.requests) == 2, "second run must be served from the LLM cache"
    assert all(c.cached for c in again.calls) and again.yaml_text == result.yaml_text


def test_malformed_json_is_repaired(server, fake_key):
    server.script = [{"content": "Sure! {\"system\": heat2d"}, {"content": PROFILE}, {"content": CHOICE}]
    result = design(DESCRIPTION, backend="litellm", llm_params=_params(server))
    assert result.choice.rom_method == "pod_galerkin"
    assert len(server.requests) == 3
    assert "Your reply was invalid" in server.requests[1]["messages"][-1]["content"]


def test_unknown_plugin_name_is_a_validation_error_then_repaired(server, fake_key):
    bad = json.loads(CHOICE) | {"rom_method": "magic_rom"}
    server.script = [{"content": PROFILE}, {"content": json.dumps(bad)}, {"content": CHOICE}]
    result = design(DESCRIPTION, backend="litellm", llm_params=_params(server))
    assert result.choice.rom_method == "pod_galerkin" and len(server.requests) == 3


def test_429_and_timeout_are_retried(server, fake_key):
    server.script = [{"status": 429}, {"content": PROFILE}, {"sleep": 2.0, "content": CHOICE}, {"content": CHOICE}]
    result = design(DESCRIPTION, backend="litellm", llm_params=_params(server, timeout=0.7))
    attempts = [c.attempts for c in result.calls]
    assert attempts == [2, 2], attempts
    assert result.fallback is None


def test_unreachable_llm_falls_back_to_decision_tree(server, fake_key):
    server.script = [{"status": 503}]
    result = design(DESCRIPTION, backend="litellm", llm_params=_params(server, max_retries=1))
    assert result.fallback == "rule_based"
    assert result.choice.rom_method == "pod_galerkin"
    assert any("LLM unavailable" in n for n in result.notes)
    assert len(server.requests) == 2  # one call, one retry


BAD_EXCITATION = '''```python
from typing import ClassVar
import numpy as np
from aurora_flow.contracts import ExcitationPlugin, ExcitationSignal, NoParams, PluginParams
from aurora_flow.hookspecs import hookimpl

class Chirp(ExcitationPlugin):
    name: ClassVar[str] = "chirp_gen"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = NoParams
    description: ClassVar[str] = "linear chirp"

    def generate(self, params, n_inputs, n_steps, sample_time, seed, amplitude):
        t = np.arange(n_steps) * sample_time
        u = np.sin(2 * np.pi * (0.01 + 0.5 * t / t[-1]) * t)
        return ExcitationSignal(np.outer(amplitude, u), sample_time, "chirp")   # BUG: m x K

@hookimpl
def aurora_excitations():
    return [Chirp()]
```'''
FIXED_EXCITATION = BAD_EXCITATION.replace("np.outer(amplitude, u)", "np.outer(u, amplitude)").replace(
    "# BUG: m x K", "").replace('description: ClassVar[str] = "linear chirp"',
                                'description: ClassVar[str] = "linear chirp"\n    randomized: ClassVar[bool] = False')


@pytest.mark.slow  # four judge runs; tests/llm/test_code_stage.py covers the revision loop in the quick suite
def test_code_agent_revises_after_judge_failure_and_replay_reproduces(bwrap, server, fake_key, tmp_path):
    server.script = [{"content": BAD_EXCITATION}, {"content": "Root cause: transposed.\n" + FIXED_EXCITATION}]
    backend = default_registry().get("llm_backend", "litellm")
    client = LLMClient(backend, backend.Params(**_params(server)), LLMCache(tmp_path / "c"),
                       Transcript(tmp_path / "t.jsonl"))
    task = CodeTask(kind="excitation", name="chirp_gen", requirement="A linear chirp from 0.01 Hz upward.")
    result = run_code_agent(task, client, max_iterations=3, store_dir=tmp_path / "store")
    client.close()
    assert result.ok, [(i.failed_checks, i.error) for i in result.iterations]
    assert [it.passed for it in result.iterations] == [False, True]
    assert "dimensions:U" in result.iterations[0].failed_checks, result.iterations[0]
    assert "dimensions:U" in server.requests[1]["messages"][-1]["content"]  # targeted feedback
    assert Path(result.module_path).name == f"{result.sha256}.py"
    summary = result.to_dict()["totals"]
    assert summary["calls"] == 2 and summary["total_tokens"] > 0

    replay = default_registry().get("llm_backend", "replay")
    rclient = LLMClient(replay, replay.Params(transcript=str(tmp_path / "t.jsonl")))
    replayed = run_code_agent(task, rclient, max_iterations=3)
    assert replayed.sha256 == result.sha256
    assert [it.failed_checks for it in replayed.iterations] == [it.failed_checks for it in result.iterations]


def test_no_judge_revision_ablation_stops_after_one_round(bwrap, server, fake_key):
    server.script = [{"content": BAD_EXCITATION}]
    backend = default_registry().get("llm_backend", "litellm")
    client = LLMClient(backend, backend.Params(**_params(server)))
    task = CodeTask(kind="excitation", name="chirp_gen", requirement="A linear chirp.")
    result = run_code_agent(task, client, judge_revision=False)
    assert not result.ok and len(result.iterations) == 1 and len(server.requests) == 1


def test_replay_reproduces_design_offline(server, fake_key, tmp_path):
    server.script = [{"content": "oops"}, {"content": PROFILE}, {"content": CHOICE}]
    live = design(DESCRIPTION, backend="litellm", llm_params=_params(server), transcript=tmp_path / "t.jsonl")
    n = len(server.requests)
    replayed = design(DESCRIPTION, backend="replay", llm_params={"transcript": str(tmp_path / "t.jsonl")})
    assert replayed.yaml_text.split("\n", 1)[1] == live.yaml_text.split("\n", 1)[1]  # header names the backend
    assert replayed.choice.model_dump() == live.choice.model_dump() and len(server.requests) == n


def test_api_key_never_written(server, fake_key, tmp_path, caplog):
    server.script = [{"status": 401, "message": f"Incorrect API key provided: {fake_key}"}, {"content": PROFILE},
                     {"content": CHOICE}]
    with pytest.raises(Exception) as info:
        design(DESCRIPTION, backend="litellm", llm_params=_params(server), cache_dir=tmp_path / "c",
               transcript=tmp_path / "t.jsonl")
    assert fake_key not in str(info.value)
    result = design(DESCRIPTION, backend="litellm", llm_params=_params(server), cache_dir=tmp_path / "c",
                    transcript=tmp_path / "t.jsonl")
    (tmp_path / "design.json").write_text(json.dumps(result.to_dict()))
    (tmp_path / "pipe.yaml").write_text(result.yaml_text)
    assert any(fake_key in str(h.get("Authorization", h.get("authorization", ""))) for h in server.headers), "the key was used"
    for path in tmp_path.rglob("*"):
        if path.is_file():
            assert fake_key.encode() not in path.read_bytes(), path
    assert fake_key not in caplog.text


def test_central_agent_choice_is_cached_in_the_pipeline_cache(server, fake_key, tmp_path, monkeypatch):
    """``excitation: auto`` asked of the litellm backend: the reply lives in the run's cache dir."""
    from aurora_flow import api
    from aurora_flow.testing import small_pipeline_yaml

    reply = json.dumps({"choice": "multisine", "rationale": "test"})
    server.script = [{"content": reply}]
    text = small_pipeline_yaml("auto-choice", n=6, excitation="auto")
    text += "llm:\n  plugin: litellm\n  params: " + json.dumps(_params(server)) + "\n"
    pipe = tmp_path / "p.yaml"
    pipe.write_text(text)
    monkeypatch.setenv("AURORA_CACHE_DIR", str(tmp_path / "elsewhere-1"))  # not the run's cache
    a = api.run(pipe, cache_dir=tmp_path / "cache", out=tmp_path / "o1")
    assert a.result["decisions"][0]["choice"] == "multisine" and len(server.requests) == 1
    monkeypatch.setenv("AURORA_CACHE_DIR", str(tmp_path / "elsewhere-2"))
    b = api.run(pipe, cache_dir=tmp_path / "cache", out=tmp_path / "o2")
    assert b.result["decisions"][0]["choice"] == "multisine"
    assert len(server.requests) == 1, "the second run must be answered from the pipeline's LLM cache"


def test_a_reply_that_stays_invalid_falls_back_like_an_unreachable_llm(server, fake_key):
    server.script = [{"content": "not json at all"}] * 8
    result = design(DESCRIPTION, backend="litellm", llm_params=_params(server, max_retries=1))
    assert result.fallback == "rule_based" and result.choice.rom_method == "pod_galerkin"
    assert any(n.startswith("LLM reply invalid") for n in result.notes)
    assert "fallback rule_based" in result.yaml_text.splitlines()[0]


@pytest.mark.parametrize("script", [[{"status": 503}] * 4, [{"content": "not json at all"}] * 8,
                                    [{"sleep": 2.0, "content": PROFILE}] * 4])
def test_with_no_fallback_every_llm_failure_is_a_clear_error(server, fake_key, tmp_path, capsys, script):
    from aurora_flow.cli import main

    server.script = script
    out = tmp_path / "p.yaml"
    code = main(["-q", "design", DESCRIPTION, "--out", str(out), "--backend", "litellm", "--model", "openai/fake-model",
                 "--api-base", server.api_base, "--llm-param", "timeout=0.7", "--llm-param", "backoff=0.0",
                 "--llm-param", "max_retries=1", "--no-fallback", "--cache-dir", str(tmp_path / "c")])
    err = capsys.readouterr().err
    assert code == 1 and "error: LLM" in err and "Traceback" not in err and not out.exists()
    assert fake_key not in err


def test_no_fallback_on_a_backend_without_one_is_bad_input(tmp_path, capsys):
    from aurora_flow.cli import EXIT_USAGE, main

    assert main(["-q", "design", DESCRIPTION, "--out", str(tmp_path / "p.yaml"), "--no-fallback"]) == EXIT_USAGE
    assert "has no fallback to turn off" in capsys.readouterr().err
