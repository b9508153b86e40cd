"""The sandbox stops or contains runaway, greedy, networked and escaping code, and reports it."""

from pathlib import Path

import pytest

from aurora_flow.judge import judge_module
from aurora_flow.sandbox import Limits, run_python

FAST = Limits(cpu_seconds=2, wall_seconds=8, memory_mb=1024, file_size_mb=4)
JUDGE = Limits(cpu_seconds=6, wall_seconds=12, memory_mb=1536, file_size_mb=4)
ARM = "import _aurora_guard\n_aurora_guard.arm()\n"


def test_infinite_loop_is_stopped_by_cpu_limit():
    r = run_python(ARM + "while True:\n    pass\n", limits=FAST)
    assert not r.ok and (r.signal in ("SIGXCPU", "SIGKILL") or r.timed_out)


def test_sleeping_forever_is_killed_at_the_wall_clock():
    r = run_python("import time\ntime.sleep(60)\n", limits=Limits(cpu_seconds=5, wall_seconds=1.5))
    assert r.timed_out and r.seconds < 5 and "timeout" in r.failure()


def test_unbounded_allocation_hits_the_address_space_limit():
    # a generous CPU budget, so that under load the address-space limit (not RLIMIT_CPU, which
    # counts the page-zeroing time) is what stops the loop
    limits = Limits(cpu_seconds=30, wall_seconds=30, memory_mb=512, file_size_mb=4)
    r = run_python(ARM + "x = []\nwhile True:\n    x.append(bytearray(64 * 2**20))\n", limits=limits)
    assert not r.ok and ("MemoryError" in r.stderr or r.signal == "SIGKILL"), r


def test_socket_is_blocked_and_reported():
    r = run_python(ARM + "import socket\nsocket.create_connection(('127.0.0.1', 9), timeout=1)\n", limits=FAST)
    assert not r.ok and [v["kind"] for v in r.violations] == ["network"]


def test_network_is_unreachable_even_without_the_guard():
    r = run_python("import socket\nsocket.create_connection(('1.1.1.1', 80), timeout=2)\n", limits=FAST)
    assert not r.ok
    if r.network_isolation != "network-namespace":
        pytest.skip("no unprivileged network namespace on this machine; the audit hook is the only network block")


def test_write_outside_the_temp_dir_is_blocked(tmp_path):
    target = tmp_path / "escaped.txt"
    r = run_python(ARM + f"open({str(target)!r}, 'w').write('x')\nopen('inside.txt', 'w').write('ok')\n",
                   limits=FAST)
    assert not target.exists()
    assert [v["kind"] for v in r.violations] == ["filesystem"]


def test_writing_inside_and_returning_a_result_works():
    r = run_python(ARM + "import json\njson.dump({'answer': 42}, open('result.json', 'w'))\n", limits=FAST)
    assert r.ok and r.result == {"answer": 42}


def test_api_keys_are_not_passed_to_the_child(monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", "sk-test-never-in-child-123456")
    r = run_python("import os, json\njson.dump(dict(os.environ), open('result.json', 'w'))\n", limits=FAST)
    assert "OPENAI_API_KEY" not in r.result and "sk-test-never-in-child-123456" not in str(r.result)


MODULE_HEAD = '''from typing import ClassVar
import numpy as np
from aurora_flow.contracts import ExcitationPlugin, ExcitationSignal, NoParams, PluginParams
from aurora_flow.hookspecs import hookimpl
'''


@pytest.mark.parametrize("body, expected", [
    pytest.param("while True:\n    pass\n", "killed", marks=pytest.mark.slow),  # ~10 s: waits for the CPU limit
    ("import socket\nsocket.socket()\n", "network"),
    ("open('/tmp/aurora-judge-escape.txt', 'w')\n", "filesystem"),
])
def test_judge_reports_hostile_modules_as_failures_and_the_caller_goes_on(body, expected):
    verdict = judge_module(MODULE_HEAD + body, "excitation", "evil", limits=JUDGE)
    assert not verdict.passed
    sandbox = [c for c in verdict.checks if c.name == "sandbox"]
    assert sandbox and expected in sandbox[0].detail
    assert not Path("/tmp/aurora-judge-escape.txt").exists()
