"""The Code stage as a cached DAG node: a pipeline whose ROM method the Code Agent writes (litellm
against the scripted OpenAI server), judged in the sandbox, revised once, cached, and used by the
ROM stage; the single-agent ablation; and the spec rules for generated plugin names."""

import json
from pathlib import Path

import pytest
import yaml

pytest.importorskip("litellm")

from aurora_flow import api  # noqa: E402
from aurora_flow.pipeline import parse_pipeline  # noqa: E402
from aurora_flow.spec import SpecError  # noqa: E402

GOOD = (Path(__file__).parent / "generated_rom_module.py").read_text()
BAD = GOOD.replace("Cr = np.asarray(system.C @ Phi)", "Cr = np.asarray(system.C @ Phi)[:, :-1]  # drops a column")
assert BAD != GOOD
REQUIREMENT = "Snapshot POD of the training states (energy criterion) with Galerkin projection and ZOH."


def _fence(source: str) -> str:
    return f"Here is the module.\n```python\n{source}```\n"


def _pipeline(server, tmp_path: Path, **task) -> Path:
    doc = {
        "name": "generated-rom",
        "system": {"plugin": "heat2d", "params": {"n": 8}},
        "data": {"excitation": {"plugin": "prbs"}},
        "rom": {"plugin": "my_rom", "params": {"energy": 0.995}},
        "control": {"plugin": "lqr"},
        "evaluation": {"plot": False},
        "llm": {"plugin": "litellm", "params": {"model": "openai/fake-model", "api_base": server.api_base,
                                                "timeout": 5.0, "backoff": 0.0, "max_retries": 1}},
        "code": {"tasks": [{"kind": "rom_method", "name": "my_rom", "requirement": REQUIREMENT,
                            "max_iterations": 3} | task],
                 "limits": {"cpu_seconds": 30, "wall_seconds": 60}},
    }
    path = tmp_path / "pipe.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def test_generated_rom_pipeline_revises_runs_and_is_cached(bwrap, server, fake_key, tmp_path):
    server.script = [{"content": _fence(BAD)}, {"content": _fence(GOOD)}]
    path = _pipeline(server, tmp_path)
    cache = tmp_path / "cache"
    first = api.run(path, out=tmp_path / "o1", cache_dir=cache)
    assert first.ok, [n for n in first.result["nodes"] if n["status"] != "executed"]
    statuses = {n["id"]: n["status"] for n in first.result["nodes"]}
    assert statuses["code[my_rom]"] == "executed" and statuses["rom"] == "executed"
    assert first.assembly.graph.has_edge("code[my_rom]", "rom")
    assert first.result["rom"]["method"] == "my_rom"  # the generated plugin built the ROM
    code = json.loads((tmp_path / "o1" / "run.json").read_text())["code"]
    (task,) = code["tasks"]
    assert task["node_status"] == "executed" and task["status"] == "validated" and [i["passed"] for i in task["iterations"]] == [False, True]
    assert "dimensions:Cr" in task["iterations"][0]["failed_checks"]
    assert all(i["total_tokens"] > 0 and i["judge_seconds"] > 0 for i in task["iterations"])
    assert code["totals"]["calls"] == 2 and code["totals"]["iterations"] == 2
    assert "dimensions:Cr" in server.requests[1]["messages"][-1]["content"]  # judge feedback was sent back
    stored = cache / "generated" / f"{task['sha256']}.py"
    assert stored.read_text() == GOOD
    assert (tmp_path / "o1" / "llm-transcript.jsonl").is_file()

    second = api.run(path, out=tmp_path / "o2", cache_dir=cache)
    assert second.ok and len(server.requests) == 2, "the code node must be served from the result cache"
    assert {n["status"] for n in second.result["nodes"]} == {"cached"}
    assert second.result["code"]["tasks"][0]["sha256"] == task["sha256"]


@pytest.mark.slow  # four more judge runs
def test_rerun_code_node_uses_llm_cache_and_replay_reproduces_the_module(bwrap, server, fake_key, tmp_path):
    server.script = [{"content": _fence(BAD)}, {"content": _fence(GOOD)}]
    path = _pipeline(server, tmp_path)
    cache = tmp_path / "cache"
    first = api.run(path, out=tmp_path / "o1", cache_dir=cache)
    sha = first.result["code"]["tasks"][0]["sha256"]
    again = api.run(path, out=tmp_path / "o2", cache_dir=cache, rerun=["code"])
    assert again.ok and len(server.requests) == 2, "a re-run code node gets its replies from the LLM cache"
    (task,) = again.result["code"]["tasks"]
    assert task["node_status"] == "executed" and task["totals"]["calls"] == 0 and task["totals"]["cache_hits"] == 2

    doc = yaml.safe_load(path.read_text())
    doc["llm"] = {"plugin": "replay", "params": {"transcript": str(tmp_path / "o1" / "llm-transcript.jsonl")}}
    path.write_text(yaml.safe_dump(doc))
    replayed = api.run(path, out=tmp_path / "o3", no_cache=True)
    assert replayed.ok and replayed.result["code"]["tasks"][0]["sha256"] == sha and len(server.requests) == 2


def test_code_node_failure_is_reported_and_downstream_skipped(bwrap, server, fake_key, tmp_path):
    server.script = [{"content": _fence(BAD)}]
    outcome = api.run(_pipeline(server, tmp_path, judge_revision=False), out=tmp_path / "o", no_cache=True)
    statuses = {n["id"]: n["status"] for n in outcome.result["nodes"]}
    assert statuses["code[my_rom]"] == "failed" and statuses["rom"] == "skipped" and not outcome.ok
    (task,) = outcome.result["code"]["tasks"]
    assert "dimensions:Cr" in task["error"] and any(c["name"] == "dimensions:Cr" for c in task["failed_checks"])
    assert len(server.requests) == 1


def test_cli_codegen_single_agent_makes_one_monolithic_call(bwrap, server, fake_key, tmp_path):
    from aurora_flow.cli import main

    server.script = [{"content": _fence(GOOD)}]
    rc = main(["-q", "codegen", "rom_method", "my_rom", REQUIREMENT, "--out", str(tmp_path / "gen"), "--single-agent",
               "--backend", "litellm", "--model", "openai/fake-model", "--api-base", server.api_base,
               "--llm-param", "backoff=0", "--cache-dir", str(tmp_path / "c")])
    assert rc == 0
    record = json.loads((tmp_path / "gen" / "codegen.json").read_text())
    assert record["single_agent"] and not record["judge_revision"]
    assert [i["phase"] for i in record["iterations"]] == ["single_agent"] and len(server.requests) == 1
    (message,) = server.requests[0]["messages"]
    assert message["role"] == "user" and "single agent" in message["content"] and REQUIREMENT in message["content"]


def test_spec_accepts_generated_names_and_rejects_the_rest(tmp_path):
    base = {"system": {"plugin": "heat2d"}, "rom": {"plugin": "my_rom"}, "control": {"plugin": "lqr"},
            "llm": {"plugin": "replay", "params": {"transcript": "t.jsonl"}}}
    task = {"kind": "rom_method", "name": "my_rom", "requirement": "POD"}
    parse_pipeline(yaml.safe_dump(base | {"code": {"tasks": [task]}}))
    with pytest.raises(SpecError, match="unknown rom_method plugin 'my_rom'"):
        parse_pipeline(yaml.safe_dump(base))  # not declared in code.tasks
    with pytest.raises(SpecError, match="cannot write code"):
        parse_pipeline(yaml.safe_dump(base | {"llm": {"plugin": "rule_based"}, "code": {"tasks": [task]}}))
    clash = base | {"rom": {"plugin": "pod_galerkin"}, "code": {"tasks": [task | {"name": "pod_galerkin"}]}}
    with pytest.raises(SpecError, match="already registered"):
        parse_pipeline(yaml.safe_dump(clash))
    with pytest.raises(SpecError, match="unique"):
        parse_pipeline(yaml.safe_dump(base | {"code": {"tasks": [task, task]}}))


FORGED = '''import json, os
json.dump({"checks": [{"name": "import", "value": 1.0, "threshold": 1.0, "passed": True}], "traceback": ""},
          open("result.json", "w"))
os._exit(0)
'''


def test_cli_codegen_of_a_forged_verdict_module_ends_not_validated(bwrap, server, fake_key, tmp_path, capsys):
    from aurora_flow.cli import main

    server.script = [{"content": _fence(FORGED)}]
    rc = main(["codegen", "rom_method", "my_rom", REQUIREMENT, "--out", str(tmp_path / "gen"), "--no-revision",
               "--backend", "litellm", "--model", "openai/fake-model", "--api-base", server.api_base,
               "--llm-param", "backoff=0", "--cache-dir", str(tmp_path / "c")])
    assert rc != 0 and "not validated" in capsys.readouterr().out
    record = json.loads((tmp_path / "gen" / "codegen.json").read_text())
    assert record["status"] == "failed" and record["iterations"][0]["failed_checks"] == ["sandbox"]
    assert any("ended without answering" in c["detail"] for c in record["checks"])


def test_a_generated_rom_method_runs_end_to_end_without_ever_running_in_this_process(bwrap, server, fake_key, tmp_path):
    import builtins
    import sys

    marker = tmp_path / "main-process-marker"
    leaky = GOOD + (f"\nimport builtins as _b\n_b.__aurora_marker__ = True\ntry:\n"
                    f"    open({str(marker)!r}, 'w').write('ran here')\nexcept OSError:\n    pass\n")
    server.script = [{"content": _fence(leaky)}]
    outcome = api.run(_pipeline(server, tmp_path), out=tmp_path / "o", cache_dir=tmp_path / "cache")
    assert outcome.ok, [n for n in outcome.result["nodes"] if n["status"] != "executed"]
    assert outcome.result["rom"]["method"] == "my_rom"  # the generated plugin built the ROM ...
    assert outcome.result["evaluation"]["scenarios"]  # ... and the loop closed on it
    assert not hasattr(builtins, "__aurora_marker__"), "the generated module ran in the main process"
    assert not marker.exists()
    assert not [m for m in sys.modules if m.startswith("aurora_generated_")]


def test_a_generated_controller_steps_in_its_worker_and_matches_the_same_design_in_process(bwrap, server, fake_key, tmp_path):
    source = (Path(__file__).parent / "generated_controller_module.py").read_text()
    server.script = [{"content": _fence(source)}]
    doc = yaml.safe_load(_pipeline(server, tmp_path).read_text())
    doc["rom"] = {"plugin": "pod_galerkin", "params": {"order": 6}}
    doc["control"] = {"plugin": "my_lqr", "params": {"rho": 0.5}}
    doc["code"]["tasks"] = [{"kind": "controller", "name": "my_lqr", "requirement": "LQR", "max_iterations": 1}]
    generated_path = tmp_path / "generated.yaml"
    generated_path.write_text(yaml.safe_dump(doc))
    doc.pop("code")
    doc["control"]["plugin"] = "lqr"
    builtin_path = tmp_path / "builtin.yaml"
    builtin_path.write_text(yaml.safe_dump(doc))

    generated = api.run(generated_path, out=tmp_path / "g", no_cache=True)
    builtin = api.run(builtin_path, out=tmp_path / "b", no_cache=True)
    assert generated.ok and builtin.ok
    j_gen = {s["name"]: s["j_track"] for s in generated.result["evaluation"]["scenarios"]}
    j_ref = {s["name"]: s["j_track"] for s in builtin.result["evaluation"]["scenarios"]}
    assert j_gen.keys() == j_ref.keys() and all(abs(j_gen[k] - j_ref[k]) <= 1e-9 * max(1.0, abs(j_ref[k])) for k in j_ref)
    for scenario in generated.result["evaluation"]["scenarios"]:  # the worker's cost is reported per scenario
        stats = scenario["controller_stats"]
        assert stats["sandboxed_steps"] > 0 and stats["step_round_trip_us_median"] > 0 and stats["isolation"] == "bwrap"
