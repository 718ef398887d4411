"""Spreading an evaluation's trials over processes: in this process, local worker processes,
or a Ray cluster (:mod:`asyncnav.workers`).

An evaluation's trials are dealt round-robin to the workers (worker w of W flies trials w,
w + W, ...; :mod:`asyncnav.evaluation.trials`) and its envs shared between them. Each worker
flies its part with its own copy of the pilot (sent pickled) on one core, and the parts merge
into one
:class:`~asyncnav.evaluation.trials.TrialResults`. The trials' worlds depend on their numbers
alone, so every split flies the same worlds (a learned pilot's numbers may differ in float
rounding, its CNN batches being cut differently). Progress (trials ended) streams back from
every worker.
"""

from __future__ import annotations

import pickle
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from asyncnav.evaluation.trials import TrialResults, fly_trials
from asyncnav.pilots import Pilot
from asyncnav.workers import Channel, run_tasks


@dataclass(frozen=True)
class Shard:
    """The trials ``first``, ``first`` + ``stride``, ... below ``trials`` of seed ``seed``,
    flown on ``num_envs`` envs configured by ``env_kwargs``."""

    first: int
    num_envs: int
    stride: int
    trials: int
    seed: int
    env_kwargs: dict[str, Any]


def shards(
    trials: int, num_envs: int, workers: int, seed: int, env_kwargs: dict[str, Any]
) -> list[Shard]:
    """The trials dealt round-robin to at most ``workers`` parts, ``num_envs`` envs (at most
    ``trials``) shared between them as evenly as they go."""
    if trials < 1 or num_envs < 1 or workers < 1:
        raise ValueError(
            f"trials, num_envs and workers must be >= 1, got {trials}, {num_envs}, {workers}"
        )
    envs = min(trials, num_envs)
    parts = min(workers, envs)
    bounds = [round(k * envs / parts) for k in range(parts + 1)]
    return [
        Shard(w, bounds[w + 1] - bounds[w], parts, trials, seed, dict(env_kwargs))
        for w in range(parts)
    ]


def fly_shard(
    pilot: Pilot,
    shard: Shard,
    report: Callable[[int], None] | None,
    stopped: Callable[[], bool] | None = None,
) -> TrialResults:
    """Fly one shard with ``pilot`` in this process (:func:`fly_trials`)."""
    return fly_trials(
        pilot,
        trials=shard.trials,
        first=shard.first,
        stride=shard.stride,
        num_envs=shard.num_envs,
        seed=shard.seed,
        env_kwargs=shard.env_kwargs,
        report=report,
        stopped=stopped,
    )


def portable(pilot: Pilot) -> bytes:
    """``pilot`` pickled for a worker, its caches dropped first (:meth:`Pilot.reset`)."""
    pilot.reset()
    try:
        return pickle.dumps(pilot)
    except Exception as e:  # pickle raises TypeError, AttributeError or PicklingError
        raise TypeError(
            f"the pilot ({type(pilot).__name__}) cannot be sent to worker processes ({e}); "
            "fly it with workers=1, or give a pilot by name or policy file"
        ) from e


def _fly_pickled(blob: bytes, shard: Shard, channel: Channel) -> TrialResults:
    """A worker's task: fly ``shard`` with the pickled pilot, counting ended trials back, and
    stop when the run failed in another worker."""
    return fly_shard(pickle.loads(blob), shard, channel.put, channel.stopped)


def run_shards(
    pilot: Pilot,
    parts: Sequence[Shard],
    *,
    workers: int = 1,
    ray_address: str | None = None,
    report: Callable[[int], None] | None = None,
) -> TrialResults:
    """Fly ``parts`` in this process (one part, or ``workers`` == 1 and no ``ray_address``),
    on up to ``workers`` local processes, or as Ray tasks on the cluster at ``ray_address``
    (:func:`asyncnav.workers.run_tasks`); ``report(n)`` hears of every n trials ended."""
    if ray_address is None and (workers <= 1 or len(parts) == 1):
        return TrialResults.merge([fly_shard(pilot, part, report) for part in parts])
    blob = portable(pilot)
    results = run_tasks(
        _fly_pickled,
        [(blob, part) for part in parts],
        workers=workers,
        ray_address=ray_address,
        receive=report,
    )
    return TrialResults.merge(results)
