"""Run a numerical call in a child process with a hard wall-clock limit.

Some library routines can run away on ill-posed input (python-control's ``hinfsyn`` hung on
an ill-posed plant) inside compiled code that no Python-level timeout can interrupt. The only
reliable stop is a separate process that is killed at the deadline; the standard library has
no "call with a time limit" for that, hence this module.
"""

from __future__ import annotations

import multiprocessing as mp
import pickle
import subprocess
import sys
import threading
import time
import traceback
from typing import Any, Callable

__all__ = ["PendingCall", "TimeLimitExceeded", "call_with_time_limit", "start_with_time_limit"]


class TimeLimitExceeded(RuntimeError):
    """The call did not finish within its time limit; the child process was killed."""


def _child(conn, fn, args, kwargs) -> None:
    try:
        conn.send(_child_payload(fn, args, kwargs))
    finally:
        conn.close()


def call_with_time_limit(
    fn: Callable[..., Any],
    *args: Any,
    seconds: float,
    context: str | None = None,
    **kwargs: Any,
) -> Any:
    """Return ``fn(*args, **kwargs)`` computed in a child process, or stop it after ``seconds``.

    The child is started with the multiprocessing ``context`` ("fork" where available by
    default — cheap, and closures work; "spawn" needs ``fn`` and its arguments picklable and
    pays the child's imports). The result travels back pickled through a pipe. At the deadline
    the child is terminated (SIGTERM, then SIGKILL after 1 s) and :class:`TimeLimitExceeded`
    is raised. An exception inside ``fn`` is re-raised in the caller with its type when it can
    be pickled (else as ``RuntimeError``), carrying the original message and the child's
    traceback as a note. A child that dies without answering (e.g. a segfault) raises
    ``RuntimeError`` with its exit code.

    The child is a daemon process (it cannot start processes of its own and never outlives
    the caller). A caller that is itself a daemon process (a dask or multiprocessing pool
    worker), which multiprocessing forbids to have children, gets a fresh interpreter through
    :mod:`subprocess` instead (``fn`` and its arguments must then pickle by reference).
    Cost: process start-up (~ms with fork, ~0.1–1 s with spawn or a fresh interpreter) plus
    pickling of the result.
    """
    return start_with_time_limit(fn, *args, seconds=seconds, context=context, **kwargs).result()


class PendingCall:
    """A call running in a child process under its time limit (:func:`start_with_time_limit`);
    :meth:`result` waits for it until ``seconds`` after its start."""

    def __init__(self, fn: Callable[..., Any], args: tuple, kwargs: dict, seconds: float,
                 context: str | None) -> None:
        if not seconds > 0:
            raise ValueError(f"seconds must be positive, got {seconds}")
        self._name = getattr(fn, "__qualname__", repr(fn))
        self._seconds = seconds
        self._deadline = time.monotonic() + seconds
        self._interpreter: tuple[subprocess.Popen, threading.Thread] | None = None
        if mp.current_process().daemon:
            self._interpreter = _start_interpreter(fn, args, kwargs)
            return
        if context is None:
            context = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(context)
        self._recv, send_end = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=_child, args=(send_end, fn, args, kwargs), daemon=True)
        self._proc.start()
        send_end.close()

    def cancel(self) -> None:
        """Stop the child now (its result is never read)."""
        if self._interpreter is not None:
            proc = self._interpreter[0]
            proc.kill()
            proc.communicate()
            return
        self._recv.close()
        if self._proc.is_alive():
            self._proc.kill()
        self._proc.join()

    def _exceeded(self) -> TimeLimitExceeded:
        return TimeLimitExceeded(f"{self._name} exceeded its time limit of {self._seconds:g} s")

    def result(self) -> Any:
        """``fn``'s result, or its exception re-raised (see :func:`call_with_time_limit`)."""
        remaining = max(self._deadline - time.monotonic(), 0.0)
        if self._interpreter is not None:
            return _decode(_finish_interpreter(self._interpreter, remaining, self._exceeded))
        proc, recv_end = self._proc, self._recv
        try:
            if not recv_end.poll(remaining):
                raise self._exceeded()
            try:
                payload = recv_end.recv()
                proc.join(1.0)  # the child exits right after sending
            except EOFError:
                proc.join(5.0)
                raise RuntimeError(
                    f"child process died without a result (exit code {proc.exitcode})"
                ) from None
        finally:
            recv_end.close()
            if proc.is_alive():
                proc.terminate()
                proc.join(1.0)
                if proc.is_alive():
                    proc.kill()
            proc.join()
        return _decode(payload)


def start_with_time_limit(
    fn: Callable[..., Any],
    *args: Any,
    seconds: float,
    context: str | None = None,
    **kwargs: Any,
) -> PendingCall:
    """Start ``fn(*args, **kwargs)`` in a child process now and return at once; the call's
    :meth:`PendingCall.result` is :func:`call_with_time_limit`'s. Calls started one after
    another run concurrently, each under its own limit counted from its start."""
    return PendingCall(fn, args, kwargs, seconds, context)


_INTERPRETER_CHILD = (
    "import pickle, sys\n"
    "from aurora_flow.algorithms.timelimit import _child_payload\n"
    "fn, args, kwargs = pickle.load(sys.stdin.buffer)\n"
    "sys.stdout.buffer.write(pickle.dumps(_child_payload(fn, args, kwargs)))\n"
)


def _child_payload(fn: Callable[..., Any], args: tuple, kwargs: dict) -> tuple:
    """``("ok", result)`` or ``("err", pickled exception or None, type name, message, traceback)``."""
    try:
        result = ("ok", fn(*args, **kwargs))
        pickle.dumps(result)  # an unpicklable result is reported as an error here, in the child
        return result
    except BaseException as exc:  # noqa: BLE001 - everything is reported to the parent
        try:
            blob = pickle.dumps(exc)
        except Exception:
            blob = None
        return ("err", blob, type(exc).__name__, str(exc), traceback.format_exc())


def _start_interpreter(fn: Callable[..., Any], args: tuple, kwargs: dict) -> tuple[subprocess.Popen, threading.Thread]:
    """The call in a fresh ``python`` process, its pickled call written to the child's stdin by
    a thread (a call larger than the pipe's buffer must not block the start)."""
    proc = subprocess.Popen([sys.executable, "-c", _INTERPRETER_CHILD], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    blob = pickle.dumps((fn, args, kwargs))
    stdin = proc.stdin
    proc.stdin = None  # the feeder owns it; communicate() must not touch it

    def feed() -> None:
        try:
            stdin.write(blob)
        except OSError:  # the child died early; reported when its result is read
            pass
        finally:
            try:
                stdin.close()
            except OSError:
                pass

    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    return proc, feeder


def _finish_interpreter(started: tuple[subprocess.Popen, threading.Thread], seconds: float,
                        exceeded: Callable[[], TimeLimitExceeded]) -> tuple:
    """The child's payload, or kill it at the deadline."""
    proc, feeder = started
    try:
        out, err = proc.communicate(timeout=seconds)
        feeder.join()
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise exceeded() from None
    if proc.returncode != 0 or not out:
        raise RuntimeError(f"child process died without a result (exit code {proc.returncode}): "
                           f"{err.decode(errors='replace')[-2000:]}")
    return pickle.loads(out)


def _decode(payload: tuple) -> Any:
    """The child's result, or its exception re-raised here with the child's traceback."""
    if payload[0] == "ok":
        return payload[1]
    _, blob, type_name, message, remote_tb = payload
    exc: BaseException | None = None
    if blob is not None:
        try:
            exc = pickle.loads(blob)
        except Exception:  # e.g. an exception class whose __init__ needs other arguments
            exc = None
    if exc is None:
        exc = RuntimeError(f"{type_name}: {message}")
    if remote_tb:
        exc.add_note(f"traceback in the child process:\n{remote_tb}")
    raise exc
