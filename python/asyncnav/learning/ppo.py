"""Proximal policy optimisation (clip 0.1, AdamW) with GAE and value normalisation.

Defaults are the paper's (clip 0.1, AdamW) and, where the paper is silent, NavRL's published
recipe (entropy 1e-3, 4 epochs, 16 minibatches, lr 5e-4, lambda 0.95, grad clip 5). gamma is
0.995, not NavRL's 0.99: at our 100 Hz control rate 0.99 is a 1 s horizon, 2.5 m at 2.5 m/s,
too short to see a tree and the goal coming; 0.995 looks 2 s ahead.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass, fields

import torch

from asyncnav.learning import distributed
from asyncnav.models.policy import BetaActionHead, TEMPolicy


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyper-parameters; every field is validated on construction."""

    clip: float = 0.1
    learning_rate: float = 5e-4
    weight_decay: float = 1e-2
    entropy_coef: float = 1e-3
    value_coef: float = 1.0
    epochs: int = 4
    minibatches: int = 16
    gamma: float = 0.995
    gae_lambda: float = 0.95
    max_grad_norm: float = 5.0
    #: Weight of KL(anchor || policy), the action distributions of a frozen anchor (the
    #: policy a fine-tune starts from) against the policy's on the minibatch's states: 0 off.
    anchor_kl: float = 0.0
    #: Stop an update's remaining minibatches once a minibatch's mean KL from the rollout's
    #: policy (the estimator E[(r - 1) - log r] of the sampled actions' ratios r) exceeds
    #: this, on any rank: None never stops. A sharp policy (an imitation student's Beta)
    #: moves far from its rollout in a few steps, and the clip alone does not hold it.
    target_kl: float | None = None

    def __post_init__(self):
        checks = {
            "anchor_kl": self.anchor_kl >= 0,
            "target_kl": self.target_kl is None or self.target_kl > 0,
            "clip": 0 < self.clip < 1,
            "learning_rate": self.learning_rate > 0,
            "weight_decay": self.weight_decay >= 0,
            "entropy_coef": self.entropy_coef >= 0,
            "value_coef": self.value_coef > 0,
            "epochs": self.epochs >= 1,
            "minibatches": self.minibatches >= 1,
            "gamma": 0 < self.gamma <= 1,
            "gae_lambda": 0 <= self.gae_lambda <= 1,
            "max_grad_norm": self.max_grad_norm > 0,
        }
        bad = [name for name, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"invalid PPOConfig fields: {', '.join(bad)}")


def compute_gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    next_values: torch.Tensor,
    terminated: torch.Tensor,
    episode_end: torch.Tensor,
    gamma: float,
    lam: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimation over a rollout of T steps and N envs.

    All inputs (T, N). ``next_values[t]`` is V(s_{t+1}) of the observation that followed step t
    (before any autoreset), ``terminated`` cuts the bootstrap (goal, collision), ``episode_end``
    (terminated or truncated) cuts the advantage chain. Returns (advantages, returns), (T, N).
    """
    steps = rewards.shape[0]
    advantages = torch.zeros_like(rewards)
    running = torch.zeros_like(rewards[0])
    not_term = 1.0 - terminated.to(rewards.dtype)
    not_end = 1.0 - episode_end.to(rewards.dtype)
    for t in reversed(range(steps)):
        delta = rewards[t] + gamma * not_term[t] * next_values[t] - values[t]
        running = delta + gamma * lam * not_end[t] * running
        advantages[t] = running
    return advantages, advantages + values


class RunningMeanStd:
    """Running mean and variance of a scalar stream (batched Welford / Chan merge)."""

    def __init__(self, epsilon: float = 1e-4):
        self.mean = 0.0
        self.var = 1.0
        self.count = epsilon

    def update(self, x: torch.Tensor) -> None:
        """Merge the batch ``x`` (over every rank, in data-parallel training); a batch holding a
        non-finite value is left out whole."""
        x = x.detach().double().reshape(-1)
        if not torch.isfinite(x).all():
            x = x[:0]
        self.merge(*distributed.global_moments(x))

    def merge(self, b_count: float, b_mean: float, b_var: float) -> None:
        """Fold in a batch of ``b_count`` values of mean ``b_mean`` and variance ``b_var``."""
        if b_count == 0:
            return
        delta = b_mean - self.mean
        total = self.count + b_count
        self.mean += delta * b_count / total
        m2 = self.var * self.count + b_var * b_count + delta * delta * self.count * b_count / total
        self.var = m2 / total
        self.count = total

    @property
    def std(self) -> float:
        return math.sqrt(self.var + 1e-8)

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.std + self.mean

    def state_dict(self) -> dict[str, float]:
        return {"mean": self.mean, "var": self.var, "count": self.count}

    def load_state_dict(self, state: dict[str, float]) -> None:
        self.mean, self.var, self.count = state["mean"], state["var"], state["count"]


@dataclass
class RolloutBatch:
    """A flattened rollout of M control steps that reference F perception frames.

    images (F, 1, n_phi, n_theta) holds each frame once; frame_index (M,) says which frame
    each step saw, so the CNN runs once per frame. states (M, 17), aoi (M,) seconds,
    actions (M, 3) in [-1, 1], log_probs (M,), advantages (M,), returns (M,) (not normalised);
    values (M,), the critic's denormalised values at collection, where recorded.
    """

    images: torch.Tensor
    frame_index: torch.Tensor
    states: torch.Tensor
    aoi: torch.Tensor
    actions: torch.Tensor
    log_probs: torch.Tensor
    advantages: torch.Tensor
    returns: torch.Tensor
    values: torch.Tensor | None = None

    def __len__(self) -> int:
        return self.states.shape[0]

    def to(self, device: torch.device) -> RolloutBatch:
        """This batch on ``device`` (itself where it is there already)."""
        moved = {
            f.name: None if getattr(self, f.name) is None else getattr(self, f.name).to(device)
            for f in fields(self)
        }
        return RolloutBatch(**moved)

    def explained_variance(self) -> float:
        """1 - Var(returns - values) / Var(returns): how much of the returns the critic
        predicted (1 perfect, 0 no better than their mean); NaN without values."""
        if self.values is None or len(self.returns) < 2:
            return float("nan")
        spread = self.returns.var(unbiased=False)
        return float(
            1.0 - (self.returns - self.values).var(unbiased=False) / spread.clamp_min(1e-12)
        )


@contextmanager
def flushed_subnormals():
    """Subnormal floats read and written as zero inside the block, the IEEE default after it.
    Adam's second moments of small gradients fall into float32's subnormal range, where a
    CPU's arithmetic is tens of times slower: AdamW's sqrt took 8 % of the update's profile."""
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(False)


@dataclass
class Minibatch:
    """Samples (S,) of a rollout and the frames (G,) they saw; frame_of_sample (S,) indexes
    ``frames`` for each sample."""

    samples: torch.Tensor
    frames: torch.Tensor
    frame_of_sample: torch.Tensor

    def to(self, device: torch.device) -> Minibatch:
        return Minibatch(*(t.to(device) for t in (self.samples, self.frames, self.frame_of_sample)))

    @classmethod
    def whole(cls, frame_index: torch.Tensor) -> Minibatch:
        """Every sample of a rollout whose samples saw frames ``frame_index`` (M,)."""
        frames, frame_of_sample = torch.unique(frame_index, return_inverse=True)
        return cls(torch.arange(len(frame_index)), frames, frame_of_sample)


class FrameGroups:
    """The samples of a rollout grouped by the frame they saw, sorted once for every epoch's
    :meth:`minibatches`. frame_index (M,) is each sample's frame."""

    def __init__(self, frame_index: torch.Tensor):
        self.frames, frame_of_sample, self.counts = torch.unique(
            frame_index, return_inverse=True, return_counts=True
        )
        self.by_frame = torch.argsort(frame_of_sample, stable=True)
        self.starts = torch.cumsum(self.counts, 0) - self.counts

    def minibatches(self, count: int, generator: torch.Generator | None = None) -> list[Minibatch]:
        """One epoch's minibatches: the frames in a random order cut into ``count`` groups
        (fewer where there are fewer frames), each minibatch every sample that saw a frame of
        its group."""
        order = torch.randperm(len(self.frames), generator=generator)
        minibatches = []
        for group in torch.tensor_split(order, min(count, len(self.frames))):
            sizes = self.counts[group]
            offsets = torch.cumsum(sizes, 0) - sizes
            local = torch.repeat_interleave(torch.arange(len(group)), sizes)
            within = torch.arange(len(local)) - offsets[local]
            samples = self.by_frame[self.starts[group][local] + within]
            minibatches.append(Minibatch(samples, self.frames[group], local))
        return minibatches


def frame_minibatches(
    frame_index: torch.Tensor, count: int, generator: torch.Generator | None = None
) -> list[Minibatch]:
    """One epoch's minibatches, drawn by perception frame (:class:`FrameGroups`). Each frame
    is in one minibatch, so the CNN runs once per frame per epoch, not once per sample; with
    ideal timing (a frame per sample) this is a plain shuffle. frame_index (M,) is each
    sample's frame."""
    return FrameGroups(frame_index).minibatches(count, generator)


class PPOLearner:
    """Updates a :class:`TEMPolicy` from rollouts; the critic learns normalised returns."""

    def __init__(
        self, policy: TEMPolicy, config: PPOConfig | None = None, anchor: TEMPolicy | None = None
    ):
        self.policy = policy
        self.config = config or PPOConfig()
        if self.config.anchor_kl > 0 and anchor is None:
            raise ValueError("PPOConfig.anchor_kl > 0 needs an anchor policy (init_policy)")
        #: The frozen policy of the KL term (None without one).
        self.anchor = anchor
        if anchor is not None:
            anchor.requires_grad_(False).eval()
        # The fused kernel: one call for every parameter, 4x faster than the per-tensor loop
        # (100 against 406 us a step for the 128 x 128 network, one thread).
        self.optimizer = torch.optim.AdamW(
            policy.parameters(),
            lr=self.config.learning_rate,
            weight_decay=self.config.weight_decay,
            fused=True,
        )
        self.value_normalizer = RunningMeanStd()

    def losses(self, batch: RolloutBatch, minibatch: Minibatch) -> dict[str, torch.Tensor]:
        """PPO losses on one minibatch of ``batch``; the CNN runs once on each of its frames."""
        idx = minibatch.samples
        z = self.policy.encode(batch.images[minibatch.frames])[minibatch.frame_of_sample]
        dist, value = self.policy(z, batch.states[idx], batch.aoi[idx])
        log_prob = BetaActionHead.log_prob(dist, batch.actions[idx])
        adv = batch.advantages[idx]
        adv = (adv - adv.mean()) / (adv.std(unbiased=False) + 1e-8)
        log_ratio = log_prob - batch.log_probs[idx]
        ratio = torch.exp(log_ratio)
        clip = self.config.clip
        policy_loss = -torch.min(ratio * adv, ratio.clamp(1 - clip, 1 + clip) * adv).mean()
        target = self.value_normalizer.normalize(batch.returns[idx])
        value_loss = 0.5 * (value - target).pow(2).mean()
        entropy = dist.entropy().sum(-1).mean()
        total = (
            policy_loss + self.config.value_coef * value_loss - self.config.entropy_coef * entropy
        )
        out = {
            "loss": total,
            "policy_loss": policy_loss,
            "value_loss": value_loss,
            "entropy": entropy,
            "clip_fraction": ((ratio - 1).abs() > clip).float().mean(),
            "approx_kl": ((ratio - 1) - log_ratio).mean().detach(),
        }
        if self.anchor is not None:
            with torch.no_grad():
                z_anchor = self.anchor.encode(batch.images[minibatch.frames])
                anchor_dist, _ = self.anchor(
                    z_anchor[minibatch.frame_of_sample], batch.states[idx], batch.aoi[idx]
                )
            kl = torch.distributions.kl_divergence(anchor_dist, dist).sum(-1).mean()
            out["loss"] = total + self.config.anchor_kl * kl
            out["anchor_kl"] = kl
        return out

    def update(
        self,
        batch: RolloutBatch,
        generator: torch.Generator | None = None,
        critic_only: bool = False,
        minibatches: int | None = None,
    ) -> dict:
        """Epochs x minibatches of clipped PPO steps (``minibatches`` in place of the config's
        where given). A minibatch whose loss or gradient is not finite is skipped (parameters
        untouched) and counted in ``skipped``. ``critic_only`` steps the critic head alone on
        the value loss: the shared CNN and trunk, and so the actor, stay as they are."""
        with flushed_subnormals():
            return self._update(
                batch, generator, critic_only, minibatches or self.config.minibatches
            )

    def _update(
        self,
        batch: RolloutBatch,
        generator: torch.Generator | None,
        critic_only: bool,
        count: int,
    ) -> dict:
        device = next(self.policy.parameters()).device
        batch = batch.to(device)
        self.value_normalizer.update(batch.returns)
        cfg = self.config
        sums: dict[str, float] = {}
        steps = skipped = 0
        parameters = list(self.policy.parameters())
        critic = {id(p) for p in self.policy.critic.parameters()}
        groups = FrameGroups(batch.frame_index.cpu())  # sorted once, shuffled each epoch
        stopped = False
        for _ in range(cfg.epochs):
            minibatches = groups.minibatches(count, generator)
            # Every rank must take the same number of steps: the gradient is averaged in each.
            for minibatch in minibatches[: distributed.smallest(len(minibatches), device)]:
                out = self.losses(batch, minibatch.to(device))
                if critic_only:
                    out["loss"] = self.config.value_coef * out["value_loss"]
                elif cfg.target_kl is not None:
                    within = bool(out["approx_kl"] <= cfg.target_kl)
                    if not distributed.all_true(within, device):
                        stopped = True
                        break
                if not distributed.all_true(bool(torch.isfinite(out["loss"])), device):
                    skipped += 1
                    continue
                self.optimizer.zero_grad(set_to_none=True)
                out["loss"].backward()
                if critic_only:
                    for p in parameters:
                        if id(p) not in critic:
                            p.grad = None
                distributed.average_gradients([p for p in parameters if p.grad is not None])
                grad_norm = torch.nn.utils.clip_grad_norm_(parameters, cfg.max_grad_norm)
                if not torch.isfinite(grad_norm):  # the same on every rank: gradients averaged
                    self.optimizer.zero_grad(set_to_none=True)
                    skipped += 1
                    continue
                self.optimizer.step()
                steps += 1
                for k, v in out.items():
                    sums[k] = sums.get(k, 0.0) + float(v.detach())
            if stopped:
                break
        stats = {k: v / max(steps, 1) for k, v in sums.items()}
        stats.update(
            steps=steps,
            skipped=skipped,
            stopped_early=float(stopped),
            explained_variance=batch.explained_variance(),
        )
        return stats
