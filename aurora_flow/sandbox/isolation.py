"""OS-level isolation of a sandboxed child: bubblewrap, or an explicitly accepted weak fallback.

Under bubblewrap (``bwrap``, Debian package ``bubblewrap``) the child gets new user, PID, IPC,
UTS, network, cgroup and mount namespaces (``--unshare-all``), runs as uid/gid 65534 in its
user namespace with every capability dropped and no further user namespaces, in a new
session that dies with its parent. Its filesystem is built from nothing:

- read-only: ``/usr`` (and the ``/bin``, ``/lib*`` links), the interpreter's prefixes and
  site-packages, and only the package directories of ``aurora_flow`` and of the registered
  plugins (not the folders around them, where a ``.env`` may lie); ``/job`` holds the run's
  input files, read-only;
- writable: a private tmpfs of ``disk_mb`` at ``/tmp`` (cwd and ``HOME``); nothing of it is
  visible to the host. The root and ``/dev`` are remounted read-only, so nothing else is
  writable (an unbounded tmpfs there would bypass the disk limit);
- a fresh ``/proc`` (only the sandbox's own processes: no parent ``environ`` to read) and a
  minimal ``/dev``; no host ``/run`` or ``/tmp``, hence no host Unix sockets, and an empty
  network namespace (abstract sockets included).

Where bwrap cannot run, :func:`resolve` refuses unless the caller accepts the weak sandbox
(``allow_weak=True``, the CLI's ``--allow-weak-sandbox``, or ``AURORA_ALLOW_WEAK_SANDBOX=1``):
then the child runs with the tree limits and, when unprivileged user namespaces work,
``unshare --user --net``, but sees the host filesystem — reported as ``isolation: weak``.
"""

from __future__ import annotations

import functools
import importlib.metadata
import importlib.util
import os
import shutil
import site
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

BWRAP_ENV = "AURORA_BWRAP"  # path of the bwrap binary (default: found on PATH)
WEAK_ENV = "AURORA_ALLOW_WEAK_SANDBOX"
JOB_DIR = "/job"
WORK_DIR = "/tmp"
_ENV_WHITELIST = ("PATH", "LANG", "LC_ALL", "TZ", "OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")


class SandboxUnavailable(RuntimeError):
    """bubblewrap cannot run here and the weak sandbox was not accepted."""


@dataclass(frozen=True)
class Isolation:
    """How a child is isolated: ``"bwrap"`` or ``"weak"``, and why (for the run's report)."""

    mode: str
    detail: str

    @property
    def strong(self) -> bool:
        return self.mode == "bwrap"

    def to_dict(self) -> dict[str, str]:
        return {"mode": self.mode, "detail": self.detail}


def bwrap_path() -> str | None:
    configured = os.environ.get(BWRAP_ENV)
    if configured is not None:
        return configured if os.access(configured, os.X_OK) else None
    return shutil.which("bwrap")


@functools.cache
def _probe(exe: str) -> str:
    """'' when a minimal bwrap sandbox runs the interpreter here, else bwrap's complaint."""
    try:
        proc = subprocess.run([*_bwrap_args(exe, 16, None), sys.executable, "-I", "-c", "pass"],
                              capture_output=True, timeout=30, text=True, errors="replace")
    except (OSError, subprocess.SubprocessError) as exc:
        return str(exc)
    return "" if proc.returncode == 0 else (proc.stderr.strip() or f"exit status {proc.returncode}")


def resolve(allow_weak: bool = False) -> Isolation:
    """The isolation this machine gives; :class:`SandboxUnavailable` if only the weak one and not accepted."""
    exe = bwrap_path()
    problem = "bwrap not found (install the Debian package 'bubblewrap')" if exe is None else _probe(exe)
    if not problem:
        return Isolation("bwrap", f"{exe}: user, pid, ipc, uts, net, cgroup and mount namespaces")
    if allow_weak or os.environ.get(WEAK_ENV, "") not in ("", "0"):
        net = "unshare --user --net" if _unshare_net() else "no network namespace"
        return Isolation("weak", f"bubblewrap unavailable ({problem}); weak sandbox accepted: tree limits, {net}, "
                                 "host filesystem readable and writable where the user may write")
    raise SandboxUnavailable(f"refusing to run generated code: bubblewrap is unavailable ({problem}). Install "
                             "bubblewrap, or accept a weak sandbox explicitly with --allow-weak-sandbox "
                             f"({WEAK_ENV}=1)")


@functools.cache
def _unshare_net() -> bool:
    exe = shutil.which("unshare")
    if exe is None:
        return False
    try:
        return subprocess.run([exe, "--user", "--net", "true"], capture_output=True, timeout=10).returncode == 0
    except (OSError, subprocess.SubprocessError):
        return False


def command(isolation: Isolation, argv: Sequence[str], disk_mb: int, job_dir: str | None) -> list[str]:
    """The full command line that runs ``argv`` under ``isolation``."""
    if isolation.strong:
        exe = bwrap_path()
        assert exe is not None
        return [*_bwrap_args(exe, disk_mb, job_dir), *argv]
    return [*(("unshare", "--user", "--net", "--") if _unshare_net() else ()), *argv]


def child_env(isolation: Isolation, workdir: str, job_dir: str) -> dict[str, str]:
    """The child's whole environment: a whitelist, never a credential; ``AURORA_SANDBOX_JOB``
    names where its input files are as the child sees them."""
    env = {k: os.environ[k] for k in _ENV_WHITELIST if k in os.environ}
    home = WORK_DIR if isolation.strong else workdir
    env.update({"AURORA_SANDBOX_JOB": JOB_DIR if isolation.strong else job_dir, "HOME": home, "TMPDIR": home, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
                "MKL_NUM_THREADS": "1", "MPLBACKEND": "Agg", "MPLCONFIGDIR": home, "PYTHONHASHSEED": "0"})
    return env


def _bwrap_args(exe: str, disk_mb: int, job_dir: str | None) -> list[str]:
    args = [exe, "--unshare-all", "--unshare-user", "--uid", "65534", "--gid", "65534", "--disable-userns",
            "--die-with-parent", "--new-session", "--cap-drop", "ALL", "--hostname", "sandbox"]
    for top in ("usr", "bin", "sbin", "lib", "lib32", "lib64", "libx32"):
        host = Path("/") / top
        if host.is_symlink():
            args += ["--symlink", os.readlink(host), str(host)]
        elif host.is_dir():
            args += ["--ro-bind", str(host), str(host)]
    for path in ("/etc/ld.so.cache", "/etc/localtime", "/etc/alternatives"):
        args += ["--ro-bind-try", path, path]
    # the tmpfs first: an import root under /tmp (a clone or a venv there) is bound on top of it
    args += ["--size", str(disk_mb * 2**20), "--tmpfs", WORK_DIR, "--proc", "/proc", "--dev", "/dev"]
    for path in import_roots():
        args += ["--ro-bind", path, path]
    if job_dir is not None:
        args += ["--ro-bind", job_dir, JOB_DIR]
    return args + ["--remount-ro", "/dev", "--remount-ro", "/", "--chdir", WORK_DIR, "--"]


@functools.cache
def import_roots() -> tuple[str, ...]:
    """What the child must read to import what the parent imports: prefixes, site-packages and
    the package folders of ``aurora_flow`` and of every registered plugin distribution."""
    roots = {os.path.realpath(p) for p in (sys.prefix, sys.base_prefix, sys.exec_prefix, *site.getsitepackages())}
    roots |= {os.path.realpath(p) for p in package_dirs()}
    if os.path.realpath(sys.executable) != sys.executable:
        roots.add(os.path.dirname(os.path.realpath(sys.executable)))
    minimal = sorted(roots)
    kept = [p for p in minimal if os.path.exists(p) and not any(p.startswith(q + os.sep) for q in minimal if q != p)]
    return tuple(p for p in kept if not p.startswith(("/usr/", "/bin/", "/lib")) or p == "/usr")


@functools.cache
def package_dirs() -> tuple[str, ...]:
    """Folders (or files, for a one-file module) of the top-level packages the child imports (``aurora_flow`` and the plugins')."""
    names = {"aurora_flow"}
    for ep in importlib.metadata.entry_points(group="aurora_flow"):
        names.add(ep.value.split(":")[0].split(".")[0])
    dirs = []
    for name in sorted(names):
        spec = importlib.util.find_spec(name)
        if spec is None:
            continue
        dirs += list(spec.submodule_search_locations or ([spec.origin] if spec.origin else []))
    return tuple(sorted({os.path.realpath(d) for d in dirs}))


def child_sys_path() -> list[str]:
    """Path entries the child puts first so it imports the parent's packages (their parent folders)."""
    return sorted({os.path.dirname(d) for d in package_dirs()})
