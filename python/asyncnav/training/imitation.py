"""Behaviour cloning of a scripted teacher (DAgger or DART): how the shipped policy is trained.

The paper trains with PPO from scratch with 4000 GPU environments. On two CPU cores PPO from
scratch reached 15-20 % success after 2.7 M steps (54 min, BENCHMARKS.md), so the policy here
imitates a teacher: the privileged :class:`~asyncnav.training.planner.ForestPlanner` (true
world; the default) or the :class:`~asyncnav.training.expert.GapFollower` (the policy's own
observation). DAgger (Ross et al., 2011) labels the states the *student* visits with the
teacher's action, so the student learns to recover from its own mistakes: iteration i flies
with the teacher's action with probability ``expert_decay ** i`` per step and the student's
otherwise, adds every ``keep_every``-th step to the data set, and fits the student's Beta
policy to the labels by maximum likelihood (on each sample or its mirror image). With
``expert_decay=1`` and ``action_noise`` it is DART instead (Laskey et al., 2017): the teacher
always flies, its actions perturbed by noise, and the labels are its clean actions; through the
forest that gave the better students here (BENCHMARKS.md, issue 6). DART data do not depend
on the student, so ``collect_workers`` processes can fly them in parallel and the student is
fitted once at the end (``final_gradient_steps``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import queue
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch

from asyncnav.envs.nav import ForestNavVectorEnv
from asyncnav.models.policy import CNN_CHANNELS, BetaActionHead, TEMPolicy
from asyncnav.training.checkpoint import load_checkpoint, save_checkpoint
from asyncnav.training.config_io import config_from_dict
from asyncnav.training.expert import GapFollower
from asyncnav.training.planner import ForestPlanner
from asyncnav.training.work_dir import claim_work_dir, write_atomically

#: Labels are kept this far inside (-1, 1), where the Beta density is finite.
LABEL_LIMIT = 0.995


@dataclass
class ImitationConfig:
    """One imitation run (DAgger, or DART: see ``action_noise``). ``env`` holds extra ForestNav
    keyword arguments."""

    seed: int = 0
    num_envs: int = 64
    iterations: int = 12
    steps_per_iteration: int = 400
    keep_every: int = 2
    expert_decay: float = 0.5
    gradient_steps: int = 400
    #: Gradient steps of a last fit over the whole data set after the last iteration, the
    #: learning rate decayed from ``learning_rate`` to zero on a cosine (0: none). Under DART
    #: the data do not depend on the student, so this is where most fitting can go.
    final_gradient_steps: int = 0
    batch_size: int = 256
    learning_rate: float = 1e-3
    #: Weight of the squared error between the Beta's mode (the action flown at evaluation)
    #: and the label, added to the negative log-likelihood.
    mode_loss_weight: float = 0.0
    #: Train on each sample or its mirror image (y -> -y) at random: the task is symmetric.
    mirror: bool = True
    #: Noise injection (DART, Laskey et al. 2017): the action flown is the chosen one plus a
    #: per-env noise process whose standard deviation (action units) is spread evenly over
    #: the envs from 0 to ``action_noise``; its step-to-step correlation is
    #: ``noise_correlation`` (0.95 at 100 Hz: about 0.2 s). The labels stay clean, so the
    #: data shows the teacher recovering from the deviations a student makes.
    action_noise: float = 0.0
    noise_correlation: float = 0.95
    timing: str = "ideal"
    #: "planner": the privileged :class:`ForestPlanner` (true world and position);
    #: "gap": the :class:`GapFollower` (the student's own observation).
    teacher: str = "planner"
    #: Keyword arguments of the teacher's class (for example the planner's ``margin``).
    teacher_options: dict[str, Any] | None = None
    #: Timing of a second env that flies in lockstep and whose observation the pilot labels
    #: from (None: the student's env): "ideal" under an "async" student makes the pilot a
    #: privileged teacher that sees the current frame while the student sees the stale one.
    teacher_timing: str | None = None
    #: A policy file whose weights start the student (for example an ideal-timing student).
    init_policy: str | None = None
    use_tem: bool = True
    hidden_dims: tuple[int, ...] = (256, 256)
    cnn_channels: tuple[int, int, int] = CNN_CHANNELS
    #: Frame of the goal offset and velocity the network sees (models.policy.FEATURE_FRAMES).
    feature_frame: str = "heading"
    torch_threads: int = 2
    #: Processes that fly the data in parallel (one core each). Worker k flies its own
    #: ``num_envs`` envs with seed ``seed + k``; the data sets are joined in worker order.
    #: Only for DART with no per-iteration fitting (``expert_decay`` 1, ``gradient_steps``
    #: 0, ``final_gradient_steps`` > 0): then the student never flies and is fitted once every
    #: flight is in. More workers means more data (each flies ``num_envs``), not only speed.
    #: Workers are spawned processes: a script that calls :func:`imitate` with them needs the
    #: ``if __name__ == "__main__":`` guard. At most one worker per core runs at a time (the
    #: others wait their turn). Memory: a worker holds about twice its data while it saves it
    #: (768,000 samples: about 2.4 GB), then the main process the joined copy (the shipped
    #: recipe's 8 x 768,000 samples: about 10.6 GB).
    collect_workers: int = 1
    env: dict[str, Any] | None = None

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ImitationConfig:
        return config_from_dict(cls, data, "imitation")

    def method(self) -> str:
        """The recipe's name: DART when the teacher always flies with noise, else DAgger."""
        return "DART" if self.expert_decay == 1.0 and self.action_noise > 0 else "DAgger"

    def validate(self) -> None:
        rules = {
            "num_envs >= 1": self.num_envs >= 1,
            "iterations >= 1": self.iterations >= 1,
            "steps_per_iteration >= 1": self.steps_per_iteration >= 1,
            "keep_every >= 1": self.keep_every >= 1,
            "0 <= expert_decay <= 1": 0 <= self.expert_decay <= 1,
            "gradient_steps >= 0": self.gradient_steps >= 0,
            "final_gradient_steps >= 0": self.final_gradient_steps >= 0,
            "batch_size >= 1": self.batch_size >= 1,
            "learning_rate > 0": self.learning_rate > 0,
            "mode_loss_weight >= 0": self.mode_loss_weight >= 0,
            "action_noise >= 0": self.action_noise >= 0,
            "0 <= noise_correlation < 1": 0 <= self.noise_correlation < 1,
            "timing in ideal/async/sync": self.timing in ("ideal", "async", "sync"),
            "teacher_timing in None/ideal/async": self.teacher_timing in (None, "ideal", "async"),
            "teacher in planner/gap": self.teacher in ("planner", "gap"),
            "collect_workers >= 1": self.collect_workers >= 1,
            "collect_workers > 1 needs expert_decay 1, gradient_steps 0, final_gradient_steps"
            " > 0": (
                self.collect_workers == 1
                or (
                    self.expert_decay == 1
                    and self.gradient_steps == 0
                    and self.final_gradient_steps > 0
                )
            ),
        }
        bad = [rule for rule, ok in rules.items() if not ok]
        if bad:
            raise ValueError(f"invalid imitation config: {', '.join(bad)}")


_FIELDS = ("image", "state", "aoi", "label")


class _Dataset:
    """Aggregated (image, state, aoi, label) samples; images stored as float16 (ranges <= 10 m
    keep about 3 decimal digits, far finer than the 5 cm the pillars resolve)."""

    def __init__(self):
        self.parts: dict[str, list[np.ndarray]] = {k: [] for k in _FIELDS}

    def add(self, image, state, aoi, label) -> None:
        self.parts["image"].append(image.astype(np.float16))
        self.parts["state"].append(state.astype(np.float32))
        self.parts["aoi"].append(aoi.astype(np.float32))
        self.parts["label"].append(label.astype(np.float32))

    def __len__(self) -> int:
        return sum(len(a) for a in self.parts["state"])

    def parts_added(self) -> int:
        """How many ``add`` calls the data set holds (a mark for :meth:`arrays`)."""
        return len(self.parts["state"])

    def arrays(self, since: int = 0) -> dict[str, torch.Tensor]:
        """The samples of the ``add`` calls from mark ``since`` on, concatenated (a copy)."""
        return {k: torch.from_numpy(np.concatenate(v[since:])) for k, v in self.parts.items()}


#: Sign of each state entry under the mirror y -> -y (ForestNav's layout): p_rel y; the
#: quaternion's x and z (a reflected rotation turns the other way); v y; omega x and z (a
#: pseudo-vector); a_prev y.
MIRROR_STATE_SIGNS = torch.tensor(
    [1, -1, 1, 1, -1, 1, -1, 1, -1, 1, -1, 1, -1, 1, -1, 1, 1], dtype=torch.float32
)
MIRROR_ACTION_SIGNS = torch.tensor([1.0, -1.0, 1.0])


def mirror_samples(image, state, label, flip):
    """The samples where ``flip`` (B,) is True reflected across the x-z plane: image columns
    reversed (azimuth theta -> -theta on the symmetric default grid), state and label signs
    from :data:`MIRROR_STATE_SIGNS` and :data:`MIRROR_ACTION_SIGNS`."""
    f = flip[:, None]
    image = torch.where(f[:, :, None, None], image.flip(-1), image)
    state = torch.where(f, state * MIRROR_STATE_SIGNS, state)
    label = torch.where(f, label * MIRROR_ACTION_SIGNS, label)
    return image, state, label


def beta_mode(dist) -> torch.Tensor:
    """The action (B, 3) in [-1, 1] at the mode of a Beta with alpha, beta > 1."""
    a, b = dist.concentration1, dist.concentration0
    return BetaActionHead.to_action((a - 1) / (a + b - 2))


def behaviour_loss(
    policy: TEMPolicy, image, state, aoi, label, mode_weight: float = 0.0
) -> torch.Tensor:
    """Mean negative log-likelihood of the labels (B, 3) in [-1, 1] under the policy, plus
    ``mode_weight`` times the mean squared error (summed over action dimensions) of its mode."""
    dist, _ = policy(policy.encode(image), state, aoi)
    loss = -BetaActionHead.log_prob(dist, label).mean()
    if mode_weight > 0:
        loss = loss + mode_weight * (beta_mode(dist) - label).pow(2).sum(-1).mean()
    return loss


@torch.no_grad()
def mode_error(policy: TEMPolicy, image, state, aoi, label, batch: int = 4096) -> float:
    """Mean absolute error (per action dimension) of the policy's mode against the labels."""
    errors = []
    for i in range(0, len(label), batch):
        part = slice(i, i + batch)
        dist, _ = policy(policy.encode(image[part].float()), state[part], aoi[part])
        errors.append((beta_mode(dist) - label[part]).abs().mean(-1))
    return float(torch.cat(errors).mean()) if errors else float("nan")


class _Rollout:
    """The envs the data is flown in (the student's, and the teacher's lockstep twin when its
    timing differs) and the per-env DART noise process."""

    def __init__(self, config: ImitationConfig, rng: np.random.Generator):
        self.config, self.rng = config, rng
        self.env = self._make_env(config.timing)
        self.obs, _ = self.env.reset(seed=config.seed)
        self.teacher_env, self.teacher_obs = None, self.obs
        if config.teacher_timing not in (None, config.timing):
            # Same seed, same actions: the same worlds and flights, only the perception differs.
            self.teacher_env = self._make_env(config.teacher_timing)
            self.teacher_obs, _ = self.teacher_env.reset(seed=config.seed)
        self.noise_scale = np.linspace(0.0, config.action_noise, config.num_envs)[:, None]
        self.noise = np.zeros((config.num_envs, 3))

    def _make_env(self, timing: str) -> ForestNavVectorEnv:
        cfg = self.config
        return ForestNavVectorEnv(cfg.num_envs, seed=cfg.seed, timing=timing, **(cfg.env or {}))

    def _student_action(self, policy: TEMPolicy) -> np.ndarray:
        obs = self.obs
        with torch.no_grad():
            z = policy.encode(torch.from_numpy(obs["image"]))
            action, _, _ = policy.act(
                z,
                torch.from_numpy(obs["state"]),
                torch.from_numpy(obs["aoi"][:, 0]),
                deterministic=True,
            )
        return action.numpy()

    def run(
        self, steps: int, expert, policy: TEMPolicy | None, p_expert: float, data: _Dataset
    ) -> np.ndarray:
        """Fly ``steps`` batch steps (the teacher's action with probability ``p_expert`` per
        env and step, the student's otherwise, plus the noise), labelling every
        ``keep_every``-th into ``data``; returns the count of episodes per outcome code.
        ``policy`` may be None when ``p_expert`` is 1 (the student never flies)."""
        cfg, rng = self.config, self.rng
        rho = cfg.noise_correlation
        outcomes = np.zeros(5, dtype=np.int64)
        for step in range(steps):
            label = expert.act_in(self.teacher_env or self.env, self.teacher_obs)
            action = label
            if p_expert < 1.0:
                use_expert = rng.random(cfg.num_envs) < p_expert
                action = np.where(use_expert[:, None], label, self._student_action(policy))
            if cfg.action_noise > 0:
                shock = rng.standard_normal(self.noise.shape)
                self.noise = rho * self.noise + np.sqrt(1 - rho**2) * self.noise_scale * shock
                action = np.clip(action + self.noise, -1.0, 1.0).astype(np.float32)
            if step % cfg.keep_every == 0:
                obs = self.obs
                data.add(
                    obs["image"],
                    obs["state"],
                    obs["aoi"][:, 0],
                    np.clip(label, -LABEL_LIMIT, LABEL_LIMIT),
                )
            self.obs, _, term, trunc, info = self.env.step(action)
            if self.teacher_env is None:
                self.teacher_obs = self.obs
            else:
                self.teacher_obs, _, t_term, _, t_info = self.teacher_env.step(action)
                if not (
                    np.array_equal(term, t_term)
                    and np.allclose(info["position"], t_info["position"], atol=1e-4)
                ):
                    raise RuntimeError("the teacher's env left the student's lockstep")
            ended = term | trunc
            np.add.at(outcomes, info["outcome"][ended], 1)
        return outcomes

    def close(self) -> None:
        self.env.close()
        if self.teacher_env is not None:
            self.teacher_env.close()


def fit(
    policy: TEMPolicy,
    optimizer: torch.optim.Optimizer,
    arrays: dict[str, torch.Tensor],
    steps: int,
    config: ImitationConfig,
    rng: np.random.Generator,
    scheduler: torch.optim.lr_scheduler.LRScheduler | None = None,
) -> list[float]:
    """``steps`` minibatch steps of :func:`behaviour_loss` on samples drawn with replacement
    from ``arrays`` (mirrored at random with ``config.mirror``); non-finite losses are
    skipped. Returns the losses of the steps taken."""
    n = len(arrays["state"])
    policy.train()
    losses = []
    for _ in range(steps):
        idx = torch.from_numpy(rng.integers(0, n, size=min(config.batch_size, n)))
        image, state, label = (
            arrays["image"][idx].float(),
            arrays["state"][idx],
            arrays["label"][idx],
        )
        if config.mirror:
            flip = torch.from_numpy(rng.random(len(idx)) < 0.5)
            image, state, label = mirror_samples(image, state, label, flip)
        loss = behaviour_loss(
            policy, image, state, arrays["aoi"][idx], label, config.mode_loss_weight
        )
        if torch.isfinite(loss):
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), 5.0)
            optimizer.step()
            losses.append(float(loss.detach()))
        if scheduler is not None:
            scheduler.step()
    policy.eval()
    return losses


def make_student(config: ImitationConfig) -> TEMPolicy:
    """The untrained student of ``config`` (or the weights of ``config.init_policy``)."""
    policy = TEMPolicy(
        use_tem=config.use_tem,
        hidden_dims=tuple(config.hidden_dims),
        cnn_channels=tuple(config.cnn_channels),
        feature_frame=config.feature_frame,
    )
    if config.init_policy:
        from asyncnav.training.policy_io import load_weights_into

        load_weights_into(policy, config.init_policy)
    return policy


def _loss_text(value: float | None) -> str:
    """A loss or error for the log: three decimals, or "-" where none was computed."""
    return "-" if value is None else f"{value:.3f}"


def make_teacher(config: ImitationConfig) -> GapFollower | ForestPlanner:
    """The teacher ``config.teacher`` names, with ``config.teacher_options``."""
    teacher_class = ForestPlanner if config.teacher == "planner" else GapFollower
    return teacher_class(**(config.teacher_options or {}))


def _iteration_stats(
    config: ImitationConfig,
    it: int,
    p_expert: float,
    outcomes: np.ndarray,
    samples: int,
    rollout_s: float,
    train_s: float,
    losses: list[float],
    fresh_error: float | None,
) -> dict[str, float | None]:
    """One history entry: iteration ``it``'s episodes by outcome code, its fit, its cost."""
    episodes = int(outcomes[1:].sum())
    return {
        "iteration": it,
        "p_expert": p_expert,
        "episodes": episodes,
        "success_rate": outcomes[1] / max(episodes, 1),
        "collision_rate": outcomes[2] / max(episodes, 1),
        # None (null in the history file) when the iteration took no gradient steps.
        "loss": float(np.mean(losses[-50:])) if losses else None,
        "fresh_mode_error": fresh_error,
        "samples": samples,
        "env_steps": (it + 1)
        * config.num_envs
        * config.collect_workers
        * config.steps_per_iteration,
        "rollout_s": rollout_s,
        "train_s": train_s,
    }


def _log_iteration(config: ImitationConfig, stats: dict[str, float | None], log) -> None:
    log(
        f"{config.method()} {stats['iteration']}: p_expert {stats['p_expert']:.3f}, "
        f"{stats['episodes']} episodes, success {stats['success_rate']:.2f}, collisions "
        f"{stats['collision_rate']:.2f}, loss {_loss_text(stats['loss'])}, mode error on new "
        f"states {_loss_text(stats['fresh_mode_error'])}, {stats['samples']} samples, "
        f"{stats['rollout_s']:.0f}+{stats['train_s']:.0f} s"
    )


def _collect_worker(
    config: ImitationConfig, expert, worker: int, out_dir: str, progress, stop
) -> list | None:
    """Worker ``worker`` of :func:`_collect_in_workers` (in its own process): flies every
    iteration with the teacher, saves its data set as ``{worker}_{field}.npy`` in
    ``out_dir`` and returns, per iteration, the outcome counts and the seconds it took; or
    returns None, having saved nothing, once ``stop`` (an Event) is set by another worker's
    failure."""
    torch.set_num_threads(1)
    rng = np.random.default_rng(config.seed)
    rollout = _Rollout(config, rng)
    data = _Dataset()
    runs = []
    try:
        for it in range(config.iterations):
            if stop.is_set():
                return None
            t0 = time.perf_counter()
            outcomes = rollout.run(config.steps_per_iteration, expert, None, 1.0, data)
            runs.append((outcomes, time.perf_counter() - t0))
            progress.put(f"worker {worker}: iteration {it} flown in {runs[-1][1]:.0f} s")
    finally:
        rollout.close()
    for key in _FIELDS:  # one field at a time, its parts freed once saved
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
    """Whether a future of :func:`_collect_in_workers` ended in an exception."""
    return job.done() and not job.cancelled() and job.exception() is not None


def _collect_in_workers(config: ImitationConfig, expert, log, data_dir: str | Path | None = None):
    """DART data flown by ``config.collect_workers`` workers (worker k: seed + k), at most
    one process per core at a time; returns the joined data set (worker order) and one
    history entry per iteration, its episodes summed over the workers and its time the
    slowest worker's.

    The workers save into ``data_dir`` (a temporary directory when None). Workers whose
    data sets ``data_dir`` already holds complete are not flown again.

    The first worker to fail stops the rest (those running end after their current
    iteration, those waiting never start) and its exception is raised here.
    """
    import contextlib
    import multiprocessing
    import tempfile
    from concurrent.futures import ProcessPoolExecutor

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
                    _collect_worker,
                    dataclasses.replace(config, seed=config.seed + k, collect_workers=1),
                    expert,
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
            for key in _FIELDS
        }
    per_iteration = len(arrays["state"]) // config.iterations
    history = []
    for it in range(config.iterations):
        outcomes = sum(worker_runs[it][0] for worker_runs in runs)
        seconds = max(worker_runs[it][1] for worker_runs in runs)
        history.append(
            _iteration_stats(
                config, it, 1.0, outcomes, per_iteration * (it + 1), seconds, 0.0, [], None
            )
        )
    return arrays, history


def imitate(
    config: ImitationConfig,
    expert: GapFollower | ForestPlanner | None = None,
    *,
    log=print,
    work_dir: str | Path | None = None,
    checkpoint_every: int = 5000,
) -> tuple[TEMPolicy, list[dict[str, float | None]]]:
    """Run DAgger (or DART); returns the student and one stats dict per iteration (episodes
    flown in it, their success and collision rates, the loss after training, env steps), the
    last one also holding the final fit's loss and time when ``final_gradient_steps`` > 0.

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
    if expert is None:
        expert = make_teacher(config)
    torch.set_num_threads(config.torch_threads)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    policy = make_student(config).eval()
    optimizer = torch.optim.AdamW(policy.parameters(), lr=config.learning_rate)
    if config.collect_workers > 1:
        data_dir = None if work_dir is None else Path(work_dir) / "data"
        arrays, history = _collect_in_workers(config, expert, log, data_dir)
        for stats in history:
            _log_iteration(config, stats, log)
    else:
        arrays, history = _collect_and_fit(config, expert, policy, optimizer, rng, log)
    if config.final_gradient_steps > 0:
        t0 = time.perf_counter()
        checkpoint = None if work_dir is None else Path(work_dir) / "final_fit.ckpt"
        losses = _final_fit(
            policy, optimizer, arrays, config, rng, checkpoint, checkpoint_every, log
        )
        final = history[-1]
        final["final_loss"] = float(np.mean(losses[-200:])) if losses else None
        final["final_train_s"] = time.perf_counter() - t0
        log(
            f"final fit: {config.final_gradient_steps} steps, loss "
            f"{_loss_text(final['final_loss'])}, {final['final_train_s']:.0f} s"
        )
    return policy.eval(), history


def _final_fit(policy, optimizer, arrays, config, rng, checkpoint, every, log) -> list[float]:
    """The last fit over everything, its learning rate decayed to zero on a cosine; with a
    ``checkpoint`` path it runs in chunks of ``every`` steps, saving model, optimiser,
    scheduler and sampler state after each, and first continues from the checkpoint there.
    Returns the losses of all the steps taken (those before a resume included)."""
    steps = config.final_gradient_steps
    scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=steps)
    done, losses = 0, []
    if checkpoint is not None and checkpoint.is_file():
        state = load_checkpoint(checkpoint)
        policy.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        scheduler.load_state_dict(state["scheduler"])
        rng.bit_generator.state = state["rng"]
        done, losses = int(state["done"]), list(state["losses"])
        log(f"final fit: resumed at step {done} of {steps}")
    chunk = steps if checkpoint is None else every
    while done < steps:
        n = min(chunk, steps - done)
        losses += fit(policy, optimizer, arrays, n, config, rng, scheduler)
        done += n
        if checkpoint is not None:
            state = {
                "model": policy.state_dict(),
                "optimizer": optimizer.state_dict(),
                "scheduler": scheduler.state_dict(),
                "rng": rng.bit_generator.state,
                "done": done,
                "losses": losses,
            }
            save_checkpoint(checkpoint, state)
            recent = float(np.mean(losses[-200:])) if losses else None
            log(f"final fit: {done} of {steps} steps, loss {_loss_text(recent)}")
    return losses


def _collect_and_fit(config, expert, policy, optimizer, rng, log):
    """DAgger or DART in this process: each iteration flies (the student with probability
    1 - ``expert_decay ** i``), adds its samples and fits ``gradient_steps``. Returns the
    whole data set (concatenated; None when no final fit needs it) and the history."""
    rollout = _Rollout(config, rng)
    data = _Dataset()
    history: list[dict[str, float | None]] = []
    mark = 0  # the data set's size (in add calls) before this iteration
    for it in range(config.iterations):
        t0 = time.perf_counter()
        p_expert = config.expert_decay**it
        outcomes = rollout.run(config.steps_per_iteration, expert, policy, p_expert, data)
        t1 = time.perf_counter()
        # Without per-iteration fitting the student is still untrained: no error (None), no
        # CNN pass, and the whole set is not copied.
        fresh_error, losses = None, []
        if config.gradient_steps > 0:
            # DAgger's on-policy error: the student against the labels of states it has not
            # been trained on yet (this iteration's), before it trains on them.
            fresh = data.arrays(since=mark)
            fresh_error = mode_error(policy, *(fresh[k] for k in _FIELDS))
            losses = fit(policy, optimizer, data.arrays(), config.gradient_steps, config, rng)
        mark = data.parts_added()
        stats = _iteration_stats(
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
        _log_iteration(config, stats, log)
    rollout.close()
    arrays = data.arrays() if config.final_gradient_steps > 0 else None
    return arrays, history
