"""The Code Agent (paper Sec. 3.2): generate → judge → revise → summary.

- **Generation**: the LLM writes a plugin module (system, excitation, ROM method or
  controller) against the documented contract (:func:`contract_prompt`), as one fenced
  ```python block.
- **Judge**: :func:`aurora_flow.judge.judge_module` — import, registry contract, execution on
  a fixture, dimensions, stability and the stages' physics checks — in the sandbox
  (:mod:`aurora_flow.sandbox`); the generated code never runs in this process, validated or not.
- **Revision**: the judge's named failures and traceback go back to the LLM for a targeted
  fix (root cause first, then the whole corrected module); at most ``max_iterations`` rounds.
- **Summary**: the validated module is stored by content hash (``<store>/<sha256>.py``);
  :func:`register_validated` registers its sandboxed stand-in for a run (it checks the hash
  first; the module itself only ever runs in a sandboxed worker).
  :class:`CodeAgentResult` records every iteration — calls,
  tokens, seconds, failed checks — the input of the paper's cost table.

Ablation switches (paper Table "Ablation"):

- C, ``judge_revision=False``: the staged generation runs once; the judge's verdict is
  recorded but nothing is revised;
- A, ``single_agent=True``: the sub-modules collapse into one monolithic call — a single user
  message carries the contract, the requirement and the judge's criteria, and asks the LLM to
  write *and* self-check the module in one reply (phase ``single_agent``); no judge feedback,
  no revision. The judge still runs once afterwards as the acceptance test: it is the trust
  boundary (an unjudged module never leaves the sandbox), and its verdict is the ablation's
  score. (The Central Agent's own single-agent switch is in :mod:`aurora_flow.design`.)
"""

from __future__ import annotations

import hashlib
import inspect
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from aurora_flow import contracts, generated
from aurora_flow.judge import KINDS, Verdict, judge_module
from aurora_flow.llm import CallRecord, LLMClient, LLMError, totals
from aurora_flow.sandbox import Limits

_BASES = {"system": contracts.SystemPlugin, "excitation": contracts.ExcitationPlugin,
          "rom_method": contracts.ROMMethodPlugin, "controller": contracts.ControllerPlugin}
_HOOKS = {"system": "aurora_systems", "excitation": "aurora_excitations", "rom_method": "aurora_rom_methods",
          "controller": "aurora_controllers"}
_ARTIFACTS = {"system": (contracts.LinearSystem, contracts.SystemMetadata, contracts.PhysicalParameter,
                         contracts.AffineTerm),
              "excitation": (contracts.ExcitationSignal,),
              "rom_method": (contracts.LinearROM, contracts.Dataset, contracts.Trajectory),
              "controller": (contracts.Controller, contracts.Policy, contracts.LinearROM)}


class CodeTask(BaseModel):
    """What the Code Agent is asked to write."""

    model_config = ConfigDict(extra="forbid")

    kind: str = Field(description="system | excitation | rom_method | controller")
    name: str = Field(pattern=r"^[a-z][a-z0-9_]*$", description="the plugin's registered name")
    requirement: str = Field(min_length=1, description="what the plugin must do (natural language)")
    fixture: dict[str, Any] = Field(default_factory=dict, description="judge fixture overrides")


@dataclass(frozen=True)
class Iteration:
    """One generate or revise round: its LLM calls, the judge's verdict and timings."""

    index: int
    phase: str
    calls: int
    prompt_tokens: int
    completion_tokens: int
    llm_seconds: float
    judge_seconds: float
    passed: bool
    failed_checks: tuple[str, ...]
    sha256: str
    error: str = ""
    isolation: str = ""  # "bwrap" or "weak": how the judge's worker was isolated ('' if none started)

    def to_dict(self) -> dict[str, Any]:
        return {"index": self.index, "phase": self.phase, "calls": self.calls, "prompt_tokens": self.prompt_tokens,
                "completion_tokens": self.completion_tokens, "total_tokens": self.prompt_tokens + self.completion_tokens,
                "llm_seconds": round(self.llm_seconds, 4), "judge_seconds": round(self.judge_seconds, 4),
                "passed": self.passed, "failed_checks": list(self.failed_checks), "sha256": self.sha256,
                "error": self.error, "isolation": self.isolation}


@dataclass
class CodeAgentResult:
    """Summary of a Code Agent run (JSON-ready through :meth:`to_dict`)."""

    task: CodeTask
    status: str  # "validated" | "failed"
    source: str = ""
    sha256: str = ""
    module_path: str = ""
    iterations: list[Iteration] = field(default_factory=list)
    calls: list[CallRecord] = field(default_factory=list)
    checks: list[contracts.Check] = field(default_factory=list)
    seconds: float = 0.0
    judge_revision: bool = True
    single_agent: bool = False

    @property
    def ok(self) -> bool:
        return self.status == "validated"

    def to_dict(self) -> dict[str, Any]:
        return {"task": self.task.model_dump(), "status": self.status, "sha256": self.sha256,
                "module_path": self.module_path, "judge_revision": self.judge_revision,
                "single_agent": self.single_agent,
                "iterations": [i.to_dict() for i in self.iterations], "totals": totals(self.calls),
                "calls": [c.to_dict() for c in self.calls], "checks": [c.to_dict() for c in self.checks],
                "seconds": round(self.seconds, 4)}


# --------------------------------------------------------------------------- prompts


def contract_prompt(kind: str) -> str:
    """The documented plugin contract for ``kind``: base class, artifacts, hook and rules."""
    base = _BASES[kind]
    method = next(name for name, fn in vars(base).items() if getattr(fn, "__isabstractmethod__", False))
    parts = [
        "You write one Python module that is an aurora-flow plugin. Rules:",
        f"- Subclass aurora_flow.contracts.{base.__name__} and implement `{method}`:",
        f"    def {method}{inspect.signature(getattr(base, method))}:\n        {inspect.getdoc(getattr(base, method))}",
        "- Set ClassVars: name (lower-case identifier, the task's name), version (e.g. '0.1.0'), description, and",
        "  Params: a subclass of aurora_flow.contracts.PluginParams (pydantic, extra keys forbidden) with defaults.",
        f"- End the module with:\n    from aurora_flow.hookspecs import hookimpl\n    @hookimpl\n"
        f"    def {_HOOKS[kind]}():\n        return [YourPlugin()]",
        "- Use numpy/scipy only (and aurora_flow.algorithms); no files, no network, no subprocesses, no prints.",
        "- Reply with the complete module in a single ```python fenced block.",
        "Artifacts (from aurora_flow.contracts):",
    ]
    for artifact in _ARTIFACTS[kind]:
        doc = inspect.getdoc(artifact) or ""
        fields = getattr(artifact, "__dataclass_fields__", {})
        listing = ", ".join(f"{n}: {f.type}" for n, f in fields.items())
        parts.append(f"- {artifact.__name__}({listing})\n  {doc}")
    parts.append("The judge imports the module, checks the contract, runs it on a small heat-plate fixture, and "
                 "checks dimensions, stability and the stage's named physics checks.")
    return "\n".join(parts)


_CODE_FENCE = re.compile(r"```(?:python|py)?[ \t]*\n(.*?)```", re.DOTALL)


def extract_code(reply: str) -> str:
    """The module in a reply: the longest fenced python block, else the whole reply."""
    blocks = _CODE_FENCE.findall(reply)
    return (max(blocks, key=len) if blocks else reply).strip() + "\n"


# --------------------------------------------------------------------------- loop


_SELF_CHECK = ("Work as a single agent: plan the module, write it, and check it yourself before replying — "
               "it must import, satisfy the contract, run on a small fixture with the shapes the contract "
               "promises and finite values, be stable (Re λ < 0, or ρ(A_d) < 1 for a discrete model), and pass "
               "the stage's physics checks. You get no feedback and no second attempt; reply once, with the "
               "final module.")


def single_agent_messages(task: CodeTask) -> list[dict[str, str]]:
    """Ablation A: contract, requirement and the judge's criteria in one monolithic request."""
    return [{"role": "user", "content": f"{contract_prompt(task.kind)}\n\nWrite the {task.kind} plugin named "
                                        f"{task.name!r}.\n{task.requirement}\n\n{_SELF_CHECK}"}]


def run_code_agent(task: CodeTask, client: LLMClient, *, max_iterations: int = 4, judge_revision: bool = True,
                   single_agent: bool = False, limits: Limits = Limits(),
                   store_dir: str | Path | None = None, allow_weak_sandbox: bool = False) -> CodeAgentResult:
    """Generate → judge → revise → summary for ``task`` (see module docstring; ablations A and C)."""
    if task.kind not in KINDS:
        raise ValueError(f"unknown plugin kind {task.kind!r} (kinds: {', '.join(KINDS)})")
    if hasattr(client.backend, "reset"):
        client.backend.reset()
    start = time.perf_counter()
    messages: list[dict[str, str]] = [
        {"role": "system", "content": contract_prompt(task.kind)},
        {"role": "user", "content": f"Write the {task.kind} plugin named {task.name!r}.\n{task.requirement}"},
    ]
    if single_agent:
        messages = single_agent_messages(task)
    result = CodeAgentResult(task, "failed", judge_revision=judge_revision and not single_agent,
                             single_agent=single_agent)
    rounds = max_iterations if judge_revision and not single_agent else 1
    for index in range(rounds):
        phase = "single_agent" if single_agent else ("generate" if index == 0 else "revise")
        n_before = len(client.records)
        t0 = time.perf_counter()
        try:
            reply = client.text(messages, purpose=f"code:{task.name}:{phase}{index}")
        except LLMError as exc:
            result.iterations.append(_iteration(index, phase, client.records[n_before:], time.perf_counter() - t0,
                                                0.0, False, ("llm",), "", str(exc)))
            break
        llm_seconds = time.perf_counter() - t0
        source = extract_code(reply)
        verdict = judge_module(source, task.kind, task.name, task.fixture, limits, allow_weak_sandbox)
        digest = hashlib.sha256(source.encode()).hexdigest()
        failed = tuple(c.name for c in verdict.failed())
        result.iterations.append(_iteration(index, phase, client.records[n_before:], llm_seconds,
                                            verdict.seconds, verdict.passed, failed, digest,
                                            _sandbox_note(verdict), verdict.isolation))
        result.source, result.sha256, result.checks = source, digest, list(verdict.checks)
        if verdict.passed:
            result.status = "validated"
            break
        messages = messages + [
            {"role": "assistant", "content": reply},
            {"role": "user", "content": _revision_request(verdict)},
        ]
    result.calls = list(client.records)
    if result.ok and store_dir is not None:
        result.module_path = str(store_module(result.source, store_dir))
    result.seconds = time.perf_counter() - start
    return result


def _iteration(index: int, phase: str, records: list[CallRecord], llm_seconds: float, judge_seconds: float,
               passed: bool, failed: tuple[str, ...], digest: str, error: str = "", isolation: str = "") -> Iteration:
    t = totals(records)
    return Iteration(index, phase, t["calls"], t["prompt_tokens"], t["completion_tokens"], llm_seconds,
                     judge_seconds, passed, failed, digest, error, isolation)


def _sandbox_note(verdict: Verdict) -> str:
    sandbox = verdict.sandbox
    return sandbox.failure() if sandbox is not None and not sandbox.ok and (sandbox.limit or sandbox.violations) else ""


def _revision_request(verdict: Verdict) -> str:
    return ("The judge rejected the module. Failed checks:\n" + verdict.feedback() +
            "\n\nFind the root cause of each failure, then reply with the complete corrected module "
            "in a single ```python block.")


# --------------------------------------------------------------------------- summary


def store_module(source: str, store_dir: str | Path) -> Path:
    """Write ``source`` as ``<store_dir>/<sha256>.py`` (content-addressed; idempotent)."""
    digest = hashlib.sha256(source.encode()).hexdigest()
    path = Path(store_dir) / f"{digest}.py"
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists():
        path.write_text(source, encoding="utf-8")
    return path


def register_validated(result: CodeAgentResult, registry: Any, limits: Limits = Limits(),
                       allow_weak_sandbox: bool = False) -> list[Any]:
    """Register a *validated* module's sandboxed stand-in in ``registry`` (the module itself runs
    only in its worker; the stored file must still hash to the judged content)."""
    if not result.ok or not result.module_path:
        raise ValueError("only a validated, stored module can be registered")
    path = Path(result.module_path)
    if hashlib.sha256(path.read_bytes()).hexdigest() != result.sha256:
        raise ValueError(f"{path} does not match the judged content hash {result.sha256}")
    module = generated.GeneratedModule(result.task.kind, result.task.name, path.read_text(encoding="utf-8"),
                                       result.sha256, limits)
    plugin = generated.plugin_of(module, allow_weak=allow_weak_sandbox)
    return registry.register_module(generated.as_module(plugin, result.sha256), distribution="<generated>",
                                    entry_point=result.sha256[:16])
