"""Tests of aurora_flow.algorithms.timelimit: results, propagated errors, hard stop."""

from __future__ import annotations

import time

import pytest

from aurora_flow.algorithms.timelimit import TimeLimitExceeded, call_with_time_limit


def _sleep_forever() -> None:
    while True:
        time.sleep(10)


def _add(a, b, *, scale=1):
    return scale * (a + b)


def _fail(message):
    raise ValueError(message)


class _NeedsTwoArgs(Exception):
    def __init__(self, a, b):
        super().__init__(f"{a}/{b}")


def _fail_unpicklable():
    raise _NeedsTwoArgs("x", "y")


def test_normal_result_is_returned():
    assert call_with_time_limit(_add, 2, 3, seconds=10, scale=10) == 50
    assert call_with_time_limit(lambda: {"k": [1, 2]}, seconds=10) == {"k": [1, 2]}
    assert call_with_time_limit(_add, 1, 2, seconds=60, context="spawn") == 3


@pytest.mark.parametrize("context", ["fork", "spawn"])
def test_runaway_call_is_stopped(context):
    t0 = time.perf_counter()
    with pytest.raises(TimeLimitExceeded, match="_sleep_forever"):
        call_with_time_limit(_sleep_forever, seconds=1.0, context=context)
    assert time.perf_counter() - t0 < 10.0
    assert issubclass(TimeLimitExceeded, RuntimeError)


def test_exception_type_and_message_propagate():
    with pytest.raises(ValueError, match="ill-posed plant 42") as info:
        call_with_time_limit(_fail, "ill-posed plant 42", seconds=10)
    assert any("child process" in note for note in info.value.__notes__)


def test_exception_that_cannot_be_rebuilt_keeps_its_message():
    with pytest.raises(RuntimeError, match="_NeedsTwoArgs: x/y"):
        call_with_time_limit(_fail_unpicklable, seconds=10)


def test_invalid_limit():
    with pytest.raises(ValueError):
        call_with_time_limit(_add, 1, 2, seconds=0)


def _in_daemon(conn, seconds, sleep_for):
    import math
    import time as _time

    from aurora_flow.algorithms.timelimit import TimeLimitExceeded as _Exceeded, call_with_time_limit as _call

    try:
        value = _call(math.factorial, 7, seconds=seconds) if sleep_for == 0 else _call(_time.sleep, sleep_for, seconds=seconds)
        conn.send(("ok", value))
    except _Exceeded as exc:
        conn.send(("limit", str(exc)))
    except Exception as exc:  # noqa: BLE001
        conn.send(("error", f"{type(exc).__name__}: {exc}"))


@pytest.mark.parametrize("sleep_for, expected", [(0, ("ok", 5040)), (60, "limit")])
def test_works_inside_a_daemon_worker(sleep_for, expected):
    """Pool / dask workers are daemonic and may not fork multiprocessing children."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    worker = ctx.Process(target=_in_daemon, args=(send, 5.0, sleep_for), daemon=True)
    start = time.monotonic()
    worker.start()
    assert recv.poll(30), "the daemon worker did not answer"
    answer = recv.recv()
    worker.join(5)
    if expected == "limit":
        assert answer[0] == "limit", answer
        assert time.monotonic() - start < 25
    else:
        assert answer == expected, answer


def _wait_for(path: str, seconds: float) -> bool:
    import os
    import time as _time

    end = _time.monotonic() + seconds
    while _time.monotonic() < end:
        if os.path.exists(path):
            return True
        _time.sleep(0.01)
    return False


def _touch(path: str) -> str:
    open(path, "w").close()
    return path


def test_started_calls_run_concurrently(tmp_path):
    """The first call can only finish while the second runs: started one after the other, the
    two children are alive at once (a sequential run would have the first wait in vain)."""
    from aurora_flow.algorithms.timelimit import start_with_time_limit

    flag = str(tmp_path / "second-ran")
    first = start_with_time_limit(_wait_for, flag, 20.0, seconds=30)
    second = start_with_time_limit(_touch, flag, seconds=30)
    assert first.result() is True
    assert second.result() == flag


def test_each_started_call_keeps_its_own_limit():
    from aurora_flow.algorithms.timelimit import start_with_time_limit

    slow = start_with_time_limit(_sleep_forever, seconds=1.0)
    quick = start_with_time_limit(_add, 1, 2, seconds=10)
    assert quick.result() == 3
    with pytest.raises(TimeLimitExceeded):
        slow.result()


def test_cancel_stops_the_child():
    from aurora_flow.algorithms.timelimit import start_with_time_limit

    pending = start_with_time_limit(_sleep_forever, seconds=60)
    pending.cancel()
    assert pending._proc.exitcode is not None  # killed and reaped, not left computing
