"""Fitting the student: the behaviour-cloning loss, its minibatch steps, and the final fit
that can stop and resume from a checkpoint."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from asyncnav.checkpoint import load_checkpoint, save_checkpoint
from asyncnav.learning.imitation.config import ImitationConfig
from asyncnav.learning.imitation.dataset import mirror_samples
from asyncnav.learning.imitation.history import loss_text
from asyncnav.models.policy import BetaActionHead, TEMPolicy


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
        tem_frequency=config.tem_frequency,
        hidden_dims=tuple(config.hidden_dims),
        cnn_channels=tuple(config.cnn_channels),
        feature_frame=config.feature_frame,
    )
    if config.init_policy:
        from asyncnav.models.io import load_weights_into

        load_weights_into(policy, config.init_policy)
    return policy


def final_fit(
    policy: TEMPolicy,
    optimizer: torch.optim.Optimizer,
    arrays: dict[str, torch.Tensor],
    config: ImitationConfig,
    rng: np.random.Generator,
    checkpoint: Path | None,
    every: int,
    log,
) -> list[float]:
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
            log(f"final fit: {done} of {steps} steps, loss {loss_text(recent)}")
    return losses
