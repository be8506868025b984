"""Independent work items run here, in local worker processes, or on a Dask cluster.

The design search and the tolerance analysis hand their items to `map_tasks`: each item is a
picklable argument of a module-level function; finished items are reported as they come in, and
a set cancel event stops the rest (running cluster items are cancelled, local ones finish).
"""

from __future__ import annotations

import multiprocessing
import os
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor
from concurrent.futures import wait as wait_local
from contextlib import contextmanager
from typing import Any

from hardware.base import OperationCancelledError

POLL_S = 0.25  # a run on workers checks its cancel flag this often
WORKER_THREADS = dict.fromkeys(("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"), "1")


def map_tasks(
    function: Callable[[Any], Any],
    tasks: Sequence[Any],
    done: Callable[[int, Any], None] | None = None,
    cancel: threading.Event | None = None,
    scheduler: Any = None,
    workers: int = 1,
    in_process: Callable[[Any], Any] | None = None,
) -> tuple[list[Any], bool]:
    """The results of `function(task)` in task order (None where an item did not run) and
    whether `cancel` stopped the run. `scheduler`: a Dask scheduler address or Client; else
    `workers` > 1 local processes; else here, item after item, through `in_process` (default
    `function`), whose OperationCancelledError stops the run. `done(index, result)` hears of
    each finished item."""

    def cancelled() -> bool:
        return cancel is not None and cancel.is_set()

    results: list[Any] = [None] * len(tasks)
    if scheduler is None and workers <= 1:
        call = in_process or function
        for number, task in enumerate(tasks):
            if cancelled():
                break
            try:
                results[number] = call(task)
            except OperationCancelledError:
                break
            if done is not None:
                done(number, results[number])
        return results, cancelled()
    if scheduler is not None:
        from dask.distributed import Client, wait

        client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
        futures = client.map(function, list(tasks), pure=False)

        def waited(pending):
            try:
                return wait(pending, timeout=POLL_S, return_when="FIRST_COMPLETED")
            except TimeoutError:  # nothing finished within the poll: check the cancel flag
                return set(), pending

        def stop(pending) -> None:
            client.cancel(list(pending))

        return _collect(futures, waited, stop, results, done, cancelled)
    # spawned, not forked: a fork of a process running Qt or other threads can deadlock
    with (
        single_threaded_children(),
        ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool,
    ):
        futures = [pool.submit(function, task) for task in tasks]

        def waited_local(pending):
            return wait_local(pending, timeout=POLL_S, return_when=FIRST_COMPLETED)

        def stop_local(pending) -> None:
            for future in pending:
                future.cancel()

        return _collect(futures, waited_local, stop_local, results, done, cancelled)


@contextmanager
def single_threaded_children() -> Iterator[None]:
    """Worker processes started meanwhile run their BLAS and OpenMP single-threaded: a worker
    per core, each with a thread pool the size of the machine, would oversubscribe the cores."""
    saved = {name: os.environ.get(name) for name in WORKER_THREADS}
    os.environ.update(WORKER_THREADS)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def _collect(futures, waited, stop, results, done, cancelled) -> tuple[list[Any], bool]:
    order = {id(future): number for number, future in enumerate(futures)}
    pending = set(futures)
    while pending:
        if cancelled():
            stop(pending)
            break
        finished, pending = waited(pending)
        for future in finished:
            number = order[id(future)]
            results[number] = future.result()
            if done is not None:
                done(number, results[number])
    return results, cancelled()
