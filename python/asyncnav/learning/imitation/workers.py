"""DART data flown in parallel: one task per worker (worker k flies seed + k) on local
processes or a Ray cluster (:func:`asyncnav.workers.run_tasks`), the data sets saved to a
directory and joined in worker order, finished workers never flown again. With Ray the
directory must be one every node sees (a shared file system)."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import tempfile
import time
from functools import partial
from pathlib import Path

import numpy as np
import torch

from asyncnav.files import write_atomically, write_text_atomically
from asyncnav.learning.imitation.collection import Rollout
from asyncnav.learning.imitation.config import ImitationConfig
from asyncnav.learning.imitation.dataset import FIELDS, Dataset
from asyncnav.learning.imitation.history import iteration_stats
from asyncnav.pilots import Pilot
from asyncnav.workers import Channel, run_tasks


def collect_worker(
    config: ImitationConfig, teacher: Pilot, worker: int, out_dir: str, channel: Channel
) -> list | None:
    """Worker ``worker`` of :func:`collect_in_workers` (in its own process): flies every
    iteration with the teacher, saves its data set as ``{worker}_{field}.npy`` in
    ``out_dir`` and returns, per iteration, the outcome counts and the seconds it took; or
    returns None, having saved nothing, once ``channel.stopped()`` (another worker failed).
    Log lines go to ``channel.put``."""
    torch.set_num_threads(1)
    rng = np.random.default_rng(config.seed)
    rollout = Rollout(config, rng)
    data = Dataset()
    runs = []
    try:
        for it in range(config.iterations):
            if channel.stopped():
                return None
            t0 = time.perf_counter()
            outcomes = rollout.run(config.steps_per_iteration, teacher, None, 1.0, data)
            runs.append((outcomes, time.perf_counter() - t0))
            channel.put(f"worker {worker}: iteration {it} flown in {runs[-1][1]:.0f} s")
    finally:
        rollout.close()
    for key in FIELDS:  # one field at a time, its parts freed once saved
        array = np.concatenate(data.parts.pop(key))
        write_atomically(Path(out_dir) / f"{worker}_{key}.npy", partial(np.save, arr=array))
        del array  # before the next field is joined
    # Written last: a worker whose marker exists has saved everything (a resumed run skips it).
    marker = json.dumps([[outcomes.tolist(), seconds] for outcomes, seconds in runs])
    write_text_atomically(_worker_marker(out_dir, worker), marker)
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


def collect_in_workers(
    config: ImitationConfig,
    teacher: Pilot,
    log,
    data_dir: str | Path | None = None,
    ray_address: str | None = None,
):
    """DART data flown by ``config.collect_workers`` workers (worker k: seed + k), at most
    one process per core at a time (or, with ``ray_address``, as Ray tasks of one CPU on
    that cluster); returns the joined data set (worker order) and one history entry per
    iteration, its episodes summed over the workers and its time the slowest worker's.

    The workers save into ``data_dir`` (a temporary directory when None). Workers whose
    data sets ``data_dir`` already holds complete are not flown again.

    The first worker to fail stops the rest (those running end after their current
    iteration, those waiting never start) and its exception is raised here.
    """
    workers = config.collect_workers
    # More processes than cores would not fly faster, and each holds its data in memory.
    processes = min(workers, os.cpu_count() or 1)
    if data_dir is None:
        directory = tempfile.TemporaryDirectory(prefix="asyncnav-dart-")
    else:
        Path(data_dir).mkdir(parents=True, exist_ok=True)
        directory = contextlib.nullcontext(str(data_dir))
    with directory as out_dir:
        finished = _finished_workers(out_dir, workers)
        if finished:
            log(f"workers {sorted(finished)}: data already flown in {out_dir}")
        todo = [k for k in range(workers) if k not in finished]
        calls = [
            (
                dataclasses.replace(config, seed=config.seed + k, collect_workers=1),
                teacher,
                k,
                out_dir,
            )
            for k in todo
        ]
        results = (
            run_tasks(
                collect_worker, calls, workers=processes, ray_address=ray_address, receive=log
            )
            if calls
            else []
        )
        flown = dict(zip(todo, results, strict=True))
        runs = [finished[k] if k in finished else flown[k] for k in range(workers)]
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
