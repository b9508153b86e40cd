"""Built-in executors: ``serial``, ``process`` (local pool) and ``dask`` (dask.distributed).

They run the independent nodes of one DAG generation (e.g. the evaluation scenario grid).
Tasks are picklable; results come back as each finishes so the engine can cache them at
once (a killed run loses only what was in flight). ``dask`` is imported only when used; with
no ``address`` it starts a ``LocalCluster`` on the loopback interface, with an address it
connects to an existing scheduler — the path for users who outgrow one machine.

``process`` workers share the machine's cores: each limits its BLAS/OpenMP pools to
⌊CPUs / workers⌋ threads (threadpoolctl), since every spawned worker's OpenBLAS would start one
thread per core and, with two workers on two cores, their spinning threads slow a dense
per-sample computation (an NMPC's condensed QP) by about ten times.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, ClassVar

from pydantic import Field

from aurora_flow.contracts import ExecutorPlugin, NoParams, PluginParams
from aurora_flow.hookspecs import hookimpl


#: the thread-count variables of OpenBLAS, OpenMP and MKL
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


class SerialExecutor(ExecutorPlugin):
    name: ClassVar[str] = "serial"
    version: ClassVar[str] = "1.0.0"
    Params: ClassVar[type[PluginParams]] = NoParams
    description: ClassVar[str] = "run tasks one after another in this process"

    def run_tasks(self, fn: Callable[[Any], Any], tasks: Sequence[Any], params: PluginParams) -> Iterator[tuple[int, Any]]:
        for index, task in enumerate(tasks):
            yield index, fn(task)


class PoolParams(PluginParams):
    workers: int | None = Field(default=None, ge=1, description="default: number of CPUs")


class ProcessExecutor(ExecutorPlugin):
    name: ClassVar[str] = "process"
    version: ClassVar[str] = "1.0.0"
    Params: ClassVar[type[PluginParams]] = PoolParams
    description: ClassVar[str] = "local process pool (spawned workers)"

    def run_tasks(self, fn: Callable[[Any], Any], tasks: Sequence[Any], params: PluginParams) -> Iterator[tuple[int, Any]]:
        if len(tasks) <= 1:
            yield from SerialExecutor().run_tasks(fn, tasks, NoParams())
            return
        assert isinstance(params, PoolParams)
        workers = min(params.workers or os.cpu_count() or 1, len(tasks))
        context = multiprocessing.get_context("spawn")
        threads = max(1, (os.cpu_count() or 1) // workers)
        with ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=share_cores,
                                 initargs=(threads,)) as pool:
            futures = {pool.submit(fn, task): index for index, task in enumerate(tasks)}
            for future in as_completed(futures):
                yield futures[future], future.result()


def share_cores(threads: int) -> None:
    """Limit this process's native thread pools (BLAS, OpenMP) to ``threads`` for its lifetime:
    the environment for libraries loaded later (OpenBLAS reads it when it loads), threadpoolctl
    for those already loaded."""
    from threadpoolctl import threadpool_limits

    for var in THREAD_VARIABLES:
        os.environ[var] = str(threads)
    threadpool_limits(limits=threads)


class DaskParams(PluginParams):
    address: str | None = Field(default=None, description="scheduler address; default: a LocalCluster on 127.0.0.1")
    workers: int = Field(default=2, ge=1)


class DaskExecutor(ExecutorPlugin):
    name: ClassVar[str] = "dask"
    version: ClassVar[str] = "1.0.0"
    Params: ClassVar[type[PluginParams]] = DaskParams
    description: ClassVar[str] = "dask.distributed (LocalCluster on loopback, or a given scheduler)"

    def run_tasks(self, fn: Callable[[Any], Any], tasks: Sequence[Any], params: PluginParams) -> Iterator[tuple[int, Any]]:
        try:
            from distributed import Client, LocalCluster, as_completed as dask_completed
        except ImportError as exc:  # pragma: no cover - depends on the extra
            raise ImportError("the dask executor needs the 'dask' extra: pip install 'aurora-flow[dask]'",
                              name=exc.name) from exc
        assert isinstance(params, DaskParams)
        if not tasks:  # do not start a cluster for nothing
            return
        cluster = None
        if params.address:
            client = Client(params.address)
        else:
            cluster = LocalCluster(
                n_workers=params.workers, threads_per_worker=1, processes=True,
                host="127.0.0.1", dashboard_address=None,
            )
            client = Client(cluster)
        try:
            futures = {client.submit(fn, task, pure=False): index for index, task in enumerate(tasks)}
            for future in dask_completed(list(futures)):
                yield futures[future], future.result()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


@hookimpl
def aurora_executors() -> list[ExecutorPlugin]:
    return [SerialExecutor(), ProcessExecutor(), DaskExecutor()]
