"""An audit hook in the sandboxed child: an early warning for honest mistakes, not a boundary.

Armed (:func:`arm`) once the trusted imports are done, it turns the common mistakes of
generated code into named violations on stderr (marker ``AURORA-SANDBOX-VIOLATION``) and a
``PermissionError``: sockets (``network``), writes outside the working directory
(``filesystem``), new processes (``process``) and ``ctypes`` loading (``ctypes``). It runs in
the same interpreter as the code it watches, so hostile code can evade or disarm it; what
contains such code is the OS isolation and the tree limits around the process
(:mod:`aurora_flow.sandbox.isolation`, :mod:`aurora_flow.sandbox.limits`).
"""

from __future__ import annotations

import json
import os
import sys
from typing import Any

MARKER = "AURORA-SANDBOX-VIOLATION "
_STATE = {"armed": False, "root": ""}
_WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_TRUNC
_NET = {"socket.__new__", "socket.connect", "socket.bind", "socket.sendto", "socket.sendmsg", "socket.getaddrinfo",
        "socket.gethostbyname", "socket.gethostbyaddr", "urllib.Request"}
_PROC = {"subprocess.Popen", "os.system", "os.exec", "os.posix_spawn", "os.spawn", "os.fork", "os.forkpty",
         "pty.spawn"}
_FS_PATH = {"os.remove": 0, "os.rename": 0, "os.rmdir": 0, "os.mkdir": 0, "shutil.rmtree": 0, "os.truncate": 0,
            "os.chmod": 0, "os.chown": 0, "os.symlink": 1, "os.link": 1, "os.utime": 0, "shutil.move": 1,
            "shutil.copyfile": 1}
_CTYPES = {"ctypes.dlopen", "ctypes.dlsym", "ctypes.dlsym/handle"}


def _inside(path: Any) -> bool:
    try:
        p = os.path.realpath(os.fsdecode(path))
    except (TypeError, ValueError):
        return False
    root = _STATE["root"]
    return p == root or p.startswith(root + os.sep)


def _violation(kind: str, detail: str) -> None:
    _STATE["armed"] = False  # reporting must not recurse into the hook
    try:
        sys.stderr.write(MARKER + json.dumps({"kind": kind, "detail": detail[:300]}) + "\n")
        sys.stderr.flush()
    finally:
        _STATE["armed"] = True
    raise PermissionError(f"sandbox: {kind} blocked ({detail[:200]})")


def _hook(event: str, args: tuple[Any, ...]) -> None:
    if not _STATE["armed"]:
        return
    if event == "open":
        path, mode, flags = args
        if path is None or isinstance(path, int):
            return
        writing = (isinstance(mode, str) and any(c in mode for c in "wax+")) or bool((flags or 0) & _WRITE_FLAGS)
        if writing and not _inside(path):
            _violation("filesystem", f"write to {path}")
    elif event in _NET:
        _violation("network", event)
    elif event in _PROC:
        _violation("process", event)
    elif event in _FS_PATH:
        index = _FS_PATH[event]
        target = args[index] if len(args) > index else None
        if target is not None and not isinstance(target, int) and not _inside(target):
            _violation("filesystem", f"{event} {target}")
    elif event in _CTYPES:
        _violation("ctypes", event)


def arm() -> None:
    """Install (once) and arm the hook; writes are allowed under the current directory."""
    if not _STATE["root"]:
        _STATE["root"] = os.path.realpath(os.getcwd())
        sys.addaudithook(_hook)
    _STATE["armed"] = True


def disarm() -> None:
    """Stop enforcing (the worker's own replies and imports of trusted modules)."""
    _STATE["armed"] = False
