"""PPO training with the paper's two-stage curriculum (Section III-E), resumable.

Stage I trains with ideal perception (a new image every control step, AoI = 0) until it
converges (its success rate over recent episodes reaches ``stage1_success`` or its step budget
runs out); stage II continues the same network with asynchronous 10 Hz perception. A config's
``stages`` (:class:`Stage`) replaces the two with any sequence of timings, rates, budgets and
switch rules: the sync baseline alone, one stage of ideal timing, or three stages. Every
``checkpoint_every`` updates an atomic checkpoint holds the model, optimiser, value normaliser,
curriculum stage, step counters, RNG states and the simulator's state (the episodes in flight);
``resume`` continues from it exactly, as if the run had not stopped. Under torchrun each rank
trains on its own envs with gradients averaged over ranks (:mod:`asyncnav.learning.distributed`).
"""

from __future__ import annotations

import copy
import importlib.util
import json
import os
import time
from collections import deque
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import torch

import asyncnav
from asyncnav.checkpoint import load_checkpoint, save_checkpoint
from asyncnav.envs.nav import ForestNavVectorEnv, control_ticks_per_step
from asyncnav.learning import distributed
from asyncnav.learning.config_files import config_from_dict, read_config_file, training_env
from asyncnav.learning.ppo import PPOConfig, PPOLearner
from asyncnav.learning.rollout import EpisodeLog, RolloutCollector
from asyncnav.models.policy import CNN_CHANNELS, TEMPolicy
from asyncnav.spec import NAV_DEFAULTS, REWARD_TERM_NAMES
from asyncnav.tem import TEM_FREQUENCY, is_frequency

#: The update statistics that average over the episodes that ended in its rollout.
EPISODE_STATS = frozenset(
    ("collision_rate", "limit_rate", "timeout_rate", "mean_return", "mean_speed", "mean_aoi")
)
#: Config fields a resume may change: where and how fast it runs, and the stages' budgets
#: (a run trained on for longer), not what it trains.
RESUME_MAY_CHANGE = frozenset(
    ("out_dir", "device", "torch_threads", "sim_threads", "stage1_env_steps", "stage2_env_steps")
)

#: The paper's curriculum: stage I synchronous with ideal perception, stage II asynchronous.
STAGES = ("ideal", "async")
TIMINGS = ("ideal", "async", "sync")


@dataclass(frozen=True)
class Stage:
    """One stage of a curriculum: ``env_steps`` env steps (its budget, in 100 Hz control
    ticks: a sync decision at 10 Hz counts 10) with ``timing``
    (:data:`TIMINGS`; sync flies one decision per frame) at ``perception_hz`` (Hz; ideal
    perceives every control step whatever it says). With ``success`` the stage also ends once
    the success rate over its last ``window`` episodes reaches it; the last stage always
    flies its whole budget. ``env`` holds ForestNav keywords of this stage alone, over the
    config's ``env`` (for example ``{"lidar": "grid"}``: a cheaper sensor for a stage whose
    perception is ideal)."""

    timing: str
    env_steps: int
    perception_hz: float = float(NAV_DEFAULTS["perception_hz"])
    success: float | None = None
    window: int = 200
    env: dict[str, Any] = field(default_factory=dict)
    #: False: a network with a TEM is shown the code of AoI 0 in this stage whatever the
    #: frame's age (None or True: the true AoI). A network without a TEM cannot take True.
    use_tem: bool | None = None
    #: PPO minibatches per epoch in this stage (None: the PPO config's). With ideal timing
    #: every sample is a frame, and the CNN's activations of a minibatch of 4,096 frames
    #: overflow the caches: 64 minibatches of 65,536 samples ran stage I 1.9x faster than 16.
    minibatches: int | None = None

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Stage:
        return config_from_dict(cls, data, "curriculum stage")

    def problems(self) -> list[str]:
        """The rules this stage breaks, in words (none: an empty list)."""
        rules = {
            f"timing one of {'/'.join(TIMINGS)}": self.timing in TIMINGS,
            "env_steps >= 0": self.env_steps >= 0,
            "perception_hz > 0": self.perception_hz > 0,
            "0 < success <= 1": self.success is None or 0 < self.success <= 1,
            "window >= 1": self.window >= 1,
            "minibatches >= 1": self.minibatches is None or self.minibatches >= 1,
            "env sets neither timing nor perception_hz (the stage's own fields)": not (
                {"timing", "perception_hz"} & set(self.env)
            ),
        }
        return [rule for rule, ok in rules.items() if not ok]


class SuccessWindow:
    """The success rate over a stage's last ``window`` episodes, kept as the (successes,
    episodes) count of each update. An update's episodes are counted, not ordered, so where
    the window begins inside an update it takes that update's share pro rata: appending an
    update's successes before its failures would leave the window's oldest end all failures."""

    def __init__(self, window: int, counts: list[tuple[int, int]] | None = None):
        self.window = int(window)
        self.counts: deque[tuple[int, int]] = deque()
        for success, ended in counts or []:
            self.add(success, ended)

    def add(self, success: int, ended: int) -> None:
        """Count an update's ``ended`` episodes, ``success`` of them successes."""
        if ended:
            self.counts.append((int(success), int(ended)))
        # Drop the oldest updates the window no longer reaches.
        while self.counts and self.episodes - self.counts[0][1] >= self.window:
            self.counts.popleft()

    @property
    def episodes(self) -> int:
        return sum(ended for _, ended in self.counts)

    @property
    def full(self) -> bool:
        """Whether ``window`` episodes have ended."""
        return self.episodes >= self.window

    @property
    def rate(self) -> float:
        """Successes over the last ``window`` episodes (fewer before it is full; 0 with none)."""
        total = self.episodes
        if total == 0:
            return 0.0
        surplus = max(total - self.window, 0)  # episodes of the oldest update left out
        oldest_success, oldest_ended = self.counts[0]
        successes = sum(success for success, _ in self.counts)
        successes -= oldest_success * surplus / oldest_ended
        return successes / (total - surplus)

    def state(self) -> list[list[int]]:
        return [list(c) for c in self.counts]

    @classmethod
    def from_state(cls, window: int, state: list) -> SuccessWindow:
        """The window of :meth:`state`; a list of 0/1 outcomes (a checkpoint written before
        the counts) becomes one update's count."""
        if state and not isinstance(state[0], list | tuple):
            return cls(window, [(sum(state), len(state))])
        return cls(window, [tuple(c) for c in state])


def require_tensorboard(who: str) -> None:
    """ImportError naming the install command unless TensorBoard (which ``who``, the code
    that writes training logs, needs) is installed."""
    if importlib.util.find_spec("tensorboard") is None:
        raise ImportError(
            f"{who} writes TensorBoard logs, which need the tensorboard package; install it "
            "with: pip install 'asyncnav[train]'"
        )


@dataclass
class TrainConfig:
    """Everything a run needs; ``env`` holds extra ForestNav keyword arguments."""

    out_dir: str = "runs/default"
    seed: int = 0
    num_envs: int = 64
    rollout_steps: int = 64
    stage1_env_steps: int = 3_000_000
    stage2_env_steps: int = 3_000_000
    #: Stage I ends early once the success rate over the last 200 episodes reaches this.
    stage1_success: float = 0.9
    #: Perception rate of stage II (Hz); the env's default, 10 Hz as in the paper.
    perception_hz: float = float(NAV_DEFAULTS["perception_hz"])
    #: The timing of stage I and of stage II (:data:`TIMINGS`): the paper's curriculum by
    #: default; ("ideal", "ideal") trains its Ideal Case, ("sync", "sync") its Baseline.
    stage_timings: tuple[str, str] = STAGES
    use_tem: bool = True
    #: The TEM code's phase rate, rad/s (asyncnav.tem; the paper's 1).
    tem_frequency: float = TEM_FREQUENCY
    hidden_dims: tuple[int, ...] = (256, 256)
    cnn_channels: tuple[int, int, int] = CNN_CHANNELS
    #: Frame of the goal offset and velocity the network sees (models.policy.FEATURE_FRAMES).
    feature_frame: str = "heading"
    #: Threads of the learner's torch ops (None: this process's share of the cores) and of
    #: the simulator's Rust pool (None: the pool as it is, one thread per core by default).
    torch_threads: int | None = None
    sim_threads: int | None = None
    #: The learner's device: "cpu", "cuda" (or "cuda:K") or "auto" (CUDA where there is one).
    #: The simulator always runs on CPU threads.
    device: str = "cpu"
    checkpoint_every: int = 10
    #: A policy file (for example from ``asyncnav imitate``) whose weights start the run.
    init_policy: str | None = None
    #: PPO updates at the start that train only the critic, so that a warm-started actor is
    #: not steered by a critic that has not yet seen its returns.
    critic_warmup_updates: int = 0
    env: dict[str, Any] = field(default_factory=dict)
    ppo: dict[str, Any] = field(default_factory=dict)
    #: The curriculum as a list of :class:`Stage` fields (dicts), e.g. ``[{"timing": "sync",
    #: "env_steps": 6000000}]`` for the sync baseline alone. When given it replaces the two
    #: stages that stage1_env_steps, stage2_env_steps, stage_timings, stage1_success and
    #: perception_hz describe.
    stages: list[dict[str, Any]] | None = None

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        return config_from_dict(cls, data, "training")

    def curriculum(self) -> list[Stage]:
        """The stages this config trains, in order."""
        if self.stages is not None:
            return [Stage.from_dict(dict(stage)) for stage in self.stages]
        first, second = self.stage_timings
        return [
            Stage(first, self.stage1_env_steps, self.perception_hz, success=self.stage1_success),
            Stage(second, self.stage2_env_steps, self.perception_hz),
        ]

    def with_budgets(self, first: int | None, second: int | None) -> TrainConfig:
        """This config with the env-step budgets of its first and second stages replaced
        where given (None keeps one); ValueError for a stage the curriculum does not have."""
        if self.stages is None:
            budgets = {"stage1_env_steps": first, "stage2_env_steps": second}
            return replace(self, **{k: v for k, v in budgets.items() if v is not None})
        stages = [dict(stage) for stage in self.stages]
        for k, steps in enumerate((first, second)):
            if steps is None:
                continue
            if k >= len(stages):
                raise ValueError(f"stage {k + 1}'s budget given, but the curriculum has one stage")
            stages[k]["env_steps"] = steps
        return replace(self, stages=stages)

    @classmethod
    def from_file(cls, path: str | Path) -> TrainConfig:
        """Read a JSON or TOML file of TrainConfig fields."""
        return cls.from_dict(read_config_file(path))

    def validate(self) -> None:
        rules = {
            "num_envs >= 1": self.num_envs >= 1,
            "rollout_steps >= 2": self.rollout_steps >= 2,
            "stage1_env_steps >= 0": self.stage1_env_steps >= 0,
            "stage2_env_steps >= 0": self.stage2_env_steps >= 0,
            "0 < stage1_success <= 1": 0 < self.stage1_success <= 1,
            "perception_hz > 0": self.perception_hz > 0,
            "torch_threads >= 1": self.torch_threads is None or self.torch_threads >= 1,
            "sim_threads >= 1": self.sim_threads is None or self.sim_threads >= 1,
            "tem_frequency finite and > 0": is_frequency(self.tem_frequency),
            "device cpu, cuda[:K] or auto": self.device in ("cpu", "auto")
            or self.device.split(":")[0] == "cuda",
            "checkpoint_every >= 1": self.checkpoint_every >= 1,
            "critic_warmup_updates >= 0": self.critic_warmup_updates >= 0,
            "stage_timings: two of ideal/async/sync": len(self.stage_timings) == 2
            and all(t in TIMINGS for t in self.stage_timings),
        }
        bad = [rule for rule, ok in rules.items() if not ok]
        if self.stages is not None and not self.stages:
            bad.append("stages: at least one")
        for k, stage in enumerate(self.curriculum() if self.stages else []):
            bad += [f"stage {k}: {rule}" for rule in stage.problems()]
            if stage.use_tem and not self.use_tem:
                bad.append(f"stage {k}: use_tem true needs a network with a TEM (use_tem)")
        if bad:
            raise ValueError(f"invalid training config: {', '.join(bad)}")
        staged = sorted({"timing", "perception_hz"} & set(self.env or {}))
        if staged:
            raise ValueError(
                f"invalid training config: env sets {', '.join(staged)}, which the curriculum "
                'sets per stage: use stage_timings (e.g. ["sync", "sync"] for the sync '
                "baseline) and perception_hz instead"
            )
        PPOConfig(**self.ppo)


def resume_changes(saved: dict[str, Any], config: dict[str, Any]) -> list[str]:
    """The fields (sorted) where ``config`` (a TrainConfig as a dict) trains otherwise than
    the ``saved`` run's config: those the saved one holds but :data:`RESUME_MAY_CHANGE`, each
    stage's ``env_steps`` left out, compared as JSON reads them (a tuple and a list of the
    same values are the same)."""

    def plain(key: str, value: Any) -> Any:
        if key == "stages" and value:
            value = [{k: v for k, v in stage.items() if k != "env_steps"} for stage in value]
        return json.loads(json.dumps(value, default=str))

    keys = set(saved) - RESUME_MAY_CHANGE
    return sorted(k for k in keys if plain(k, saved[k]) != plain(k, config.get(k)))


def resolve_device(name: str, local_rank: int = 0) -> torch.device:
    """The device a config's ``device`` names; "cuda" without an index is the GPU of this
    process's ``local_rank`` (each torchrun rank its own). ValueError where CUDA is asked for
    and absent."""
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {name!r}: torch sees no CUDA device here; use cpu or auto")
    if device.type == "cuda" and device.index is None:
        device = torch.device("cuda", local_rank % torch.cuda.device_count())
    return device


def share_of_cores(ranks: distributed.Ranks) -> int:
    """This process's share of the cores it may run on: all of them in one process, 1/K of
    them for each of K processes on one machine (at least one)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    local = int(os.environ.get("LOCAL_WORLD_SIZE", str(ranks.world_size)))
    return max(1, cores // max(local, 1))


class Trainer:
    """Runs the curriculum (:meth:`TrainConfig.curriculum`); :meth:`run` trains until the
    last stage's budget is spent."""

    def __init__(self, config: TrainConfig, *, resume: bool = False, log: bool = True):
        config.validate()
        if log:
            require_tensorboard("Trainer(log=True)")  # before any work: fail at once
        self.config = config
        self.out = Path(config.out_dir)
        self.device = resolve_device(config.device, distributed.launched_ranks().local_rank)
        self.ranks = distributed.init_ranks(self.device)
        if self.ranks.main:
            self.out.mkdir(parents=True, exist_ok=True)
        torch.set_num_threads(config.torch_threads or share_of_cores(self.ranks))
        # One process keeps the simulator's pool as it is (a thread per core); ranks sharing
        # a machine split its cores, as two threads per rank on two cores oversubscribe them.
        if config.sim_threads or self.ranks.parallel:
            asyncnav.set_num_threads(config.sim_threads or share_of_cores(self.ranks))
        torch.manual_seed(config.seed)
        # On its device from the start: the optimiser, a restored state and the anchor follow it.
        self.policy = TEMPolicy(
            use_tem=config.use_tem,
            tem_frequency=config.tem_frequency,
            hidden_dims=tuple(config.hidden_dims),
            cnn_channels=tuple(config.cnn_channels),
            feature_frame=config.feature_frame,
        ).to(self.device)
        # Each rank samples its own actions: the global stream drives the Beta's sampling.
        torch.manual_seed(self.rank_seed + 1)
        ppo = PPOConfig(**config.ppo)
        self.learner = PPOLearner(
            self.policy, ppo, anchor=self._anchor() if ppo.anchor_kl else None
        )
        self.stages = config.curriculum()
        self.stage = 0
        self.stage_steps = [0] * len(self.stages)
        self.updates = 0
        self.recent = SuccessWindow(self.stages[0].window)
        #: Wall seconds of the updates made so far, over every sitting of the run.
        self.train_seconds = 0.0
        self.generator = torch.Generator().manual_seed(config.seed)
        saved = self._restore(self.checkpoint_path) if resume else None
        if not resume and config.init_policy:
            self._initialise_from(config.init_policy)
        distributed.broadcast_parameters(self.policy)
        self.collector = self._collector()
        if saved is not None:
            # The episodes the saving run was flying go on: a resumed run is the unbroken one.
            self.collector.restore(saved["collector"])
        self.writer = None
        if log and self.ranks.main:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(self.out / "tb"))
        if self.ranks.main and saved is None:
            # The run's record (training_curve.py reads it); a resume trains the same config.
            (self.out / "config.json").write_text(json.dumps(asdict(config), indent=2))

    @property
    def rank_seed(self) -> int:
        """The seed of this rank's envs and sampling (the config's on rank 0)."""
        return self.config.seed + distributed.RANK_SEED_STRIDE * self.ranks.rank

    @property
    def checkpoint_path(self) -> Path:
        """This rank's checkpoint: ``checkpoint.pt`` on rank 0, ``checkpoint.rankR.pt`` else."""
        name = "checkpoint.pt" if self.ranks.main else f"checkpoint.rank{self.ranks.rank}.pt"
        return self.out / name

    def _collector(self) -> RolloutCollector:
        cfg, stage = self.config, self.stages[self.stage]
        env = ForestNavVectorEnv(
            cfg.num_envs,
            seed=self.rank_seed + 1000 * self.stage,
            timing=stage.timing,
            perception_hz=stage.perception_hz,
            **training_env({**cfg.env, **stage.env}),
        )
        # A stage's rollouts start from a reset of their own seed (a resume then restores
        # the saved episodes over it).
        return RolloutCollector(
            env,
            self.policy,
            seed=self.rank_seed + self.updates + 1000 * self.stage,
            show_aoi=stage.use_tem is not False,
        )

    def state(self) -> dict[str, Any]:
        return {
            "model": self.policy.state_dict(),
            "optimizer": self.learner.optimizer.state_dict(),
            "value_normalizer": self.learner.value_normalizer.state_dict(),
            "stage": self.stage,
            "stage_steps": list(self.stage_steps),
            "updates": self.updates,
            "recent": self.recent.state(),
            "train_seconds": self.train_seconds,
            "cuda_rng": torch.cuda.get_rng_state(self.device)
            if self.device.type == "cuda"
            else None,
            "torch_rng": torch.get_rng_state(),
            "generator": self.generator.get_state(),
            "config": asdict(self.config),
            "world_size": self.ranks.world_size,
            "collector": self.collector.snapshot(),
        }

    def _restore(self, path: Path) -> dict[str, Any]:
        """Load the learner's and the curriculum's state from ``path``; returns the whole
        checkpoint (its collector's state goes back once the collector is built)."""
        s = load_checkpoint(path)
        if "collector" not in s:
            raise ValueError(
                f"{path} holds no env state (an older checkpoint): a resume could not fly on "
                "the episodes it was flying; start the run again"
            )
        changed = resume_changes(s.get("config") or {}, asdict(self.config))
        if changed:
            raise ValueError(
                f"{path} was saved by a run of another config ({', '.join(changed)} differ): "
                "resume with the config it was started with"
            )
        if s.get("world_size", 1) != self.ranks.world_size:
            raise ValueError(
                f"{path} holds a run of {s.get('world_size', 1)} processes; this one has "
                f"{self.ranks.world_size}: resume with as many as it was started with"
            )
        self.policy.load_state_dict(s["model"])
        self.learner.optimizer.load_state_dict(s["optimizer"])
        self.learner.value_normalizer.load_state_dict(s["value_normalizer"])
        if len(s["stage_steps"]) != len(self.stages):
            raise ValueError(
                f"{path} holds a run of {len(s['stage_steps'])} curriculum stages; this config "
                f"has {len(self.stages)}"
            )
        self.stage, self.stage_steps, self.updates = (
            s["stage"],
            list(s["stage_steps"]),
            s["updates"],
        )
        self.recent = SuccessWindow.from_state(self.stages[self.stage].window, s["recent"])
        self.train_seconds = float(s.get("train_seconds", 0.0))
        torch.set_rng_state(s["torch_rng"])
        if self.device.type == "cuda" and s.get("cuda_rng") is not None:
            # A GPU learner samples its actions from the device's generator.
            torch.cuda.set_rng_state(s["cuda_rng"], self.device)
        if not distributed.same_everywhere(self.updates):
            raise ValueError(
                f"the ranks' checkpoints hold different updates (this rank's, {path}: "
                f"{self.updates}): the run stopped between their saves; resume from a "
                "consistent set (the ranks save together every checkpoint_every updates)"
            )
        self.generator.set_state(s["generator"])
        return s

    def _anchor(self) -> TEMPolicy:
        """The policy of ``init_policy``, the KL term's anchor (resumed or not)."""
        if not self.config.init_policy:
            raise ValueError("ppo.anchor_kl > 0 anchors to init_policy; the config has none")
        from asyncnav.models.io import load_weights_into

        anchor = copy.deepcopy(self.policy)
        load_weights_into(anchor, self.config.init_policy)
        return anchor

    def _initialise_from(self, path: str) -> None:
        from asyncnav.models.io import load_weights_into

        load_weights_into(self.policy, path)
        self.policy.train()

    @property
    def ticks_per_step(self) -> int:
        """Control ticks one env step of the current stage spans (10 for a sync decision at
        10 Hz, else 1): budgets and env-steps/s count control ticks, as imitation and
        refinement do, so that the timings' budgets compare."""
        cfg, stage = self.config, self.stages[self.stage]
        return control_ticks_per_step(
            {**cfg.env, **stage.env, "timing": stage.timing, "perception_hz": stage.perception_hz}
        )

    def budget(self, stage: int) -> int:
        return self.stages[stage].env_steps

    @property
    def last(self) -> int:
        """Index of the last stage."""
        return len(self.stages) - 1

    def done(self) -> bool:
        return self.stage == self.last and self.stage_steps[self.last] >= self.budget(self.last)

    def update_once(self) -> dict[str, float]:
        """One rollout and one PPO update; advances the curriculum when stage I converges."""
        cfg, ppo = self.config, self.learner.config
        while self.stage < self.last and self.stage_steps[self.stage] >= self.budget(self.stage):
            self._advance()  # a budget of 0 (or one spent before a resume): skip the stage
        t0 = time.perf_counter()
        sim0, pol0 = self.collector.sim_seconds, self.collector.policy_seconds
        batch, episodes = self.collector.collect(
            cfg.rollout_steps, self.learner.value_normalizer, ppo.gamma, ppo.gae_lambda
        )
        t1 = time.perf_counter()
        critic_only = self.updates < cfg.critic_warmup_updates
        stats = self.learner.update(
            batch,
            generator=self.generator,
            critic_only=critic_only,
            minibatches=self.stages[self.stage].minibatches,
        )
        t2 = time.perf_counter()
        steps = cfg.rollout_steps * cfg.num_envs * self.ranks.world_size * self.ticks_per_step
        self.stage_steps[self.stage] += steps
        self.updates += 1
        self.train_seconds += t2 - t0
        # Every rank's episodes, so that every rank sees the same success window and switches
        # stage at the same update.
        episodes = EpisodeLog.from_list(distributed.summed(episodes.as_list()))
        success, ended = episodes.success, episodes.episodes
        self.recent.add(success, ended)
        sim = self.collector.sim_seconds - sim0
        stats.update(
            stage=self.stage,
            env_steps=sum(self.stage_steps),
            success_rate=self.recent.rate,
            episodes=ended,
            collision_rate=episodes.collision / max(ended, 1),
            limit_rate=episodes.limit / max(ended, 1),
            timeout_rate=episodes.timeout / max(ended, 1),
            mean_return=episodes.return_sum / max(ended, 1),
            mean_speed=episodes.speed_sum / max(ended, 1),
            mean_aoi=episodes.aoi_sum / max(ended, 1),
            env_steps_per_s=steps / (t2 - t0),
            sim_fraction=sim / (t2 - t0),
            policy_fraction=(self.collector.policy_seconds - pol0) / (t2 - t0),
            update_fraction=(t2 - t1) / (t2 - t0),
        )
        if self.writer is not None:
            step = sum(self.stage_steps)
            for k, v in stats.items():
                # An update in which no episode ended has no outcome rates: none is logged,
                # rather than a 0 that reads as a fall of the curve.
                if ended or k not in EPISODE_STATS:
                    self.writer.add_scalar(f"train/{k}", v, step)
            # Each term's mean per trained step, unweighted (the env's info["reward_terms"]).
            trained_steps = max(episodes.reward_steps, 1)
            for name, total in zip(REWARD_TERM_NAMES, episodes.reward_term_sums, strict=True):
                self.writer.add_scalar(f"reward_terms/{name}", total / trained_steps, step)
        stage = self.stages[self.stage]
        advance = self.stage < self.last and (
            self.stage_steps[self.stage] >= self.budget(self.stage)
            or (
                stage.success is not None
                and self.recent.full
                and stats["success_rate"] >= stage.success
            )
        )
        if advance:
            self._advance()
        return stats

    def _advance(self) -> None:
        """On to the next stage: its timing, a fresh collector and success window."""
        self.stage += 1
        self.recent = SuccessWindow(self.stages[self.stage].window)
        self.collector = self._collector()

    def run(self, progress: bool = True, max_updates: int | None = None) -> None:
        from tqdm import tqdm

        total = sum(stage.env_steps for stage in self.stages)
        quiet = not progress or not self.ranks.main
        bar = tqdm(total=total, initial=sum(self.stage_steps), unit="step", disable=quiet)
        done_updates = 0
        while not self.done() and (max_updates is None or done_updates < max_updates):
            before = sum(self.stage_steps)
            stats = self.update_once()
            done_updates += 1
            bar.update(sum(self.stage_steps) - before)
            bar.set_postfix(
                stage=self.stages[int(stats["stage"])].timing,
                success=f"{stats['success_rate']:.2f}",
                sps=f"{stats['env_steps_per_s']:.0f}",
            )
            if self.updates % self.config.checkpoint_every == 0:
                save_checkpoint(self.checkpoint_path, self.state())
        save_checkpoint(self.checkpoint_path, self.state())
        bar.close()
        if self.writer is not None:
            self.writer.flush()
