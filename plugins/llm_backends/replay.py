"""``replay`` LLM backend: answers from a recorded transcript, offline and exactly.

A run made with a live backend writes a transcript (JSON lines, :class:`aurora_flow.llm.Transcript`)
of every request and reply. Given the same pipeline, the agents send the same requests in the
same order; this backend looks each request up by its key — SHA-256 of the *recorded*
(backend, model, sampling) and the messages sent now — and returns the recorded reply.
Repeated identical requests replay their replies in recorded order (the last one repeats).
A request that was never recorded is an error (``strict``), so a replay cannot silently
diverge from the original run. Recorded failures are not replayed: the transcript holds
replies only, so a run that fell back after an outage replays the successful calls.
"""

from __future__ import annotations

from collections import defaultdict, deque
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar

from pydantic import Field

from aurora_flow.contracts import Decision, LLMBackendPlugin, PluginParams
from aurora_flow.hookspecs import hookimpl


class ReplayParams(PluginParams):
    transcript: str = Field(min_length=1, description="path of the transcript (JSON lines) to replay")
    json_repair_retries: int = Field(default=2, ge=0, description="must match the recorded run")


class _Tape:
    def __init__(self, path: Path) -> None:
        from aurora_flow.llm import Transcript

        entries = Transcript.load(path)
        self.replies: dict[str, deque[str]] = defaultdict(deque)
        self.origins: list[tuple[str, str, dict[str, Any]]] = []
        for entry in entries:
            self.replies[entry["key"]].append(entry["reply"])
            origin = (entry["backend"], entry["model"], entry.get("sampling", {}))
            if origin not in self.origins:
                self.origins.append(origin)


class ReplayBackend(LLMBackendPlugin):
    name: ClassVar[str] = "replay"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = ReplayParams
    description: ClassVar[str] = "answers from a recorded transcript (exact offline re-run)"
    writes_code: ClassVar[bool] = True

    def __init__(self) -> None:
        self._tapes: dict[tuple[str, float], _Tape] = {}

    def _tape(self, path: str) -> _Tape:
        p = Path(path).resolve()
        key = (str(p), p.stat().st_mtime)
        if key not in self._tapes:
            self._tapes[key] = _Tape(p)
        return self._tapes[key]

    def complete_text(self, messages: Sequence[Mapping[str, str]], params: PluginParams) -> tuple[str, Any]:
        from aurora_flow.llm import CallRecord, LLMError, request_key

        assert isinstance(params, ReplayParams)
        tape = self._tape(params.transcript)
        for backend, model, sampling in tape.origins:
            key = request_key(backend, model, messages, sampling)
            queue = tape.replies.get(key)
            if queue:
                reply = queue.popleft() if len(queue) > 1 else queue[0]
                return reply, CallRecord(self.name, f"replay:{model}")
        raise LLMError(f"replay: no recorded reply for this request in {params.transcript} "
                       "(the pipeline or prompts changed since the recording)")

    def choose(self, question: str, options: Sequence[str], context: Mapping[str, Any], params: PluginParams,
               *, cache_dir: str | None = None) -> Decision:
        from aurora_flow.llm import choose_via_json

        return choose_via_json(self, question, options, context, params)

    def reset(self) -> None:
        """Forget the loaded transcripts (the next call starts every tape from its beginning)."""
        self._tapes.clear()


@hookimpl
def aurora_llm_backends() -> list[LLMBackendPlugin]:
    return [ReplayBackend()]
