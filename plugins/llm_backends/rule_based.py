"""``rule_based`` LLM backend: the deterministic, offline decision tree (paper: Scripted Pipeline).

Rules (paper Sec. 3.1, Central and Data Agents):

- excitation matched to the ROM method: PRBS for POD-Galerkin, multisine for DMD, step or
  impulse for balanced truncation — taken from the ROM plugin's ``preferred_excitation``
  when it declares one, falling back to PRBS;
- (later issues extend it to ROM method and controller selection from system metadata).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

from aurora_flow.contracts import Decision, LLMBackendPlugin, NoParams, PluginParams
from aurora_flow.hookspecs import hookimpl

EXCITATION_FOR_METHOD = {
    "pod_galerkin": "prbs",
    "dmdc": "multisine",
    "balanced_truncation": "impulse",
    "sindy": "prbs",
}


class RuleBasedBackend(LLMBackendPlugin):
    name: ClassVar[str] = "rule_based"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = NoParams
    description: ClassVar[str] = "deterministic offline decision tree (the paper's Scripted Pipeline)"

    def choose(self, question: str, options: Sequence[str], context: Mapping[str, Any], params: PluginParams) -> Decision:
        if question == "excitation":
            method = context.get("rom_method", "")
            wanted = context.get("preferred_excitation") or EXCITATION_FOR_METHOD.get(method, "prbs")
            if wanted not in options:
                wanted = "prbs" if "prbs" in options else options[0]
            return Decision(question, wanted, f"excitation {wanted!r} is matched to ROM method {method!r} (Data Agent rule)")
        raise ValueError(f"the rule-based backend has no rule for {question!r}")


@hookimpl
def aurora_llm_backends() -> list[LLMBackendPlugin]:
    return [RuleBasedBackend()]
