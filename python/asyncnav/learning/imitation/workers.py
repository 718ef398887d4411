"""DART data flown in parallel: one spawned process per worker (worker k flies seed + k), the
data sets saved to a directory and joined in worker order, finished workers never flown again."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import multiprocessing
import os
import queue
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from pathlib import Path

import numpy as np
import torch

from asyncnav.learning.imitation.collection import Rollout
from asyncnav.learning.imitation.config import ImitationConfig
from asyncnav.learning.imitation.dataset import FIELDS, Dataset
from asyncnav.learning.imitation.history import iteration_stats
from asyncnav.learning.work_dir import write_atomically
from asyncnav.pilots import Pilot


def collect_worker(
    config: ImitationConfig, teacher: Pilot, worker: int, out_dir: str, progress, stop
) -> list | None:
    """Worker ``worker`` of :func:`collect_in_workers` (in its own process): flies every
    iteration with the teacher, saves its data set as ``{worker}_{field}.npy`` in
    ``out_dir`` and returns, per iteration, the outcome counts and the seconds it took; or
    returns None, having saved nothing, once ``stop`` (an Event) is set by another worker's
    failure."""
    torch.set_num_threads(1)
    rng = np.random.default_rng(config.seed)
    rollout = Rollout(config, rng)
    data = Dataset()
    runs = []
    try:
        for it in range(config.iterations):
            if stop.is_set():
                return None
            t0 = time.perf_counter()
            outcomes = rollout.run(config.steps_per_iteration, teacher, None, 1.0, data)
            runs.append((outcomes, time.perf_counter() - t0))
            progress.put(f"worker {worker}: iteration {it} flown in {runs[-1][1]:.0f} s")
    finally:
        rollout.close()
    for key in FIELDS:  # one field at a time, its parts freed once saved
        array = np.concatenate(data.parts.pop(key))
        write_atomically(Path(out_dir) / f"{worker}_{key}.npy", partial(np.save, arr=array))
        del array  # before the next field is joined
    # Written last: a worker whose marker exists has saved everything (a resumed run skips it).
    marker = json.dumps([[outcomes.tolist(), seconds] for outcomes, seconds in runs])
    write_atomically(_worker_marker(out_dir, worker), lambda f: f.write(marker.encode()))
    return runs


def _worker_marker(out_dir: str | Path, worker: int) -> Path:
    return Path(out_dir) / f"{worker}_runs.json"


def _finished_workers(out_dir: str | Path, workers: int) -> dict[int, list]:
    """The runs of the workers whose data sets in ``out_dir`` are complete (by their marker)."""
    finished = {}
    for k in range(workers):
        marker = _worker_marker(out_dir, k)
        if marker.is_file():
            runs = json.loads(marker.read_text())
            finished[k] = [(np.asarray(outcomes), seconds) for outcomes, seconds in runs]
    return finished


def _failed(job) -> bool:
    """Whether a future of :func:`collect_in_workers` ended in an exception."""
    return job.done() and not job.cancelled() and job.exception() is not None


def collect_in_workers(
    config: ImitationConfig, teacher: Pilot, log, data_dir: str | Path | None = None
):
    """DART data flown by ``config.collect_workers`` workers (worker k: seed + k), at most
    one process per core at a time; returns the joined data set (worker order) and one
    history entry per iteration, its episodes summed over the workers and its time the
    slowest worker's.

    The workers save into ``data_dir`` (a temporary directory when None). Workers whose
    data sets ``data_dir`` already holds complete are not flown again.

    The first worker to fail stops the rest (those running end after their current
    iteration, those waiting never start) and its exception is raised here.
    """
    workers = config.collect_workers
    # More processes than cores would not fly faster, and each holds its data in memory.
    processes = min(workers, os.cpu_count() or 1)
    context = multiprocessing.get_context("spawn")  # no forked copy of torch's thread pools
    if data_dir is None:
        directory = tempfile.TemporaryDirectory(prefix="asyncnav-dart-")
    else:
        Path(data_dir).mkdir(parents=True, exist_ok=True)
        directory = contextlib.nullcontext(str(data_dir))
    with directory as out_dir, context.Manager() as m:
        finished = _finished_workers(out_dir, workers)
        if finished:
            log(f"workers {sorted(finished)}: data already flown in {out_dir}")
        progress, stop = m.Queue(), m.Event()
        with ProcessPoolExecutor(processes, mp_context=context) as pool:
            jobs = {
                k: pool.submit(
                    collect_worker,
                    dataclasses.replace(config, seed=config.seed + k, collect_workers=1),
                    teacher,
                    k,
                    out_dir,
                    progress,
                    stop,
                )
                for k in range(workers)
                if k not in finished
            }
            failed = None
            while failed is None and not all(job.done() for job in jobs.values()):
                try:
                    log(progress.get(timeout=1.0))
                except queue.Empty:
                    pass
                failed = next((job for job in jobs.values() if _failed(job)), None)
            if failed is not None:
                stop.set()
                for job in jobs.values():
                    job.cancel()  # those not yet started
        while not progress.empty():
            log(progress.get())
        if failed is not None:
            failed.result()  # raises the worker's exception
        runs = [finished[k] if k in finished else jobs[k].result() for k in range(workers)]
        # Memory-mapped, so that only the joined copy is ever in memory (3 M samples: 5 GB).
        arrays = {
            key: torch.from_numpy(
                np.concatenate(
                    [
                        np.load(Path(out_dir) / f"{k}_{key}.npy", mmap_mode="r")
                        for k in range(workers)
                    ]
                )
            )
            for key in FIELDS
        }
    per_iteration = len(arrays["state"]) // config.iterations
    history = []
    for it in range(config.iterations):
        outcomes = sum(worker_runs[it][0] for worker_runs in runs)
        seconds = max(worker_runs[it][1] for worker_runs in runs)
        history.append(
            iteration_stats(
                config, it, 1.0, outcomes, per_iteration * (it + 1), seconds, 0.0, [], None
            )
        )
    return arrays, history
