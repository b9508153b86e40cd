"""A scripted OpenAI-compatible chat-completions server on 127.0.0.1 (ephemeral port), for tests.

Each POST to ``/v1/chat/completions`` (or ``/chat/completions``) takes the next scripted step:

- ``{"content": "..."}`` — a normal reply with that message text (usage from word counts);
- ``{"status": 429}`` (or any 4xx/5xx) — an error response with an OpenAI-style error body;
- ``{"sleep": 2.0, "content": ...}`` — wait before replying (client timeouts);
- ``{"raw": "..."}`` — a 200 response whose body is the raw text (a broken server).

When the script is exhausted the last step repeats. Every request body is kept in
``requests`` (with its headers), so tests can assert what was sent — and what was not.
"""

from __future__ import annotations

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any


class FakeOpenAIServer:
    def __init__(self, script: list[dict[str, Any]] | None = None) -> None:
        self.script: list[dict[str, Any]] = list(script or [])
        self.requests: list[dict[str, Any]] = []
        self.headers: list[dict[str, str]] = []
        self._lock = threading.Lock()
        self._index = 0
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: Any) -> None:  # quiet
                pass

            def do_POST(self) -> None:  # noqa: N802
                length = int(self.headers.get("Content-Length", 0))
                body = json.loads(self.rfile.read(length) or b"{}")
                step = server._next(body, dict(self.headers))
                if "sleep" in step:
                    time.sleep(step["sleep"])
                status = int(step.get("status", 200))
                if "raw" in step:
                    payload = step["raw"].encode()
                elif status != 200:
                    payload = json.dumps({"error": {"message": step.get("message", f"scripted {status}"),
                                                    "type": "scripted", "code": status}}).encode()
                else:
                    content = step.get("content", "")
                    prompt = sum(len(str(m.get("content", "")).split()) for m in body.get("messages", []))
                    completion = len(content.split())
                    payload = json.dumps({
                        "id": f"chatcmpl-{len(server.requests)}", "object": "chat.completion",
                        "created": int(time.time()), "model": body.get("model", "fake"),
                        "choices": [{"index": 0, "finish_reason": "stop",
                                     "message": {"role": "assistant", "content": content}}],
                        "usage": {"prompt_tokens": prompt, "completion_tokens": completion,
                                  "total_tokens": prompt + completion},
                    }).encode()
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", "application/json")
                    if status == 429:
                        self.send_header("Retry-After", "0")
                    self.send_header("Content-Length", str(len(payload)))
                    self.end_headers()
                    self.wfile.write(payload)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (timeout)

        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._httpd.daemon_threads = True
        self.port = self._httpd.server_address[1]
        self._thread = threading.Thread(target=self._httpd.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)

    @property
    def api_base(self) -> str:
        return f"http://127.0.0.1:{self.port}/v1"

    def _next(self, body: dict[str, Any], headers: dict[str, str]) -> dict[str, Any]:
        with self._lock:
            self.requests.append(body)
            self.headers.append(headers)
            if not self.script:
                return {"content": "{}"}
            step = self.script[min(self._index, len(self.script) - 1)]
            self._index += 1
            return step

    def push(self, *steps: dict[str, Any]) -> None:
        with self._lock:
            self.script = self.script[: self._index] + list(steps) if self._index < len(self.script) else list(steps)
            if self._index >= len(self.script) - len(steps):
                self.script = list(steps)
                self._index = 0

    def __enter__(self) -> FakeOpenAIServer:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._httpd.shutdown()
        self._httpd.server_close()
