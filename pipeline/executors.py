"""Executors of a batch: the same task function on a local process pool or on Ray.

Both map a picklable function over tasks and yield the results as they finish,
either over a fixed list (``map_unordered``) or pulling each next task from a
callable when a worker frees up (``map_queue``: the caller may add tasks after
each result, e.g. the simulations of a recording once its perception is done):

* :class:`LocalExecutor`: ``multiprocessing`` with the *spawn* start method (a
  worker never inherits the driver's threads — RunLog's flusher thread is not
  fork-safe — nor its memory) and ``maxtasksperchild``: each worker process is
  replaced after ``tasks_per_worker`` tasks, so its memory stays flat over
  hundreds of runs.
* :class:`RayExecutor`: ``ray.remote`` of the same function, one CPU per task,
  ``max_calls`` recycling the worker processes in the same way; a local Ray
  instance with ``workers`` CPUs, or the cluster at ``address``. At most
  2 × the cluster's CPUs are in flight, so the object store holds few results.

>>> ex = LocalExecutor(1, 2)
>>> sorted(ex.map_unordered(abs, [-1, -2]))
[1, 2]
>>> todo = [-1, -2]
>>> sorted(ex.map_queue(abs, lambda: todo.pop() if todo else None))
[1, 2]
>>> ex.close()
"""

from __future__ import annotations

import multiprocessing
import queue
import socket
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from replay.errors import InputError


class LocalExecutor:
    """A spawn-context process pool whose workers are recycled every ``tasks_per_worker``."""

    def __init__(self, workers: int, tasks_per_worker: int = 8) -> None:
        ctx = multiprocessing.get_context("spawn")
        self.workers = workers
        self.pool = ctx.Pool(processes=workers, maxtasksperchild=max(1, tasks_per_worker))

    def map_unordered(self, fn: Callable[[Any], Any], tasks: Iterable[Any]) -> Iterator[Any]:
        """``fn(task)`` for every task, in the order they finish."""
        yield from self.pool.imap_unordered(fn, tasks, chunksize=1)

    def map_queue(self, fn: Callable[[Any], Any], next_task: Callable[[], Any]) -> Iterator[Any]:
        """``fn(task)`` for tasks pulled from ``next_task()`` (None: nothing ready) whenever a
        worker is free, in the order they finish; ends when nothing is running or ready.
        Between two results the caller may make new tasks ready."""
        done: queue.SimpleQueue[tuple[bool, Any]] = queue.SimpleQueue()
        running = 0
        while True:
            while running < self.workers:
                task = next_task()
                if task is None:
                    break
                self.pool.apply_async(fn, (task,), callback=lambda r: done.put((True, r)),
                                      error_callback=lambda e: done.put((False, e)))  # fmt: skip
                running += 1
            if not running:
                return
            ok, value = done.get()
            running -= 1
            if not ok:
                raise value
            yield value

    def close(self) -> None:
        """Stop the workers."""
        self.pool.terminate()
        self.pool.join()


def check_ray_address(address: str, timeout_s: float = 5.0) -> None:
    """InputError (one line) unless something answers at ``host:port`` (``auto``/``ray://``
    addresses are left to Ray)."""
    if address == "auto":
        return
    hostport = address.split("://", 1)[-1]
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise InputError(f"--address {address}: expected HOST:PORT of a Ray head "
                         "(e.g. 10.0.0.5:6379), or 'auto'")  # fmt: skip
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        raise InputError(f"--address {address}: no Ray head answers there ({exc.strerror or exc}); "
                         "start one with 'ray start --head' or leave out --address") from None


class RayExecutor:
    """The same task function as Ray tasks (a local instance, or the cluster at ``address``)."""

    def __init__(self, workers: int, tasks_per_worker: int = 8, address: str | None = None
                 ) -> None:  # fmt: skip
        try:
            import ray
        except ImportError:
            raise InputError("--executor ray: Ray is not installed; "
                             "pip install -e '.[ray]'") from None
        self.ray = ray
        if address:
            check_ray_address(address)
            ray.init(address=address, log_to_driver=False, configure_logging=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
                     configure_logging=False)  # fmt: skip
        self.cpus = max(1, int(ray.cluster_resources().get("CPU", workers)))
        self.max_calls = max(1, tasks_per_worker)

    def map_unordered(self, fn: Callable[[Any], Any], tasks: Iterable[Any]) -> Iterator[Any]:
        """``fn(task)`` for every task on the cluster, in the order they finish."""
        ray = self.ray
        remote = ray.remote(num_cpus=1, max_calls=self.max_calls, max_retries=0)(fn)
        pending = iter(tasks)
        in_flight: list[Any] = []
        for task in pending:
            in_flight.append(remote.remote(task))
            if len(in_flight) >= 2 * self.cpus:
                break
        while in_flight:
            done, in_flight = ray.wait(in_flight, num_returns=1)
            nxt = next(pending, None)
            if nxt is not None:
                in_flight.append(remote.remote(nxt))
            yield ray.get(done[0])

    def map_queue(self, fn: Callable[[Any], Any], next_task: Callable[[], Any]) -> Iterator[Any]:
        """As :meth:`LocalExecutor.map_queue`, one task per cluster CPU in flight."""
        ray = self.ray
        remote = ray.remote(num_cpus=1, max_calls=self.max_calls, max_retries=0)(fn)
        in_flight: list[Any] = []
        while True:
            while len(in_flight) < self.cpus:
                task = next_task()
                if task is None:
                    break
                in_flight.append(remote.remote(task))
            if not in_flight:
                return
            done, in_flight = ray.wait(in_flight, num_returns=1)
            yield ray.get(done[0])

    def close(self) -> None:
        """Disconnect (and stop the local instance)."""
        self.ray.shutdown()


def make_executor(kind: str, workers: int, tasks_per_worker: int = 8,
                  address: str | None = None) -> LocalExecutor | RayExecutor:  # fmt: skip
    """The executor named ``kind`` (``local`` or ``ray``)."""
    if kind == "local":
        if address:
            raise InputError("--address is for --executor ray")
        return LocalExecutor(workers, tasks_per_worker)
    if kind == "ray":
        return RayExecutor(workers, tasks_per_worker, address)
    raise InputError(f"--executor {kind}: use local or ray")
