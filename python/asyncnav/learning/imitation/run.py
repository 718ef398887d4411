"""The imitation run loop: DAgger or DART flown in this process (fitting after each iteration)
or by parallel workers, then the final fit."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import torch

from asyncnav.learning.imitation.collection import Rollout
from asyncnav.learning.imitation.config import ImitationConfig
from asyncnav.learning.imitation.dataset import FIELDS, Dataset
from asyncnav.learning.imitation.fit import final_fit, fit, make_student, mode_error
from asyncnav.learning.imitation.history import iteration_stats, log_iteration, loss_text
from asyncnav.learning.imitation.workers import collect_in_workers
from asyncnav.learning.work_dir import claim_work_dir
from asyncnav.models.policy import TEMPolicy
from asyncnav.pilots import ForestPlanner, GapFollower, KinodynamicPlanner, Pilot, as_pilot
from asyncnav.pilots.learned import LearnedPilot

#: The teachers by the name an imitation config gives.
TEACHERS = {"planner": ForestPlanner, "kinodynamic": KinodynamicPlanner, "gap": GapFollower}


def make_teacher(config: ImitationConfig) -> GapFollower | ForestPlanner | KinodynamicPlanner:
    """The teacher ``config.teacher`` names, with ``config.teacher_options``."""
    return TEACHERS[config.teacher](**(config.teacher_options or {}))


def imitate(
    config: ImitationConfig,
    expert: Pilot | None = None,
    *,
    log=print,
    work_dir: str | Path | None = None,
    checkpoint_every: int = 5000,
    ray_address: str | None = None,
) -> tuple[TEMPolicy, list[dict[str, float | None]]]:
    """Run DAgger (or DART); returns the student and one stats dict per iteration (episodes
    flown in it, their success and collision rates, the loss after training, env steps), the
    last one also holding the final fit's loss and time when ``final_gradient_steps`` > 0.

    ``expert`` is the teacher, a :class:`~asyncnav.pilots.Pilot` (anything
    :func:`~asyncnav.pilots.as_pilot` adapts); None: :func:`make_teacher` of ``config``. It is
    reset before it flies. With ``collect_workers`` > 1 it is pickled to each worker: local
    processes, or Ray tasks on the cluster at ``ray_address`` (:func:`asyncnav.workers.run_tasks`;
    ``work_dir`` must then be a folder every node sees).

    With ``work_dir`` a stopped run resumes when called again with the same config and
    directory: the directory keeps the workers' data sets (``collect_workers`` > 1; those
    complete are not flown again) and a checkpoint of the final fit every
    ``checkpoint_every`` steps, from which it continues exactly as if never stopped.
    Single-process collection is flown again (it is deterministic). With workers the
    directory holds the whole data set (about 1.7 kB a sample): delete it once the policy is
    saved."""
    config.validate()
    if checkpoint_every < 1:
        raise ValueError(f"checkpoint_every must be >= 1, got {checkpoint_every}")
    if work_dir is not None:
        claim_work_dir(Path(work_dir), dataclasses.asdict(config))
    teacher = as_pilot(make_teacher(config) if expert is None else expert)
    teacher.reset()
    # torch's thread count is process-wide: the run sets its own and gives the caller's back.
    threads = torch.get_num_threads()
    torch.set_num_threads(config.torch_threads)
    try:
        return _run(config, teacher, log, work_dir, checkpoint_every, ray_address)
    finally:
        torch.set_num_threads(threads)


def _run(
    config: ImitationConfig,
    teacher: Pilot,
    log,
    work_dir: str | Path | None,
    checkpoint_every: int,
    ray_address: str | None = None,
) -> tuple[TEMPolicy, list[dict[str, float | None]]]:
    """:func:`imitate` after its checks, on the run's torch threads."""
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    policy = make_student(config).eval()
    optimizer = torch.optim.AdamW(policy.parameters(), lr=config.learning_rate)
    if config.collect_workers > 1:
        data_dir = None if work_dir is None else Path(work_dir) / "data"
        arrays, history = collect_in_workers(config, teacher, log, data_dir, ray_address)
        for stats in history:
            log_iteration(config, stats, log)
    else:
        arrays, history = _collect_and_fit(config, teacher, policy, optimizer, rng, log)
    if config.final_gradient_steps > 0:
        t0 = time.perf_counter()
        checkpoint = None if work_dir is None else Path(work_dir) / "final_fit.ckpt"
        losses = final_fit(
            policy, optimizer, arrays, config, rng, checkpoint, checkpoint_every, log
        )
        final = history[-1]
        final["final_loss"] = float(np.mean(losses[-200:])) if losses else None
        final["final_train_s"] = time.perf_counter() - t0
        log(
            f"final fit: {config.final_gradient_steps} steps, loss "
            f"{loss_text(final['final_loss'])}, {final['final_train_s']:.0f} s"
        )
    return policy.eval(), history


def _collect_and_fit(
    config: ImitationConfig,
    teacher: Pilot,
    policy: TEMPolicy,
    optimizer: torch.optim.Optimizer,
    rng: np.random.Generator,
    log,
):
    """DAgger or DART in this process: each iteration flies (the student with probability
    1 - ``expert_decay ** i``), adds its samples and fits ``gradient_steps``. Returns the
    whole data set (concatenated; None when no final fit needs it) and the history."""
    rollout = Rollout(config, rng)
    # The student encodes every observation it is given (no once-per-frame cache): its first
    # action of an episode is made on that episode's image, and after a fit on features of its
    # new weights.
    student = LearnedPilot(policy, every_step=True)
    data = Dataset()
    history: list[dict[str, float | None]] = []
    mark = 0  # the data set's size (in add calls) before this iteration
    for it in range(config.iterations):
        t0 = time.perf_counter()
        p_expert = config.expert_decay**it
        outcomes = rollout.run(config.steps_per_iteration, teacher, student, p_expert, data)
        t1 = time.perf_counter()
        # Without per-iteration fitting the student is still untrained: no error (None), no
        # CNN pass, and the whole set is not copied.
        fresh_error, losses = None, []
        if config.gradient_steps > 0:
            # DAgger's on-policy error: the student against the labels of states it has not
            # been trained on yet (this iteration's), before it trains on them.
            fresh = data.arrays(since=mark)
            fresh_error = mode_error(policy, *(fresh[k] for k in FIELDS))
            losses = fit(policy, optimizer, data.arrays(), config.gradient_steps, config, rng)
        mark = data.parts_added()
        stats = iteration_stats(
            config,
            it,
            p_expert,
            outcomes,
            len(data),
            t1 - t0,
            time.perf_counter() - t1,
            losses,
            fresh_error,
        )
        history.append(stats)
        log_iteration(config, stats, log)
    rollout.close()
    arrays = data.arrays() if config.final_gradient_steps > 0 else None
    return arrays, history
