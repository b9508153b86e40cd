"""Resource limits of a sandboxed process tree, and how each is enforced.

Per-process rlimits are not enough: a child that forks shares none of its parent's CPU
seconds or memory, and a double-forked daemon outlives a killed process group. So the
limits below hold for the *whole tree* under the sandbox's root process:

- **processes**: ``RLIMIT_NPROC`` (effective for a non-root user) and, where this process may
  create one, a pids cgroup (v1 ``pids`` hierarchy or v2 unified) with ``pids.max`` — the
  kernel refuses the fork, which no polling can race;
- **CPU seconds and resident memory**: :class:`ProcessTree` sums ``utime + stime + cutime +
  cstime`` and RSS over every live descendant (reaped children's CPU is in their reaper's
  ``cutime``), polled by the supervisor, which kills the tree when a sum passes its limit;
  ``RLIMIT_CPU`` and ``RLIMIT_AS`` stay as per-process backstops;
- **disk**: the sandbox's only writable place is a tmpfs of ``disk_mb`` (``ENOSPC`` past it);
  ``RLIMIT_FSIZE`` caps one file;
- **output**: the parent reads stdout/stderr itself and kills the tree past ``output_mb``.

Written by hand because no library offers tree-wide accounting without a service manager
(systemd-run needs a running systemd; psutil would add a dependency for two /proc reads).
"""

from __future__ import annotations

import itertools
import os
import resource
import time
from dataclasses import dataclass
from pathlib import Path

_CLK_TCK = os.sysconf("SC_CLK_TCK")
_PAGE = os.sysconf("SC_PAGE_SIZE")
_COUNTER = itertools.count()


@dataclass(frozen=True)
class Limits:
    """Limits of one sandboxed process tree (see module docstring for how each is enforced).

    ``cpu_seconds`` and ``memory_mb`` are sums over the tree; ``wall_seconds`` bounds one run
    (a one-shot script, or one request to a worker); ``processes`` counts live processes and
    threads; ``output_mb`` counts stdout plus stderr; ``message_mb`` bounds one answer.
    """

    cpu_seconds: float = 30
    wall_seconds: float = 60.0
    memory_mb: int = 2048
    file_size_mb: int = 64
    disk_mb: int = 128
    processes: int = 64
    output_mb: int = 16
    message_mb: int = 512

    def preexec(self) -> None:
        """Per-process backstops, set in the child before it execs the sandbox."""
        cpu = max(1, int(self.cpu_seconds) + 1)
        resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + 1))
        mem = self.memory_mb * 2**20
        resource.setrlimit(resource.RLIMIT_AS, (mem, mem))
        size = self.file_size_mb * 2**20
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
        if os.geteuid() != 0:  # root is exempt from RLIMIT_NPROC: the cgroup does it there
            resource.setrlimit(resource.RLIMIT_NPROC, (self.processes, self.processes))


@dataclass(frozen=True)
class TreeUsage:
    """CPU seconds, resident bytes and live tasks (processes and threads) of a process tree."""

    cpu_seconds: float
    rss_bytes: int
    tasks: int


class ProcessTree:
    """The live descendants of ``root`` (inclusive), read from /proc — or, with a pids cgroup
    holding the tree, that cgroup's member list (cheaper, and it keeps escaped daemons)."""

    def __init__(self, root: int, cgroup: Path | None = None) -> None:
        self.root, self.cgroup = root, cgroup

    def pids(self) -> list[int]:
        if self.cgroup is not None:
            try:
                return [int(p) for p in (self.cgroup / "cgroup.procs").read_text().split()]
            except (OSError, ValueError):
                pass
        children: dict[int, list[int]] = {}
        for entry in os.scandir("/proc"):
            if not entry.name.isdigit():
                continue
            stat = _stat(int(entry.name))
            if stat is not None:
                children.setdefault(int(stat[1]), []).append(int(entry.name))
        found, stack = [], [self.root]
        while stack:
            pid = stack.pop()
            found.append(pid)
            stack.extend(children.get(pid, ()))
        return found

    def usage(self) -> TreeUsage:
        cpu = rss = tasks = 0
        for pid in self.pids():
            stat = _stat(pid)
            if stat is None:
                continue
            # fields after "(comm)": state=0 ppid=1 … utime=11 stime=12 cutime=13 cstime=14 num_threads=17 rss=21
            cpu += int(stat[11]) + int(stat[12]) + int(stat[13]) + int(stat[14])
            tasks += int(stat[17])
            rss += int(stat[21]) * _PAGE
        return TreeUsage(cpu / _CLK_TCK, rss, tasks)

    def kill(self, sig: int) -> None:
        for pid in self.pids():
            try:
                os.kill(pid, sig)
            except (ProcessLookupError, PermissionError):
                pass


def _stat(pid: int) -> list[str] | None:
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            raw = fh.read().decode("ascii", "replace")
    except OSError:
        return None
    return raw[raw.rfind(")") + 2:].split()


class PidsCgroup:
    """A pids cgroup with ``pids.max`` for one sandbox, where this process may create one.

    :meth:`create` returns ``None`` when neither the v1 ``pids`` hierarchy nor a v2 cgroup
    with the pids controller is writable (then ``RLIMIT_NPROC`` and polling remain).
    """

    def __init__(self, path: Path) -> None:
        self.path = path

    @classmethod
    def create(cls, limit: int) -> PidsCgroup | None:
        name = f"aurora-sandbox-{os.getpid()}-{next(_COUNTER)}"
        for parent in _pids_parents():
            _sweep(parent)
            path = parent / name
            try:
                path.mkdir()
            except OSError:
                continue
            try:
                (path / "pids.max").write_text(str(limit))
            except OSError:
                cls(path).remove()
                continue
            return cls(path)
        return None

    def attach_self(self) -> None:
        """Move the calling process into the cgroup (a ``preexec_fn`` step, before exec)."""
        with open(self.path / "cgroup.procs", "w") as fh:
            fh.write("0")

    def remove(self, wait: float = 2.0) -> None:
        """Remove the cgroup once its last (killed) member is reaped, waiting up to ``wait`` s."""
        deadline = time.monotonic() + wait
        while True:
            try:
                self.path.rmdir()
                return
            except FileNotFoundError:
                return
            except OSError:
                if time.monotonic() > deadline:
                    return
                time.sleep(0.01)


def _sweep(parent: Path) -> None:
    """Remove empty cgroups this module left behind for processes that no longer exist."""
    for path in parent.glob("aurora-sandbox-*-*"):
        owner = path.name.split("-")[2]
        if owner.isdigit() and not Path(f"/proc/{owner}").exists():
            try:
                path.rmdir()
            except OSError:
                pass


def _pids_parents() -> list[Path]:
    root = Path("/sys/fs/cgroup")
    parents = []
    if (root / "pids" / "pids.max").exists() or (root / "pids" / "cgroup.procs").exists():
        parents.append(root / "pids")
    unified = root / "cgroup.controllers"
    if unified.exists() and "pids" in unified.read_text().split():
        own = _own_v2_cgroup()
        if own is not None:
            parents.append(root / own.lstrip("/"))
    return parents


def _own_v2_cgroup() -> str | None:
    try:
        for line in Path("/proc/self/cgroup").read_text().splitlines():
            if line.startswith("0::"):
                return line[3:]
    except OSError:
        pass
    return None
