"""Run untrusted (LLM-generated) Python in a separate, limited process — never in the caller's.

Each run gets a fresh temporary directory (its cwd and ``HOME``), a child
``python -I -B`` (isolated: no user site, no ``PYTHON*`` variables, no bytecode written) with
an environment reduced to a whitelist (API keys and other credentials are never passed), and:

OS-level containment (holds whatever the code does):

- ``RLIMIT_CPU`` (CPU seconds; SIGXCPU/SIGKILL), ``RLIMIT_AS`` (address space: unbounded
  allocation ends in ``MemoryError``), ``RLIMIT_FSIZE`` (largest file), ``RLIMIT_CORE`` = 0;
- a wall-clock timeout after which the child's whole process group (own session) is killed;
- no network: when the kernel allows unprivileged user namespaces the child runs under
  ``unshare --user --net`` (an empty network namespace: only a down loopback).

In-process guard (a ``sys.addaudithook`` hook armed just before the untrusted module is
imported) — it turns the common mistakes into named violations, but is *not* a security
boundary against deliberately hostile code (e.g. via ``ctypes`` or by tampering with the
judge in the same interpreter):

- creating or connecting sockets → ``network``;
- opening for writing, removing, renaming or creating anything outside the temporary
  directory → ``filesystem``;
- starting processes (``subprocess``, ``os.system``, ``os.exec*``, ``os.fork``, spawn) → ``process``;
- loading native code with ``ctypes`` → ``ctypes``.

A violation raises ``PermissionError`` in the child and is reported on stderr with the
marker :data:`VIOLATION_MARKER`; :class:`SandboxResult` lists them. The files under the
temporary directory are written outside the child only by the parent (the task and the
module); the directory is removed afterwards. Honest limits: reading files (e.g. the
installed packages) is allowed, since the judge needs numpy, scipy and aurora_flow; without
user namespaces, the network block rests on the audit hook alone (reported in
``SandboxResult.network_isolation``).
"""

from __future__ import annotations

import functools
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

VIOLATION_MARKER = "AURORA-SANDBOX-VIOLATION "
RESULT_FILE = "result.json"
_ENV_WHITELIST = ("PATH", "LANG", "LC_ALL", "TZ")

GUARD_SOURCE = r'''
"""Sandbox guard (written by aurora_flow.sandbox): an audit hook, armed by arm()."""
import json as _json
import os as _os
import sys as _sys

ROOT = _os.path.realpath(_os.getcwd())
_ARMED = [False]
_WRITE_FLAGS = _os.O_WRONLY | _os.O_RDWR | _os.O_CREAT | _os.O_APPEND | _os.O_TRUNC
_NET = {"socket.__new__", "socket.connect", "socket.bind", "socket.sendto", "socket.sendmsg", "socket.getaddrinfo",
        "socket.gethostbyname", "socket.gethostbyaddr", "urllib.Request"}
_PROC = {"subprocess.Popen", "os.system", "os.exec", "os.posix_spawn", "os.spawn", "os.fork", "os.forkpty",
         "pty.spawn", "os.startfile"}
_FS_PATH = {"os.remove": 0, "os.rename": 0, "os.rmdir": 0, "os.mkdir": 0, "shutil.rmtree": 0, "os.truncate": 0,
            "os.chmod": 0, "os.chown": 0, "os.symlink": 1, "os.link": 1, "os.utime": 0, "shutil.move": 1,
            "shutil.copyfile": 1}
_CTYPES = {"ctypes.dlopen", "ctypes.dlsym", "ctypes.dlsym/handle"}


def _inside(path):
    try:
        p = _os.path.realpath(_os.fsdecode(path))
    except Exception:
        return False
    return p == ROOT or p.startswith(ROOT + _os.sep)


def _violation(kind, detail):
    _ARMED[0] = False  # reporting must not recurse into the hook
    try:
        _sys.stderr.write("%s%s\n" % (%(marker)r, _json.dumps({"kind": kind, "detail": str(detail)[:300]})))
        _sys.stderr.flush()
    finally:
        _ARMED[0] = True
    raise PermissionError("sandbox: %s blocked (%s)" % (kind, str(detail)[:200]))


def _hook(event, args):
    if not _ARMED[0]:
        return
    if event == "open":
        path, mode, flags = args
        if path is None or isinstance(path, int):
            return
        writing = (isinstance(mode, str) and any(c in mode for c in "wax+")) or bool((flags or 0) & _WRITE_FLAGS)
        if writing and not _inside(path):
            _violation("filesystem", "write to %s" % (path,))
    elif event in _NET:
        _violation("network", event)
    elif event in _PROC:
        _violation("process", event)
    elif event in _FS_PATH:
        target = args[_FS_PATH[event]] if len(args) > _FS_PATH[event] else None
        if target is not None and not isinstance(target, int) and not _inside(target):
            _violation("filesystem", "%s %s" % (event, target))
        if event in ("os.rename", "shutil.move", "shutil.copyfile") and args and not _inside(args[0]):
            _violation("filesystem", "%s %s" % (event, args[0]))
    elif event in _CTYPES:
        _violation("ctypes", event)


_sys.addaudithook(_hook)


def arm():
    """From now on, the hook enforces the rules (the trusted imports are done)."""
    _ARMED[0] = True
'''.replace("%(marker)r", repr(VIOLATION_MARKER))


@dataclass(frozen=True)
class Limits:
    """Resource limits of one sandboxed run."""

    cpu_seconds: int = 30
    wall_seconds: float = 60.0
    memory_mb: int = 2048
    file_size_mb: int = 64


@dataclass(frozen=True)
class SandboxResult:
    """What happened in the child: exit status, why it stopped, violations, its JSON result."""

    returncode: int | None
    stdout: str
    stderr: str
    seconds: float
    timed_out: bool = False
    signal: str | None = None
    violations: tuple[dict[str, str], ...] = ()
    result: Any = None
    network_isolation: str = "audit-hook"
    files: tuple[str, ...] = field(default_factory=tuple)

    @property
    def ok(self) -> bool:
        return self.returncode == 0 and not self.timed_out and not self.violations

    def failure(self) -> str:
        """One line saying why the run failed ('' if it did not)."""
        if self.timed_out:
            return "killed: wall-clock timeout"
        if self.signal:
            reason = {"SIGXCPU": "CPU time limit", "SIGKILL": "killed (CPU or memory limit)",
                      "SIGSEGV": "segmentation fault", "SIGXFSZ": "file size limit"}.get(self.signal, self.signal)
            return f"killed by {self.signal}: {reason}"
        if self.violations:
            return "sandbox violation: " + "; ".join(f"{v['kind']} ({v['detail']})" for v in self.violations)
        if self.returncode != 0:
            tail = self.stderr.strip().splitlines()[-1:] or [""]
            return f"exit status {self.returncode}: {tail[0][:300]}"
        return ""


@functools.cache
def _unshare_prefix() -> tuple[str, ...]:
    """``unshare --user --net`` if unprivileged network namespaces work here, else ()."""
    exe = shutil.which("unshare")
    if exe is None or not sys.platform.startswith("linux"):
        return ()
    try:
        probe = subprocess.run([exe, "--user", "--net", "true"], capture_output=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return ()
    return (exe, "--user", "--net", "--") if probe.returncode == 0 else ()


def _limit(limits: Limits) -> Any:
    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_CPU, (limits.cpu_seconds, limits.cpu_seconds + 1))
        mem = limits.memory_mb * 2**20
        resource.setrlimit(resource.RLIMIT_AS, (mem, mem))
        size = limits.file_size_mb * 2**20
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))

    return apply


def _child_env(workdir: str) -> dict[str, str]:
    env = {k: os.environ[k] for k in _ENV_WHITELIST if k in os.environ}
    env.update({"HOME": workdir, "TMPDIR": workdir, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
                "MKL_NUM_THREADS": "1", "MPLBACKEND": "Agg", "MPLCONFIGDIR": workdir, "PYTHONHASHSEED": "0"})
    return env


def _violations(stderr: str) -> tuple[dict[str, str], ...]:
    found = []
    for line in stderr.splitlines():
        if line.startswith(VIOLATION_MARKER):
            try:
                found.append(json.loads(line[len(VIOLATION_MARKER):]))
            except json.JSONDecodeError:
                found.append({"kind": "unknown", "detail": line[:200]})
    return tuple(found)


def run_python(main_source: str, files: Mapping[str, str] = {}, limits: Limits = Limits(),  # noqa: B006
               args: Sequence[str] = ()) -> SandboxResult:
    """Run ``main_source`` (a script; it may ``import _aurora_guard`` and call ``arm()``) in a
    fresh temporary directory holding ``files`` (name → text), under ``limits``.

    The script's JSON result, if it writes ``result.json`` in its cwd, is returned parsed.
    """
    workdir = tempfile.mkdtemp(prefix="aurora-sandbox-")
    try:
        root = Path(workdir)
        (root / "_aurora_guard.py").write_text(GUARD_SOURCE, encoding="utf-8")
        for name, text in files.items():
            target = (root / name).resolve()
            if root.resolve() not in target.parents:
                raise ValueError(f"sandbox file {name!r} would land outside the sandbox")
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(text, encoding="utf-8")
        boot = "import sys, os\nsys.path.insert(0, os.getcwd())\nimport _aurora_guard\n" + main_source
        (root / "_aurora_main.py").write_text(boot, encoding="utf-8")
        prefix = _unshare_prefix()
        cmd = [*prefix, sys.executable, "-I", "-B", str(root / "_aurora_main.py"), *args]
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, cwd=workdir, env=_child_env(workdir), stdin=subprocess.DEVNULL,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, errors="replace",
                                preexec_fn=_limit(limits), start_new_session=True)
        timed_out = False
        try:
            stdout, stderr = proc.communicate(timeout=limits.wall_seconds)
        except subprocess.TimeoutExpired:
            timed_out = True
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            stdout, stderr = proc.communicate()
        seconds = time.perf_counter() - start
        code = proc.returncode
        sig = signal.Signals(-code).name if code is not None and code < 0 else None
        result = None
        result_path = root / RESULT_FILE
        if result_path.is_file():
            try:
                result = json.loads(result_path.read_text(encoding="utf-8"))
            except (OSError, json.JSONDecodeError, UnicodeDecodeError):
                result = None
        files_left = tuple(sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()))
        return SandboxResult(code, stdout[-20000:], stderr[-20000:], seconds, timed_out, sig, _violations(stderr),
                             result, "network-namespace" if prefix else "audit-hook", files_left)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
