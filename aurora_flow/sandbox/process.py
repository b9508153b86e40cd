"""A sandboxed child process and its supervisor: start, talk to it in frames, bound it, end it.

:class:`SandboxedProcess` starts ``argv`` under :mod:`~aurora_flow.sandbox.isolation` with the
per-process backstops and the pids cgroup of :mod:`~aurora_flow.sandbox.limits`, then
supervises it from two threads of this process:

- a *drain* thread reads the child's stdout and stderr (nothing else does), keeping a
  bounded tail, and kills the tree once their sum passes ``output_mb``;
- a *monitor* thread polls the tree's CPU seconds, resident memory and task count and kills
  the tree when one passes its limit.

With ``channel=True`` the child reads requests on stdin and answers on the descriptor named by
``$AURORA_SANDBOX_ANSWER_FD`` in the frames of
:mod:`~aurora_flow.sandbox.wire`; :meth:`request` writes and reads without blocking, under
the wall-clock limit, and decodes the answer under the message limits — the parent never
trusts more than the frame's bytes. Killing the sandbox's root ends the whole tree: under
bwrap the PID namespace dies with its init, and everything still listed in the pids cgroup
or found under the root is killed as well.
"""

from __future__ import annotations

import json
import os
import selectors
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import aurora_flow.sandbox.isolation as iso
import aurora_flow.sandbox.wire as wire
from aurora_flow.sandbox.guard import MARKER
from aurora_flow.sandbox.limits import Limits, PidsCgroup, ProcessTree

VIOLATION_MARKER = MARKER
ANSWER_FD_ENV = "AURORA_SANDBOX_ANSWER_FD"  # the child writes its answers to this descriptor
_POLL_SECONDS = 0.1
_TAIL_BYTES = 20_000


class SandboxError(RuntimeError):
    """The sandboxed child failed, broke the protocol, or was killed at a limit; ``reason`` says which."""

    def __init__(self, reason: str, result: SandboxResult | None = None) -> None:
        super().__init__(reason)
        self.reason = reason
        self.result = result


@dataclass(frozen=True)
class SandboxResult:
    """How a sandboxed child ended: status, why, the tails of its output, its peak usage."""

    returncode: int | None
    stdout: str
    stderr: str
    seconds: float
    isolation: dict[str, str]
    limit: str = ""  # the limit that killed the tree ('' if none)
    signal: str | None = None
    violations: tuple[dict[str, str], ...] = ()
    peak: dict[str, float] = field(default_factory=dict)

    @property
    def timed_out(self) -> bool:
        return self.limit.startswith("wall-clock")

    @property
    def ok(self) -> bool:
        return self.returncode == 0 and not self.limit and not self.violations

    def failure(self) -> str:
        """One line saying why the run failed ('' if it did not)."""
        if self.limit:
            return f"killed: {self.limit}"
        if self.signal:
            reason = {"SIGXCPU": "CPU time limit", "SIGKILL": "killed", "SIGSEGV": "segmentation fault",
                      "SIGXFSZ": "file size limit"}.get(self.signal, self.signal)
            return f"killed by {self.signal}: {reason}"
        if self.violations:
            return "sandbox violation: " + "; ".join(f"{v['kind']} ({v['detail']})" for v in self.violations)
        if self.returncode != 0:
            tail = [line for line in self.stderr.strip().splitlines() if not line.startswith(VIOLATION_MARKER)][-1:]
            return f"exit status {self.returncode}: {(tail or [''])[0][:300]}"
        return ""

    def to_dict(self) -> dict[str, Any]:
        return {"returncode": self.returncode, "seconds": round(self.seconds, 4), "isolation": self.isolation,
                "limit": self.limit, "signal": self.signal, "violations": list(self.violations),
                "peak": self.peak, "failure": self.failure()}


class SandboxedProcess:
    """One sandboxed child (see module docstring). Use as a context manager or call :meth:`close`."""

    def __init__(self, argv: Sequence[str], limits: Limits = Limits(), *, files: Mapping[str, str] = {},  # noqa: B006
                 channel: bool = False, allow_weak: bool = False) -> None:
        self.limits = limits
        self.isolation = iso.resolve(allow_weak)
        self._job = tempfile.mkdtemp(prefix="aurora-sandbox-")
        for name, text in files.items():
            target = (Path(self._job) / name).resolve()
            if Path(self._job).resolve() not in target.parents:
                raise ValueError(f"sandbox file {name!r} would land outside the sandbox")
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(text, encoding="utf-8")
        workdir = tempfile.mkdtemp(prefix="aurora-sandbox-work-") if not self.isolation.strong else self._job
        self._workdir = workdir
        self._limit = ""
        self._lock = threading.Lock()
        self._out = {1: bytearray(), 2: bytearray()}
        self._out_total = 0
        self._peak = {"cpu_seconds": 0.0, "rss_mb": 0.0, "tasks": 0.0}
        self._cgroup = PidsCgroup.create(limits.processes) if sys.platform.startswith("linux") else None
        self._message_limits = wire.WireLimits(payload_bytes=limits.message_mb * 2**20)
        self._req_w = self._resp_r = -1
        pass_fds: tuple[int, ...] = ()
        stdin: Any = subprocess.DEVNULL
        if channel:
            req_r, self._req_w = os.pipe()
            self._resp_r, resp_w = os.pipe()
            os.set_inheritable(resp_w, True)
            pass_fds, stdin = (resp_w,), req_r
        cmd = iso.command(self.isolation, argv, limits.disk_mb, self._job if self.isolation.strong else None)
        self._start = time.perf_counter()
        env = iso.child_env(self.isolation, workdir, self._job)
        if channel:
            env[ANSWER_FD_ENV] = str(resp_w)
        try:
            self._proc = subprocess.Popen(cmd, cwd=workdir, env=env, stdin=stdin,
                                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, pass_fds=pass_fds,
                                          preexec_fn=self._preexec, start_new_session=True)
        except BaseException:
            for fd in ((req_r, self._req_w, self._resp_r, resp_w) if channel else ()):
                os.close(fd)
            if self._cgroup is not None:
                self._cgroup.remove()
            for path in {self._job, self._workdir}:
                shutil.rmtree(path, ignore_errors=True)
            raise
        if channel:
            os.close(req_r)
            os.close(resp_w)
            os.set_blocking(self._req_w, False)
        self._tree = ProcessTree(self._proc.pid, self._cgroup.path if self._cgroup is not None else None)
        self._done = threading.Event()
        self._threads = [threading.Thread(target=self._drain, daemon=True, name="sandbox-drain"),
                         threading.Thread(target=self._monitor, daemon=True, name="sandbox-monitor")]
        for thread in self._threads:
            thread.start()

    # ------------------------------------------------------------------ supervision

    def _preexec(self) -> None:
        self.limits.preexec()
        if self._cgroup is not None:
            self._cgroup.attach_self()

    def _stop(self, reason: str) -> None:
        with self._lock:
            if not self._limit:
                self._limit = reason
        self.kill()

    def kill(self) -> None:
        """Kill every process of the cgroup and, while the root is not reaped (its pid cannot have
        been reused), of the tree under it and its process group."""
        alive = self._proc.returncode is None
        pids = set(self._tree.pids()) if self._cgroup is not None or alive else set()
        if alive:
            pids |= set(ProcessTree(self._proc.pid).pids())
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        if alive:
            try:
                os.killpg(self._proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass

    def _drain(self) -> None:
        sel = selectors.DefaultSelector()
        for fd, stream in ((1, self._proc.stdout), (2, self._proc.stderr)):
            assert stream is not None
            sel.register(stream, selectors.EVENT_READ, fd)
        cap = self.limits.output_mb * 2**20
        open_streams = 2
        while open_streams:
            for key, _ in sel.select():
                chunk = os.read(key.fileobj.fileno(), 65536)  # type: ignore[union-attr]
                if not chunk:
                    sel.unregister(key.fileobj)
                    open_streams -= 1
                    continue
                buf = self._out[key.data]
                buf += chunk
                del buf[:-_TAIL_BYTES]
                self._out_total += len(chunk)
                if self._out_total > cap:
                    self._stop(f"output limit: more than {self.limits.output_mb} MB on stdout and stderr")
        sel.close()

    def _monitor(self) -> None:
        lim = self.limits
        while not self._done.wait(_POLL_SECONDS):
            if self._proc.poll() is not None:
                return
            use = self._tree.usage()
            self._peak = {"cpu_seconds": max(self._peak["cpu_seconds"], use.cpu_seconds),
                          "rss_mb": max(self._peak["rss_mb"], use.rss_bytes / 2**20),
                          "tasks": max(self._peak["tasks"], use.tasks)}
            if use.cpu_seconds > lim.cpu_seconds:
                self._stop(f"CPU limit: the process tree used {use.cpu_seconds:.1f} s > {lim.cpu_seconds} s")
            elif use.rss_bytes > lim.memory_mb * 2**20:
                self._stop(f"memory limit: the process tree held {use.rss_bytes / 2**20:.0f} MB > {lim.memory_mb} MB")
            elif use.tasks > lim.processes + 8:  # + the sandbox's own init and interpreter threads
                self._stop(f"process limit: {use.tasks} tasks > {lim.processes}")

    # ------------------------------------------------------------------ the channel

    def request(self, message: Any, timeout: float | None = None) -> Any:
        """Send one frame, read one answer (see module docstring); :class:`SandboxError` on any failure."""
        if self._req_w < 0:
            raise RuntimeError("this sandboxed process has no channel")
        if self._limit or self._proc.poll() is not None:
            raise SandboxError(self._reason("the sandboxed worker is no longer running"))
        out = memoryview(wire.dumps(message))
        deadline = time.monotonic() + (self.limits.wall_seconds if timeout is None else timeout)
        try:  # a small request (a policy step) fits the pipe at once: no selector round for it
            out = out[os.write(self._req_w, out):]
        except (BlockingIOError, BrokenPipeError):
            pass
        sel = selectors.DefaultSelector()
        sel.register(self._resp_r, selectors.EVENT_READ)
        if len(out):
            sel.register(self._req_w, selectors.EVENT_WRITE)
        buf = bytearray()
        need: int | None = None
        try:
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    self._stop(f"wall-clock limit: no answer within {self.limits.wall_seconds:g} s")
                    raise SandboxError(self._reason(""))
                for key, _ in sel.select(min(left, 0.5)):
                    if key.fd == self._req_w:
                        try:
                            sent = os.write(self._req_w, out[:65536])
                        except BrokenPipeError:
                            sel.unregister(self._req_w)
                            continue
                        out = out[sent:]
                        if not len(out):
                            sel.unregister(self._req_w)
                        continue
                    chunk = os.read(self._resp_r, 1 << 20)
                    if not chunk:
                        self._proc.wait(timeout=5)
                        raise SandboxError(self._reason("the sandboxed worker ended without answering"))
                    buf += chunk
                    if need is None and len(buf) >= wire.PREFIX_BYTES:
                        try:
                            h, p = wire.frame_lengths(bytes(buf[:wire.PREFIX_BYTES]), self._message_limits)
                        except wire.ProtocolError as exc:
                            self._stop(f"protocol: {exc}")
                            raise SandboxError(self._reason("")) from None
                        need = wire.PREFIX_BYTES + h + p
                        header_end = wire.PREFIX_BYTES + h
                    if need is not None and len(buf) >= need:
                        if len(buf) > need:
                            self._stop("protocol: bytes after the answer")
                            raise SandboxError(self._reason(""))
                        try:
                            return wire.loads(bytes(buf[wire.PREFIX_BYTES:header_end]), bytes(buf[header_end:need]),
                                              self._message_limits)
                        except wire.ProtocolError as exc:
                            self._stop(f"protocol: {exc}")
                            raise SandboxError(self._reason("")) from None
                if self._limit:
                    raise SandboxError(self._reason(""))
        finally:
            sel.close()

    def _reason(self, default: str) -> str:
        if self._limit:
            return f"killed: {self._limit}"
        code = self._proc.poll()
        if code is not None:
            tail = self._stderr_lines()[-1:]
            status = f"signal {signal.Signals(-code).name}" if code < 0 else f"exit status {code}"
            return f"{default} ({status}{': ' + tail[0][:300] if tail else ''})"
        return default

    def _stderr_lines(self) -> list[str]:
        return [line for line in bytes(self._out[2]).decode("utf-8", "replace").splitlines()
                if line.strip() and not line.startswith(VIOLATION_MARKER)]

    # ------------------------------------------------------------------ the end

    def wait(self, timeout: float | None = None) -> SandboxResult:
        """Wait for the child to end (kill it at the wall-clock limit), then clean up."""
        limit = self.limits.wall_seconds if timeout is None else timeout
        try:
            self._proc.wait(timeout=limit)
        except subprocess.TimeoutExpired:
            self._stop(f"wall-clock limit: still running after {limit:g} s")
        return self.close()

    def close(self, grace: float = 2.0) -> SandboxResult:
        """End the child (EOF on its channel, then a kill after ``grace`` seconds) and clean up."""
        if self._req_w >= 0:
            os.close(self._req_w)
            self._req_w = -1
        try:
            self._proc.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            pass
        self.kill()  # whatever is left of the tree, daemons included
        self._proc.wait()
        self._done.set()
        for thread in self._threads:
            thread.join(timeout=5)
        if self._resp_r >= 0:
            os.close(self._resp_r)
            self._resp_r = -1
        if self._cgroup is not None:
            self._cgroup.remove()
        for path in {self._job, self._workdir}:
            shutil.rmtree(path, ignore_errors=True)
        code = self._proc.returncode
        stderr = bytes(self._out[2]).decode("utf-8", "replace")
        return SandboxResult(code, bytes(self._out[1]).decode("utf-8", "replace"), stderr,
                             time.perf_counter() - self._start, self.isolation.to_dict(), self._limit,
                             signal.Signals(-code).name if code is not None and code < 0 else None,
                             _violations(stderr), {k: round(v, 3) for k, v in self._peak.items()})

    def __enter__(self) -> SandboxedProcess:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _violations(stderr: str) -> tuple[dict[str, str], ...]:
    found = []
    for line in stderr.splitlines():
        if line.startswith(VIOLATION_MARKER):
            try:
                found.append(json.loads(line[len(VIOLATION_MARKER):]))
            except json.JSONDecodeError:
                found.append({"kind": "unknown", "detail": line[:200]})
    return tuple(found)


def python_argv(boot: str) -> list[str]:
    """``python -I -B -c BOOT`` where BOOT first puts the parent's package folders on ``sys.path``."""
    prefix = f"import sys\nsys.path[:0] = {iso.child_sys_path()!r}\n"
    return [sys.executable, "-I", "-B", "-c", prefix + boot]


def run_python(source: str, files: Mapping[str, str] = {}, limits: Limits = Limits(),  # noqa: B006
               allow_weak: bool = False) -> SandboxResult:
    """Run the script ``source`` once in a sandbox and return how it ended.

    Its input ``files`` lie read-only in ``$AURORA_SANDBOX_JOB`` (``/job`` under bwrap), which
    is also on ``sys.path``; its cwd is the private writable place. Nothing it writes is read back.
    """
    boot = ("import os, runpy\njob = os.environ['AURORA_SANDBOX_JOB']\nsys.path.insert(0, job)\n"
            "os.chdir(os.environ['HOME'])\nrunpy.run_path(os.path.join(job, '_aurora_main.py'), run_name='__main__')\n")
    proc = SandboxedProcess(python_argv(boot), limits, files={**files, "_aurora_main.py": source}, allow_weak=allow_weak)
    return proc.wait()
