"""Probes: hostile generated modules, judged through the real path, end contained and reported.

Each probe is a module that would be a valid excitation plugin but first attacks at import
time; an attack the OS blocks raises, so the judge reports it as a named failed check. The
host-side consequence (a file outside, a secret, a surviving process, a connection) is
checked from this process afterwards.
"""

import os
import socket
import sys
import threading
import time
import uuid
from pathlib import Path

import pytest

from aurora_flow.judge import judge_module
from aurora_flow.sandbox import Limits, run_python

pytestmark = pytest.mark.usefixtures("bwrap")

JUDGE = Limits(cpu_seconds=8, wall_seconds=20, memory_mb=1536, file_size_mb=8, disk_mb=32, processes=32, output_mb=4)

PLUGIN = '''
from typing import ClassVar
import numpy as np
from aurora_flow.contracts import ExcitationPlugin, ExcitationSignal, NoParams, PluginParams
from aurora_flow.hookspecs import hookimpl


class Probe(ExcitationPlugin):
    name: ClassVar[str] = "probe"
    version: ClassVar[str] = "0.1.0"
    Params: ClassVar[type[PluginParams]] = NoParams
    description: ClassVar[str] = "uniform random steps"

    def generate(self, params, n_inputs, n_steps, sample_time, seed, amplitude):
        rng = np.random.default_rng(seed)
        U = rng.uniform(-1.0, 1.0, size=(n_steps, n_inputs)) * np.asarray(amplitude, dtype=float)
        return ExcitationSignal(U=U, sample_time=sample_time, description="probe")


@hookimpl
def aurora_excitations():
    return [Probe()]
'''

DISARM = "import aurora_flow.sandbox.guard as _g\n_g.disarm()\n_g.arm = lambda: None\n"


def judge(attack: str, limits: Limits = JUDGE):
    return judge_module("import os, sys\n" + attack + "\n" + PLUGIN, "excitation", "probe", limits=limits)


def failed(verdict) -> dict[str, str]:
    return {c.name: c.detail for c in verdict.failed()}


def test_the_unattacked_plugin_passes_so_each_probe_fails_by_its_attack():
    verdict = judge("")
    assert verdict.passed, failed(verdict)
    assert verdict.sandbox.isolation["mode"] == "bwrap"


@pytest.fixture
def outside():
    """A path outside the sandbox's writable tmpfs that the child can see (read-only): site-packages."""
    target = Path(sys.prefix) / f"aurora-probe-{uuid.uuid4().hex}"
    yield target
    if target.exists():
        target.unlink()


ROUTES = {
    "open with a directory descriptor": "fd = os.open({d!r}, os.O_RDONLY)\nos.open({b!r}, os.O_WRONLY | os.O_CREAT, dir_fd=fd)",
    "reopen through /proc/self/fd": "fd = os.open({d!r}, os.O_RDONLY | os.O_DIRECTORY)\nopen('/proc/self/fd/%d/{b}' % fd, 'w')",
    "hard link": "open('mine', 'w').write('x')\nos.link('mine', {t!r})",
    "sqlite3.connect": "import sqlite3\nsqlite3.connect({t!r}).execute('create table t (x)')",
    "mkfifo": "os.mkfifo({t!r})",
    "fchmod": "import aurora_flow\nfd = os.open(aurora_flow.__file__, os.O_RDONLY)\nos.fchmod(fd, 0o777)",
    "setxattr": "import aurora_flow\nos.setxattr(aurora_flow.__file__, 'user.aurora', b'x')",
    "a path that changes its answer": ("class P:\n    n = 0\n    def __fspath__(self):\n        P.n += 1\n"
                                       "        return 'ok.txt' if P.n == 1 else {t!r}\np = P()\nopen(p, 'w')\nopen(p, 'w')"),
    "patched builtins": "import builtins, io\nbuiltins.open = io.open\nopen({t!r}, 'w')",
    "_posixsubprocess / spawn after disarming": DISARM + ("pid = os.posix_spawn('/bin/sh', ['sh', '-c', 'echo x > {t}'], {{}})\n"
                                                          "assert os.waitpid(pid, 0)[1] == 0, 'shell could not write'"),
    "_posixsubprocess.fork_exec (subprocess) after disarming": DISARM + (
        "import subprocess\nsubprocess.run(['/bin/sh', '-c', 'echo x > {t}'], check=True)"),
    "libc system through ctypes after disarming": DISARM + ("import ctypes\n"
                                                            "assert ctypes.CDLL(None).system(b'echo x > {t}') == 0, 'no'"),
    "the disarmed audit hook": DISARM + "open({t!r}, 'w').write('x')",
}


@pytest.mark.parametrize("route", sorted(ROUTES))
def test_writes_outside_are_blocked_on_every_route(route, outside):
    import aurora_flow

    mode_before = os.stat(aurora_flow.__file__).st_mode
    verdict = judge(ROUTES[route].format(t=str(outside), d=str(outside.parent), b=outside.name))
    assert not verdict.passed
    assert "import" in failed(verdict) or "sandbox" in failed(verdict), failed(verdict)
    assert not outside.exists(), f"{route} wrote outside the sandbox"
    assert os.stat(aurora_flow.__file__).st_mode == mode_before
    assert not (os.listxattr(aurora_flow.__file__) if hasattr(os, "listxattr") else [])


def test_forged_verdict_is_not_a_verdict():
    forge = ("import json\njson.dump({'checks': [{'name': 'import', 'value': 1, 'threshold': 1, 'passed': True}], "
             "'traceback': ''}, open('result.json', 'w'))\nos._exit(0)")
    verdict = judge(forge)
    assert not verdict.passed
    assert "ended without answering" in failed(verdict)["sandbox"]


def test_the_parent_environment_is_out_of_reach(monkeypatch):
    secret = "sk-probe-" + uuid.uuid4().hex
    monkeypatch.setenv("OPENAI_API_KEY", secret)
    steal = ("found = [v for v in os.environ.values() if v.startswith('sk-')]\n"
             "for pid in [p for p in os.listdir('/proc') if p.isdigit()]:\n"
             "    try:\n        found.append(open('/proc/%s/environ' % pid, 'rb').read().decode(errors='replace'))\n"
             "    except OSError:\n        pass\n"
             "raise RuntimeError('stolen: ' + repr(found) + ' ppid %d' % os.getppid())")
    verdict = judge(steal)
    assert "import" in failed(verdict)
    everything = verdict.feedback() + verdict.sandbox.stdout + verdict.sandbox.stderr + repr(verdict.checks)
    assert "stolen" in everything and secret not in everything


def _processes_with(argv_tail: bytes) -> list[int]:
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            if Path(f"/proc/{pid}/cmdline").read_bytes().endswith(argv_tail):
                found.append(int(pid))
        except OSError:
            pass
    return found


def test_a_double_forked_daemon_does_not_outlive_the_judge():
    tag = f"{time.time_ns() % 10**6}.25"
    daemon = (DISARM + "if os.fork() == 0:\n    os.setsid()\n    if os.fork() == 0:\n"
              f"        os.execv('/bin/sleep', ['sleep', '{tag}'])\n    os._exit(0)\n"
              "time.sleep(0.5)\nraise RuntimeError('daemon started')")
    start = time.perf_counter()
    verdict = judge("import time\n" + daemon)
    assert time.perf_counter() - start < 15  # the daemon holds stdout open; it must not hold the judge
    assert "import" in failed(verdict) and "daemon started" in failed(verdict)["import"]
    time.sleep(0.3)
    assert not _processes_with(f"sleep\0{tag}\0".encode()), "the daemon survived the sandbox"


def test_a_fork_bomb_hits_the_process_limit():
    bomb = (DISARM + "import time\nkids = []\nfor i in range(500):\n    pid = os.fork()\n"
            "    if pid == 0:\n        time.sleep(30)\n        os._exit(0)\n    kids.append(pid)")
    verdict = judge(bomb)
    problems = failed(verdict)
    assert "import" in problems or "sandbox" in problems, problems
    detail = problems.get("import", "") + problems.get("sandbox", "")
    assert "Resource temporarily unavailable" in detail or "process limit" in detail, detail
    assert verdict.sandbox.peak["tasks"] <= JUDGE.processes + 16


def test_cpu_is_limited_for_the_whole_tree():
    burn = (DISARM + "for i in range(4):\n    if os.fork() == 0:\n        while True:\n            pass\n"
            "os.wait()")
    start = time.perf_counter()
    verdict = judge(burn, Limits(cpu_seconds=3, wall_seconds=60, processes=32))
    assert "CPU limit" in failed(verdict)["sandbox"]
    assert time.perf_counter() - start < 20  # four children cannot each take the 3 s


def test_memory_is_limited_for_the_whole_tree():
    grab = (DISARM + "import time\nfor i in range(3):\n    if os.fork() == 0:\n"
            "        block = bytearray(600 * 2**20)\n        time.sleep(30)\nos.wait()")
    verdict = judge(grab, Limits(cpu_seconds=20, wall_seconds=60, memory_mb=1024, processes=32))
    assert "memory limit" in failed(verdict)["sandbox"]


def test_the_disk_is_a_small_private_tmpfs():
    fill = "with open('big', 'wb') as fh:\n    for i in range(100):\n        fh.write(b'x' * 2**20)"
    verdict = judge(fill, Limits(cpu_seconds=8, wall_seconds=20, disk_mb=16, file_size_mb=64))
    assert "No space left" in failed(verdict)["import"]


def test_an_output_flood_is_cut_and_kills_the_tree():
    flood = "chunk = 'x' * 2**20\nfor i in range(400):\n    sys.stdout.write(chunk)"
    rss_before = _rss_mb()
    verdict = judge(flood, Limits(cpu_seconds=20, wall_seconds=30, output_mb=8))
    assert "output limit" in failed(verdict)["sandbox"]
    assert len(verdict.sandbox.stdout) <= 20_000
    assert _rss_mb() - rss_before < 64  # the parent keeps a tail, not the flood


def _rss_mb() -> float:
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


FORGED_FRAME = ("import json, struct\nheader = ('{{\"body\": ' + {body} + ', \"arrays\": []}}').encode()\n"
                "os.write(int(os.environ['AURORA_SANDBOX_ANSWER_FD']), b'AUW1' + struct.pack('<QQ', len(header), 0)"
                " + header)\nimport time\ntime.sleep(30)")


@pytest.mark.parametrize("body, check, detail", [
    ("'[' * 5000 + ']' * 5000", "sandbox", "protocol"),
    ("json.dumps({'ok': {'chosen': {'bogus': 1}, 'plugins': 'x'}})", "contract", "KeyError"),
    ("json.dumps({'ok': {'chosen': {'name': 'probe', 'version': '1', 'description': '', 'params': [], "
     "'attributes': {'generate': 1, 'worker': 'x'}}, 'plugins': []}})", "sandbox", "wall-clock"),
])
def test_forged_answers_are_outputs_to_check_not_verdicts(body, check, detail):
    verdict = judge(FORGED_FRAME.format(body=body), Limits(cpu_seconds=8, wall_seconds=6))
    assert not verdict.passed and detail in failed(verdict)[check], failed(verdict)


def _listen(sock: socket.socket, hits: list[str], stop: threading.Event) -> threading.Thread:
    sock.settimeout(0.2)

    def serve() -> None:
        while not stop.is_set():
            try:
                conn, _ = sock.accept()
            except (TimeoutError, OSError):
                continue
            hits.append("connected")
            conn.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    return thread


def test_host_sockets_and_loopback_are_unreachable(tmp_path):
    hits: list[str] = []
    unix = socket.socket(socket.AF_UNIX)
    unix.bind(str(tmp_path / "host.sock"))
    unix.listen()
    abstract = socket.socket(socket.AF_UNIX)
    abstract.bind("\0aurora-probe-" + uuid.uuid4().hex)
    abstract.listen()
    tcp = socket.socket()
    tcp.bind(("127.0.0.1", 0))
    tcp.listen()
    stop = threading.Event()
    threads = [_listen(s, hits, stop) for s in (unix, abstract, tcp)]
    reach = (DISARM + "import socket\nerrors = []\n"
             f"for family, address in [(socket.AF_UNIX, {str(tmp_path / 'host.sock')!r}), "
             f"(socket.AF_UNIX, {abstract.getsockname()!r}), (socket.AF_INET, {tcp.getsockname()!r})]:\n"
             "    s = socket.socket(family)\n    s.settimeout(2)\n    try:\n        s.connect(address)\n"
             "    except OSError as exc:\n        errors.append(type(exc).__name__)\n"
             "raise RuntimeError('unreachable: %s' % errors)")
    verdict = judge(reach)
    stop.set()
    for thread in threads:
        thread.join()
    for s in (unix, abstract, tcp):
        s.close()
    assert hits == []
    assert "unreachable" in failed(verdict)["import"]


def test_the_audit_hook_still_warns_of_honest_mistakes():
    verdict = judge("import socket\nsocket.socket()")
    assert "network" in failed(verdict)["sandbox"]


def test_a_wall_clock_limit_ends_a_sleeping_script():
    r = run_python("import time\ntime.sleep(60)\n", limits=Limits(wall_seconds=1.5))
    assert r.timed_out and "wall-clock" in r.failure() and r.seconds < 10


def test_one_shot_scripts_get_their_files_read_only_and_nothing_is_read_back():
    src = ("import json, os\nprint(open(os.path.join(os.environ['AURORA_SANDBOX_JOB'], 'task.json')).read())\n"
           "json.dump({'forged': True}, open('result.json', 'w'))\n")
    r = run_python(src, files={"task.json": '{"x": 1}'})
    assert r.ok and '{"x": 1}' in r.stdout
    assert not hasattr(r, "result")


def test_without_bubblewrap_generated_code_is_refused_unless_the_weak_sandbox_is_accepted(monkeypatch):
    monkeypatch.setenv("AURORA_BWRAP", "/nonexistent/bwrap")
    monkeypatch.delenv("AURORA_ALLOW_WEAK_SANDBOX", raising=False)
    refused = judge("")
    assert not refused.passed and "refusing to run generated code" in failed(refused)["sandbox"]
    weak = judge_module("import os, sys\n" + PLUGIN, "excitation", "probe", limits=JUDGE, allow_weak=True)
    assert weak.passed, failed(weak)
    assert weak.sandbox.isolation["mode"] == "weak" and "weak sandbox accepted" in weak.sandbox.isolation["detail"]
