"""Run a numerical call in a child process with a hard wall-clock limit.

Some library routines can run away on ill-posed input (python-control's ``hinfsyn`` hung on
an ill-posed plant) inside compiled code that no Python-level timeout can interrupt. The only
reliable stop is a separate process that is killed at the deadline; the standard library has
no "call with a time limit" for that, hence this module.
"""

from __future__ import annotations

import multiprocessing as mp
import pickle
import traceback
from typing import Any, Callable

__all__ = ["TimeLimitExceeded", "call_with_time_limit"]


class TimeLimitExceeded(RuntimeError):
    """The call did not finish within its time limit; the child process was killed."""


def _child(conn, fn, args, kwargs) -> None:
    try:
        payload = ("ok", fn(*args, **kwargs))
    except BaseException as exc:  # noqa: BLE001 - everything is reported to the parent
        try:
            blob = pickle.dumps(exc)
        except Exception:  # exception type not picklable: send its name and message only
            blob = None
        payload = ("err", blob, type(exc).__name__, str(exc), traceback.format_exc())
    try:
        conn.send(payload)
    except Exception as exc:  # the result is not picklable
        conn.send(("err", None, type(exc).__name__, f"result not picklable: {exc}", ""))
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
    the caller). Cost: process start-up (~ms with fork, ~0.1–1 s with spawn) plus pickling of
    the result.
    """
    if not seconds > 0:
        raise ValueError(f"seconds must be positive, got {seconds}")
    if context is None:
        context = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    ctx = mp.get_context(context)
    recv_end, send_end = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(send_end, fn, args, kwargs), daemon=True)
    proc.start()
    send_end.close()
    try:
        if not recv_end.poll(seconds):
            name = getattr(fn, "__qualname__", repr(fn))
            raise TimeLimitExceeded(f"{name} exceeded its time limit of {seconds:g} s")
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
