"""``litellm`` LLM backend: any provider litellm supports (OpenAI, Anthropic, Ollama, vLLM, …).

Model and sampling come from the pipeline's ``llm.params`` (``model``, ``temperature``,
``top_p``, ``seed``, ``max_tokens``); a local server is reached through ``api_base`` (e.g.
``http://127.0.0.1:11434`` for Ollama, an OpenAI-compatible ``…/v1`` for vLLM). API keys come
only from the environment, in litellm's usual variables (``OPENAI_API_KEY``,
``ANTHROPIC_API_KEY``, …): there is no key parameter, and every error text is redacted.

Each call: ``timeout`` seconds; on 429, 5xx, timeouts and connection errors up to
``max_retries`` retries with exponential backoff (``backoff``·2^k seconds, capped, or the
server's ``Retry-After``); other errors (authentication, bad request) fail at once. After the
retries :class:`~aurora_flow.llm.LLMUnavailable` is raised, which the Central Agent answers
with its ``fallback`` (the rule-based decision tree). Tokens and cost (litellm's price table,
``None`` for unknown models) are recorded per call.

litellm is imported lazily, only when a call is made (it takes seconds to import), with
``LITELLM_LOCAL_MODEL_COST_MAP=True`` unless the user set it: otherwise litellm downloads a
price list at import, and short processes were seen to abort at exit (exit 134).
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, Literal

from pydantic import Field

from aurora_flow.contracts import Decision, LLMBackendPlugin, PluginParams
from aurora_flow.hookspecs import hookimpl

_RETRYABLE = ("RateLimitError", "InternalServerError", "ServiceUnavailableError", "BadGatewayError", "Timeout",
              "APIConnectionError")


class LiteLLMParams(PluginParams):
    model: str = Field(default="openai/gpt-4o-mini", min_length=1, description="litellm model string")
    api_base: str | None = Field(default=None, description="server URL (local Ollama / vLLM / proxy)")
    temperature: float = Field(default=0.0, ge=0.0, le=2.0)
    top_p: float | None = Field(default=None, gt=0.0, le=1.0)
    seed: int | None = 0
    max_tokens: int | None = Field(default=4096, ge=1)
    timeout: float = Field(default=60.0, gt=0.0, description="seconds per request")
    max_retries: int = Field(default=3, ge=0, description="retries on 429 / 5xx / timeout / connection errors")
    backoff: float = Field(default=1.0, ge=0.0, description="first backoff in seconds, doubled per retry")
    backoff_max: float = Field(default=30.0, ge=0.0)
    json_repair_retries: int = Field(default=2, ge=0, description="repair attempts on invalid JSON replies")
    fallback: Literal["rule_based", "none"] = Field(default="rule_based",
                                                    description="answer of the Central Agent when the LLM is unreachable")


def import_litellm() -> Any:
    """litellm, imported on first use with the local price table (see module docstring)."""
    os.environ.setdefault("LITELLM_LOCAL_MODEL_COST_MAP", "True")
    os.environ.setdefault("LITELLM_TELEMETRY", "False")
    import litellm

    litellm.suppress_debug_info = True
    litellm.telemetry = False
    return litellm


def _retry_after(exc: Exception) -> float | None:
    response = getattr(exc, "response", None)
    headers = getattr(response, "headers", None)
    try:
        value = headers.get("retry-after") if headers is not None else None
        return float(value) if value is not None else None
    except (TypeError, ValueError):
        return None


class LiteLLMBackend(LLMBackendPlugin):
    name: ClassVar[str] = "litellm"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = LiteLLMParams
    description: ClassVar[str] = "any provider through litellm (OpenAI, Anthropic, Ollama, vLLM via api_base)"
    writes_code: ClassVar[bool] = True

    def complete_text(self, messages: Sequence[Mapping[str, str]], params: PluginParams) -> tuple[str, Any]:
        from aurora_flow.llm import CallRecord, LLMError, LLMUnavailable, redact

        assert isinstance(params, LiteLLMParams)
        litellm = import_litellm()
        kwargs: dict[str, Any] = {"model": params.model, "messages": [dict(m) for m in messages],
                                  "timeout": params.timeout, "temperature": params.temperature,
                                  "num_retries": 0, "max_retries": 0}
        for key in ("top_p", "seed", "max_tokens", "api_base"):
            if getattr(params, key) is not None:
                kwargs[key] = getattr(params, key)
        start = time.perf_counter()
        last_error = ""
        for attempt in range(params.max_retries + 1):
            try:
                response = litellm.completion(**kwargs)
            except Exception as exc:  # noqa: BLE001 - classified by litellm's exception names
                kind = type(exc).__name__
                last_error = redact(f"{kind}: {exc}")[:1000]
                if kind not in _RETRYABLE:
                    error = LLMError(f"{params.model}: {last_error}")
                    error.attempts = attempt + 1  # type: ignore[attr-defined]
                    raise error from None
                if attempt < params.max_retries:
                    wait = _retry_after(exc)
                    wait = min(params.backoff * 2**attempt if wait is None else wait, params.backoff_max)
                    time.sleep(wait)
                continue
            text = response.choices[0].message.content or ""
            usage = getattr(response, "usage", None)
            try:
                cost = float(litellm.completion_cost(completion_response=response))
            except Exception:  # noqa: BLE001 - unknown model: no price
                cost = None
            record = CallRecord(self.name, params.model,
                                prompt_tokens=int(getattr(usage, "prompt_tokens", 0) or 0),
                                completion_tokens=int(getattr(usage, "completion_tokens", 0) or 0),
                                cost_usd=cost, seconds=time.perf_counter() - start, attempts=attempt + 1)
            return text, record
        error = LLMUnavailable(f"{params.model}: unavailable after {params.max_retries + 1} attempt(s): {last_error}")
        error.attempts = params.max_retries + 1  # type: ignore[attr-defined]
        raise error

    def choose(self, question: str, options: Sequence[str], context: Mapping[str, Any], params: PluginParams,
               *, cache_dir: str | None = None) -> Decision:
        from aurora_flow.agent_schemas import choice_reply_model
        from aurora_flow.llm import LLMCache, LLMClient, LLMUnavailable, choice_messages

        client = LLMClient(self, params, cache=LLMCache(cache_dir) if cache_dir else None)
        try:
            reply = client.json(choice_messages(question, options, context), choice_reply_model(list(options)),
                                purpose=f"choose:{question}")
            return Decision(question, reply.choice, reply.rationale)
        except LLMUnavailable:
            if getattr(params, "fallback", "none") != "rule_based":
                raise
            from aurora_flow.registry import default_registry

            rule = default_registry().get("llm_backend", "rule_based")
            decision = rule.choose(question, options, context, rule.Params())
            return Decision(question, decision.choice, f"{decision.rationale} (fallback: LLM unavailable)")
        finally:
            client.close()


@hookimpl
def aurora_llm_backends() -> list[LLMBackendPlugin]:
    return [LiteLLMBackend()]
