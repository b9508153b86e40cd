"""LLM plumbing shared by the Central Agent and the Code Agent (no provider code here).

- :class:`CallRecord`: one backend call — backend, model, tokens, cost, seconds, attempts,
  whether it came from the cache, error (redacted) — the paper's cost table sums these.
- :func:`request_key`: the cache/replay key, SHA-256 of (backend, model, messages, sampling).
- :class:`LLMCache`: replies stored in the pipeline's result directory (diskcache, key
  prefix ``aurora-llm/v1``, beside the stage results).
- :class:`Transcript`: every (request key, messages, reply) of a run as JSON lines, so the
  ``replay`` backend can re-run it offline, exactly.
- :func:`json_with_repair`: ask for JSON, validate with a pydantic model, and on invalid
  output send the validation error back for a bounded number of repair attempts.
- :func:`redact`: API keys never leave the process — every string written to a record,
  transcript, cache entry or log passes through it. Keys are read from the environment only
  (litellm's usual variables, e.g. ``OPENAI_API_KEY``); no params model has a key field.
- :class:`LLMClient`: a backend plus params, cache and transcript; what the agents call.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

Message = Mapping[str, str]  # {"role": "system" | "user" | "assistant", "content": "..."}
M = TypeVar("M", bound=BaseModel)

CACHE_PREFIX = "aurora-llm/v1"
SAMPLING_KEYS = ("temperature", "top_p", "seed", "max_tokens")
_SECRET_NAME = re.compile(r"(API_KEY|APIKEY|_TOKEN|_SECRET|SECRET_KEY|ACCESS_KEY|PASSWORD)$", re.IGNORECASE)


class LLMError(RuntimeError):
    """A backend call failed for good (after retries), or the reply never became valid."""


class LLMUnavailable(LLMError):
    """The backend could not be reached or timed out after its retries (candidate for fallback)."""


class LLMInvalidReply(LLMError):
    """The reply did not become valid within the repair attempts (candidate for fallback)."""


# --------------------------------------------------------------------------- secrets


def secret_values(environ: Mapping[str, str] | None = None) -> list[str]:
    """Values of environment variables whose names look like credentials (len ≥ 8)."""
    env = os.environ if environ is None else environ
    return sorted({v for k, v in env.items() if _SECRET_NAME.search(k) and len(v) >= 8}, key=len, reverse=True)


def redact(text: str) -> str:
    """``text`` with every credential value from the environment replaced by ``[REDACTED]``."""
    for value in secret_values():
        text = text.replace(value, "[REDACTED]")
    return text


def redact_obj(obj: Any) -> Any:
    """:func:`redact` applied to every string inside a JSON-like object."""
    if isinstance(obj, str):
        return redact(obj)
    if isinstance(obj, dict):
        return {k: redact_obj(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [redact_obj(v) for v in obj]
    return obj


# --------------------------------------------------------------------------- records


@dataclass(frozen=True)
class CallRecord:
    """One LLM backend call (or cache hit), JSON-ready for run.json and the cost table."""

    backend: str
    model: str
    purpose: str = ""
    key: str = ""
    prompt_tokens: int = 0
    completion_tokens: int = 0
    cost_usd: float | None = None
    seconds: float = 0.0
    attempts: int = 1
    cached: bool = False
    ok: bool = True
    error: str = ""

    @property
    def total_tokens(self) -> int:
        return self.prompt_tokens + self.completion_tokens

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["total_tokens"] = self.total_tokens
        out["error"] = redact(self.error)
        return out


def totals(records: Sequence[CallRecord]) -> dict[str, Any]:
    """Calls (excluding cache hits), tokens, cost and seconds summed over ``records``."""
    live = [r for r in records if not r.cached]
    costs = [r.cost_usd for r in live if r.cost_usd is not None]
    return {
        "calls": len(live),
        "cache_hits": len(records) - len(live),
        "prompt_tokens": sum(r.prompt_tokens for r in live),
        "completion_tokens": sum(r.completion_tokens for r in live),
        "total_tokens": sum(r.total_tokens for r in live),
        "cost_usd": sum(costs) if costs else None,
        "seconds": round(sum(r.seconds for r in live), 6),
    }


def sampling_of(params: Any) -> dict[str, Any]:
    """The sampling parameters (temperature, top_p, seed, max_tokens) a params model sets."""
    return {k: getattr(params, k) for k in SAMPLING_KEYS if getattr(params, k, None) is not None}


def request_key(backend: str, model: str, messages: Sequence[Message], sampling: Mapping[str, Any]) -> str:
    """SHA-256 of the canonical JSON of (backend, model, messages, sampling params)."""
    doc = {
        "backend": backend,
        "model": model,
        "messages": [{"role": m["role"], "content": m["content"]} for m in messages],
        "sampling": {k: sampling[k] for k in sorted(sampling)},
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True, ensure_ascii=False).encode()).hexdigest()


# --------------------------------------------------------------------------- cache and transcript


class LLMCache:
    """LLM replies in the pipeline cache directory (a diskcache store shared with the results)."""

    def __init__(self, directory: str | Path) -> None:
        import diskcache

        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self._store = diskcache.Cache(str(self.directory), timeout=60, size_limit=2**40)

    def get(self, key: str) -> dict[str, Any] | None:
        try:
            return self._store.get(f"{CACHE_PREFIX}/{key}", default=None, retry=True)
        except Exception:  # noqa: BLE001 - an unreadable row is a miss
            return None

    def put(self, key: str, reply: str, record: CallRecord) -> None:
        entry = {"reply": redact(reply), "record": record.to_dict(), "created": time.time()}
        self._store.set(f"{CACHE_PREFIX}/{key}", entry, retry=True)

    def close(self) -> None:
        self._store.close()


class Transcript:
    """JSON-lines log of a run's LLM exchanges: ``{key, backend, model, sampling, messages, reply, record}``.

    A transcript written with a live backend is the input of the ``replay`` backend.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()

    def append(self, key: str, backend: str, model: str, sampling: Mapping[str, Any], messages: Sequence[Message],
               reply: str, record: CallRecord) -> None:
        entry = {"key": key, "backend": backend, "model": model, "sampling": dict(sampling),
                 "messages": [dict(m) for m in messages], "reply": reply, "record": record.to_dict()}
        line = json.dumps(redact_obj(entry), ensure_ascii=False)
        with self._lock, self.path.open("a", encoding="utf-8") as fh:
            fh.write(line + "\n")

    @staticmethod
    def load(path: str | Path) -> list[dict[str, Any]]:
        with Path(path).open(encoding="utf-8") as fh:
            return [json.loads(line) for line in fh if line.strip()]


# --------------------------------------------------------------------------- JSON replies


_FENCE = re.compile(r"```(?:json|JSON)?\s*\n(.*?)```", re.DOTALL)


def extract_json(text: str) -> Any:
    """The JSON value in a reply: the whole text, a fenced ```json block, or the outermost {...}."""
    candidates = [text.strip()]
    candidates += [m.group(1).strip() for m in _FENCE.finditer(text)]
    start, end = text.find("{"), text.rfind("}")
    if 0 <= start < end:
        candidates.append(text[start:end + 1])
    error: Exception | None = None
    for candidate in candidates:
        try:
            return json.loads(candidate)
        except json.JSONDecodeError as exc:
            error = error or exc
    raise ValueError(f"reply is not valid JSON ({error})")


def schema_instruction(schema: type[BaseModel]) -> str:
    """The instruction appended to a JSON request: reply with one object matching this schema."""
    return ("Reply with a single JSON object and nothing else, matching this JSON Schema:\n"
            + json.dumps(schema.model_json_schema(), indent=1))


def json_with_repair(text_fn: Callable[[list[dict[str, str]], str], str], messages: Sequence[Message],
                     schema: type[M], repair_retries: int, purpose: str = "") -> tuple[M, int]:
    """Ask ``text_fn`` for JSON matching ``schema``; feed back parse/validation errors, at most
    ``repair_retries`` times. Returns (validated instance, number of repairs used)."""
    convo = [dict(m) for m in messages]
    convo[-1] = {"role": convo[-1]["role"], "content": convo[-1]["content"] + "\n\n" + schema_instruction(schema)}
    for attempt in range(repair_retries + 1):
        reply = text_fn(convo, purpose if attempt == 0 else f"{purpose}:repair{attempt}")
        try:
            return schema.model_validate(extract_json(reply)), attempt
        except (ValueError, ValidationError) as exc:
            problem = str(exc)
            if attempt == repair_retries:
                raise LLMInvalidReply(f"{purpose or 'reply'} still invalid after {repair_retries} repair attempt(s): "
                               f"{redact(problem)[:2000]}") from None
            convo = convo + [{"role": "assistant", "content": reply},
                             {"role": "user", "content": f"Your reply was invalid: {problem[:2000]}\n"
                                                         "Reply again with only the corrected JSON object."}]
    raise AssertionError("unreachable")


# --------------------------------------------------------------------------- client


@dataclass
class LLMClient:
    """A backend with its params, the LLM cache and a transcript: what the agents talk to.

    ``text`` and ``json`` go through the cache (key: :func:`request_key`) and log every exchange to
    the transcript; ``records`` accumulates one :class:`CallRecord` per call or cache hit.
    Backends answering structured questions natively (``rule_based``) are called directly by ``json``.
    """

    backend: Any
    params: Any
    cache: LLMCache | None = None
    transcript: Transcript | None = None
    records: list[CallRecord] = field(default_factory=list)

    @property
    def model(self) -> str:
        return str(getattr(self.params, "model", "") or self.backend.name)

    @property
    def writes_code(self) -> bool:
        return bool(getattr(self.backend, "writes_code", False))

    def text(self, messages: Sequence[Message], purpose: str = "") -> str:
        sampling = sampling_of(self.params)
        key = request_key(self.backend.name, self.model, messages, sampling)
        if self.cache is not None:
            hit = self.cache.get(key)
            if hit is not None:
                self.records.append(CallRecord(self.backend.name, self.model, purpose, key, cached=True))
                if self.transcript is not None:
                    self.transcript.append(key, self.backend.name, self.model, sampling, messages, hit["reply"],
                                           self.records[-1])
                return str(hit["reply"])
        try:
            reply, record = self.backend.complete_text(list(messages), self.params)
        except LLMError as exc:
            self.records.append(CallRecord(self.backend.name, self.model, purpose, key, ok=False,
                                           error=redact(str(exc)), attempts=getattr(exc, "attempts", 1)))
            raise
        record = replace(record, purpose=purpose, key=key)
        self.records.append(record)
        if self.cache is not None:
            self.cache.put(key, reply, record)
        if self.transcript is not None:
            self.transcript.append(key, self.backend.name, self.model, sampling, messages, reply, record)
        return reply

    def json(self, messages: Sequence[Message], schema: type[M], purpose: str = "",
             context: Mapping[str, Any] | None = None) -> M:
        if getattr(self.backend, "structured_native", False):
            value, record = self.backend.complete_json(list(messages), schema, self.params, context or {})
            self.records.append(replace(record, purpose=purpose))
            return value
        retries = int(getattr(self.params, "json_repair_retries", 2))
        value, _ = json_with_repair(lambda convo, p: self.text(convo, p), messages, schema, retries, purpose)
        return value

    def close(self) -> None:
        if self.cache is not None:
            self.cache.close()


# --------------------------------------------------------------------------- open choices


def choice_messages(question: str, options: Sequence[str], context: Mapping[str, Any]) -> list[dict[str, str]]:
    """The chat asking an LLM to fill one ``plugin: auto`` slot (shared by every text backend)."""
    return [
        {"role": "system", "content": "You are the Central Agent of AURORA, choosing methods for reduced-order "
                                      "modelling and control. Answer precisely, with a one-sentence rationale."},
        {"role": "user", "content": f"Question: which {question} should be used?\nOptions: {', '.join(options)}\n"
                                    f"Context: {json.dumps(dict(context), sort_keys=True, default=str)}"},
    ]


def choose_via_json(backend: Any, question: str, options: Sequence[str], context: Mapping[str, Any],
                    params: Any) -> Any:
    """``LLMBackendPlugin.choose`` for a text backend: one validated ``ChoiceReply``."""
    from aurora_flow.agent_schemas import choice_reply_model
    from aurora_flow.contracts import Decision

    messages, schema = choice_messages(question, options, context), choice_reply_model(list(options))
    if getattr(backend, "structured_native", False):
        reply, _ = backend.complete_json(messages, schema, params)
    else:
        reply, _ = complete_json_via_text(backend, messages, schema, params)
    return Decision(question, reply.choice, reply.rationale)


def complete_json_via_text(backend: Any, messages: Sequence[Message], schema: type[M], params: Any) -> tuple[M, Any]:
    """A validated ``schema`` instance from a text backend's :meth:`complete_text`, with bounded
    repair retries on invalid JSON (:func:`json_with_repair`), and one ``CallRecord`` summing the calls."""
    records: list[CallRecord] = []

    def text_fn(convo: list[dict[str, str]], purpose: str) -> str:
        reply, record = backend.complete_text(convo, params)
        records.append(record)
        return reply

    value, _ = json_with_repair(text_fn, messages, schema, int(getattr(params, "json_repair_retries", 2)))
    summary = totals(records)
    last = records[-1]
    return value, CallRecord(last.backend, last.model, prompt_tokens=summary["prompt_tokens"],
                             completion_tokens=summary["completion_tokens"], cost_usd=summary["cost_usd"],
                             seconds=summary["seconds"], attempts=len(records))
