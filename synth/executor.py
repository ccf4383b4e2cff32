"""Where batch work runs: in this process, on a local process pool, or on a Dask cluster.

Batch compiles (one task per spec) and Monte-Carlo verification (one task per chunk of
members) only need an ordered ``map``. Tasks are pure functions of their (pickled)
arguments and seeded, so a result does not depend on which executor ran it.

The Dask scheduler address comes from ``--dask ADDRESS`` or, failing that, from the
config key ``dask`` in the ``[tool.synth]`` table of ``pyproject.toml`` in the working
directory (``jobs`` there sets the default local pool size).
"""
from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

from .errors import InputError
from .project import find_root, read_config

__all__ = ["Executor", "open_executor", "project_config"]


class Executor:
    """An ordered ``map`` over one of the backends; ``kind`` is ``serial``, ``process`` or ``dask``."""

    def __init__(self, kind: str, impl=None, workers: int = 1, address: str | None = None):
        self.kind, self._impl, self.workers, self.address = kind, impl, workers, address

    def map(self, fn, tasks):
        """Results of ``fn`` over ``tasks`` in task order (an iterator for the local backends).

        ``tasks`` is consumed before this returns; on a process pool each task is submitted as
        the iterable yields it, so a generator that prepares tasks keeps the workers busy meanwhile.
        """
        if self.kind == "process":
            return self._impl.map(fn, tasks)
        tasks = list(tasks)
        if self.kind == "serial":
            return map(fn, tasks)
        futures = self._impl.map(fn, tasks, pure=False)
        return iter(self._impl.gather(futures))

    def describe(self) -> str:
        if self.kind == "dask":
            return f"Dask cluster at {self.address} ({self.workers} workers)"
        if self.kind == "process":
            return f"local process pool ({self.workers} processes)"
        return "this process"


def project_config(directory: str | Path = ".") -> dict:
    """The ``[tool.synth]`` table of the project ``directory`` belongs to (see :mod:`synth.project`; empty
    outside any project)."""
    return read_config(find_root(directory))


@contextmanager
def open_executor(jobs: int = 1, dask: str | object | None = None, dask_timeout_s: float = 10.0,
                  preload: tuple = ()):
    """Context manager yielding an :class:`Executor`.

    Parameters
    ----------
    jobs : int
        Local processes (1: run in this process).
    dask : str or distributed cluster, optional
        Scheduler address (``tcp://host:8786``) or a cluster object (e.g. ``LocalCluster``);
        overrides ``jobs``.
    dask_timeout_s : float
        How long to try to reach the scheduler before giving up, s.
    preload : tuple of str
        Modules every local worker imports as it starts; the workers are started at once, so
        their imports run while the caller is still preparing the tasks.
    """
    if dask is not None:
        try:
            from distributed import Client
        except ImportError:
            raise InputError("--dask needs the 'distributed' package: pip install 'synth[dask]'") from None
        try:
            client = Client(dask, timeout=f"{dask_timeout_s}s", set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot reach the Dask scheduler at {dask}: {exc}") from None
        try:
            n = len(client.scheduler_info().get("workers", {}))
            yield Executor("dask", client, n, str(getattr(dask, "scheduler_address", dask)))
        finally:
            client.close()
        return
    if jobs <= 1:
        yield Executor("serial")
        return
    import multiprocessing
    import os
    from concurrent.futures import ProcessPoolExecutor
    threads = max(1, (os.cpu_count() or 1) // jobs)
    # forkserver, not fork: the kernel's OpenMP runtime must not be forked from a process that already runs it
    ctx = multiprocessing.get_context("forkserver")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_worker_start,
                             initargs=(threads, tuple(preload))) as pool:
        for _ in range(jobs):  # the pool starts a worker per submitted task: start them all now
            pool.submit(int)
        yield Executor("process", pool, jobs)


def _worker_start(n: int, preload: tuple = ()) -> None:
    """Pool initializer: the kernel's threads per worker, so that jobs x threads does not exceed the cores,
    and the modules the tasks will need.

    Oversubscribed OpenMP threads spin-wait for each other; on 2 cores, 2 workers with 2 threads
    each ran the kernel several times slower than 1 thread each.
    """
    import importlib

    import numba
    numba.set_num_threads(n)
    for name in preload:
        importlib.import_module(name)
