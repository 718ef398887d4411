"""Running independent tasks on worker processes: local ones by default, a Ray cluster's CPUs
when given its address. Evaluations (:mod:`asyncnav.evaluation.parallel`) and the imitation
recipe's data collection (:mod:`asyncnav.learning.imitation.workers`) both run here.

:func:`run_tasks` calls ``fn(*args, channel)`` once per argument tuple, each call in a worker
of one core (one torch thread, one simulator thread). ``channel.put(item)`` streams an item
(a progress count, a log line) back to the caller's ``receive`` while the tasks run;
``channel.stopped()`` turns True once another task has failed, so a long task can end early.
The first failure is raised in the caller after the others have stopped; tasks not yet
started never start.

Local workers are :mod:`concurrent.futures` processes started by ``spawn`` (forking a
process that runs torch's or the simulator's threads is not safe); on Ray each call is a
remote task of one CPU (``ray`` from the ``ray`` extra), the channel a Ray queue and the stop
flag a Ray actor.
"""

from __future__ import annotations

import multiprocessing
import queue
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any


def one_core() -> None:
    """Give this worker process one core: one torch thread, one simulator thread."""
    import torch

    import asyncnav

    torch.set_num_threads(1)
    asyncnav.set_num_threads(1)


class Channel:
    """What a task holds of the caller: ``put(item)`` sends an item, ``stopped()`` tells
    whether the run is being stopped. Built by :func:`run_tasks` over a local manager's
    queue and event, or a Ray queue and actor."""

    def __init__(self, items: Any, stop: Any, ray_stop: bool = False):
        self._items, self._stop, self._ray_stop = items, stop, ray_stop

    def put(self, item: Any) -> None:
        self._items.put(item)

    def stopped(self) -> bool:
        if self._ray_stop:
            import ray

            return bool(ray.get(self._stop.is_set.remote()))
        return self._stop.is_set()


def _call(fn: Callable, args: tuple, channel: Channel) -> Any:
    one_core()
    return fn(*args, channel)


def _drain(items: Any, receive: Callable[[Any], None] | None, empty: tuple) -> None:
    """Pass every item waiting in ``items`` to ``receive``; ``empty``: what the queue's
    ``get_nowait`` raises when none waits."""
    while True:
        try:
            item = items.get_nowait()
        except empty:
            return
        if receive is not None:
            receive(item)


def _failure(futures: Sequence) -> BaseException | None:
    for f in futures:
        if f.done() and not f.cancelled() and f.exception() is not None:
            return f.exception()
    return None


def run_tasks(
    fn: Callable[..., Any],
    calls: Sequence[tuple],
    *,
    workers: int,
    ray_address: str | None = None,
    receive: Callable[[Any], None] | None = None,
) -> list[Any]:
    """``[fn(*args, channel) for args in calls]``, on up to ``workers`` local processes, or
    as Ray tasks on the cluster at ``ray_address`` ("auto": the cluster this machine is in;
    "local": start one here). ``fn`` and the arguments must pickle (``fn`` at a module's top
    level). Items the tasks put on their channel reach ``receive`` in this process."""
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if ray_address is not None:
        return _run_ray(fn, calls, ray_address, receive)
    context = multiprocessing.get_context("spawn")
    try:
        manager = context.Manager()
    except EOFError as e:
        # A spawned process re-runs the caller's main module: one read from stdin cannot be
        # re-run, and one without a main guard spawns again; the child dies before it answers.
        raise RuntimeError(
            "worker processes could not start: they re-import the main script, which must be "
            "a file (with its work under `if __name__ == '__main__':`), not code read from "
            "stdin; run with workers=1, or from a script file"
        ) from e
    with manager:
        channel = Channel(manager.Queue(), manager.Event())
        with ProcessPoolExecutor(max_workers=min(workers, len(calls)), mp_context=context) as pool:
            futures = [pool.submit(_call, fn, args, channel) for args in calls]
            pending = set(futures)
            failure = None
            while pending and failure is None:
                _, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                _drain(channel._items, receive, (queue.Empty,))
                failure = _failure(futures)
            if failure is not None:
                channel._stop.set()
                for f in pending:
                    f.cancel()  # those not yet started
                wait(pending)
            _drain(channel._items, receive, (queue.Empty,))
        if failure is not None:
            raise failure
        return [f.result() for f in futures]


def require_ray(what: str) -> Any:
    """The ``ray`` module, or an ImportError telling how to install it for ``what``."""
    try:
        import ray
    except ImportError as e:
        raise ImportError(
            f"{what} needs Ray: pip install 'asyncnav[ray]' (or pip install 'ray[default]')"
        ) from e
    return ray


class _StopFlag:
    """A flag shared by Ray tasks (wrapped as an actor by :func:`_run_ray`)."""

    def __init__(self) -> None:
        self.flag = False

    def set(self) -> None:
        self.flag = True

    def is_set(self) -> bool:
        return self.flag


def _connect(address: str):
    """The ray module, connected to the cluster at ``address`` ("local": one started here)."""
    ray = require_ray("--ray")
    if not ray.is_initialized():
        ray.init(address=None if address == "local" else address, log_to_driver=False)
    return ray


def ray_cpus(address: str) -> int:
    """CPUs of the Ray cluster at ``address`` (connecting to it): the number of one-CPU tasks
    that run at once there."""
    return max(1, int(_connect(address).cluster_resources().get("CPU", 1)))


def _run_ray(
    fn: Callable, calls: Sequence[tuple], address: str, receive: Callable[[Any], None] | None
) -> list[Any]:
    ray = _connect(address)
    from ray.util.queue import Empty, Queue

    items = Queue()
    stop = ray.remote(_StopFlag).remote()
    channel = Channel(items, stop, ray_stop=True)
    task = ray.remote(num_cpus=1)(_call)
    refs = [task.remote(fn, args, channel) for args in calls]
    pending = list(refs)
    failure = None
    try:
        while pending and failure is None:
            finished, pending = ray.wait(pending, num_returns=1, timeout=0.2)
            _drain(items, receive, (Empty,))
            for ref in finished:
                try:
                    ray.get(ref)
                except Exception as e:  # the task's own exception, wrapped by Ray
                    failure = e
                    break
        if failure is not None:
            ray.get(stop.set.remote())
            for ref in pending:
                ray.cancel(ref)
            raise failure
        _drain(items, receive, (Empty,))  # a put blocks until queued: none is under way
        return ray.get(refs)
    finally:
        items.shutdown()
        ray.kill(stop)
