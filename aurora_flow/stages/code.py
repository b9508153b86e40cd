"""Code stage (the paper's Code Agent as a DAG node ``code[<name>]``): write a plugin the pipeline uses.

``run`` asks the task's LLM backend for the module and runs :func:`aurora_flow.code_agent.run_code_agent`
— generate → sandboxed judge → revise (or one of the ablations: ``judge_revision: false``,
``single_agent: true``). The artifact is a :class:`~aurora_flow.generated.GeneratedModule`
(validated source and its SHA-256); the report holds every iteration (LLM calls, tokens,
seconds, failed checks), the totals and the judge's checks — the paper's cost table, copied
into run.json's ``code`` section.

Caching: the node is fingerprinted like the others (task, backend and its params — model,
sampling —, sandbox limits, and the code hash of the agent, judge and sandbox modules), so a
re-run with the same requirement, backend and model is served from the result cache. When
the node does re-run, the LLM replies themselves come from the LLM cache
(``runtime.llm_cache_dir``, beside the results) and every exchange is appended to
``runtime.transcript`` (replayable with the ``replay`` backend). Neither location is part of
the fingerprint.

A module the judge did not pass is a :class:`~aurora_flow.contracts.StageFailure` naming the
last iteration's failed checks and each iteration's outcome; nothing of it reaches later
stages. The consuming stage uses the validated module through its sandboxed stand-in
(:mod:`aurora_flow.generated`, see its trust-boundary note); the module never runs in this process.
Where bubblewrap is unavailable the judge refuses to run the module unless
``AURORA_ALLOW_WEAK_SANDBOX=1`` (the CLI's ``--allow-weak-sandbox``) accepts a weak sandbox.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from aurora_flow.code_agent import CodeTask, run_code_agent
from aurora_flow.contracts import StageFailure
from aurora_flow.fingerprint import module_code_hash, sha256_text
from aurora_flow.generated import GeneratedModule
from aurora_flow.graph import StageOutput
from aurora_flow.llm import LLMCache, LLMClient, Transcript
from aurora_flow.registry import default_registry
from aurora_flow.sandbox import Limits

#: modules whose code decides a Code node's result besides the stage and the backend
AGENT_MODULES = ("aurora_flow.code_agent", "aurora_flow.judge", "aurora_flow.generated", "aurora_flow.sandbox.isolation",
                 "aurora_flow.sandbox.limits", "aurora_flow.sandbox.process", "aurora_flow.sandbox.wire",
                 "aurora_flow.sandbox.worker", "aurora_flow.contracts")


def agent_code_hash() -> str:
    """SHA-256 over the code of :data:`AGENT_MODULES` (part of the node config, hence its fingerprint)."""
    return sha256_text("|".join(module_code_hash(m) for m in AGENT_MODULES))


def node_config(task: Mapping[str, Any], llm: Mapping[str, Any], limits: Mapping[str, Any]) -> dict[str, Any]:
    """The fingerprinted config of a Code node (``task``: a ``CodeTaskSpec`` dump without ``llm``)."""
    return {"task": {k: task[k] for k in ("kind", "name", "requirement", "fixture")},
            "max_iterations": task["max_iterations"], "judge_revision": task["judge_revision"],
            "single_agent": task["single_agent"], "llm": dict(llm), "limits": dict(limits),
            "agent_code": agent_code_hash()}


def run(config: Mapping[str, Any], inputs: Mapping[str, Any]) -> StageOutput:
    task = CodeTask.model_validate(config["task"])
    backend = default_registry().get("llm_backend", config["llm"]["plugin"])
    params = backend.Params.model_validate(config["llm"].get("params", {}))
    cache_dir, transcript = config.get("llm_cache_dir"), config.get("transcript")
    client = LLMClient(backend, params, LLMCache(cache_dir) if cache_dir else None,
                       Transcript(transcript) if transcript else None)
    limits = Limits(**{k: v for k, v in config["limits"].items() if k in Limits.__dataclass_fields__})
    try:
        result = run_code_agent(task, client, max_iterations=int(config["max_iterations"]),
                                judge_revision=bool(config["judge_revision"]),
                                single_agent=bool(config["single_agent"]), limits=limits)
    finally:
        client.close()
    report = result.to_dict()
    if not result.ok:
        rounds = "; ".join(f"{it.index} {it.phase}: " + ("passed" if it.passed else
                                                          "failed " + (", ".join(it.failed_checks) or it.error[:200]))
                           for it in result.iterations)
        raise StageFailure("code", f"{task.kind} plugin {task.name!r} not validated after "
                                   f"{len(result.iterations)} iteration(s) ({rounds})",
                           [c for c in result.checks if not c.passed])
    return StageOutput(GeneratedModule(task.kind, task.name, result.source, result.sha256, limits), report)
