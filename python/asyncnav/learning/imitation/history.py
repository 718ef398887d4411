"""The per-iteration history of an imitation run: one entry of counts, losses and costs per
iteration, and its line in the log."""

from __future__ import annotations

import numpy as np

from asyncnav.envs.nav import control_ticks_per_step
from asyncnav.learning.imitation.config import ImitationConfig
from asyncnav.spec import OUTCOME_CODES, Outcome


def loss_text(value: float | None) -> str:
    """A loss or error for the log: three decimals, or "-" where none was computed."""
    return "-" if value is None else f"{value:.3f}"


def iteration_stats(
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
    """One history entry: iteration ``it``'s episodes (``outcomes``: counts indexed by
    :class:`~asyncnav.spec.Outcome`), its fit, its cost."""
    episodes = int(outcomes[list(OUTCOME_CODES)].sum())
    return {
        "iteration": it,
        "p_expert": p_expert,
        "episodes": episodes,
        "success_rate": outcomes[Outcome.GOAL] / max(episodes, 1),
        "collision_rate": outcomes[Outcome.COLLISION] / max(episodes, 1),
        # None (null in the history file) when the iteration took no gradient steps.
        "loss": float(np.mean(losses[-50:])) if losses else None,
        "fresh_mode_error": fresh_error,
        "samples": samples,
        # In control ticks (a sync step is a decision of a perception period's ticks), so
        # that runs of every timing count their budget alike.
        "env_steps": (it + 1)
        * config.num_envs
        * config.collect_workers
        * config.steps_per_iteration
        * control_ticks_per_step({**(config.env or {}), "timing": config.timing}),
        "rollout_s": rollout_s,
        "train_s": train_s,
    }


def log_iteration(config: ImitationConfig, stats: dict[str, float | None], log) -> None:
    """Write the history entry ``stats`` as one line through ``log``."""
    log(
        f"{config.method()} {stats['iteration']}: p_expert {stats['p_expert']:.3f}, "
        f"{stats['episodes']} episodes, success {stats['success_rate']:.2f}, collisions "
        f"{stats['collision_rate']:.2f}, loss {loss_text(stats['loss'])}, mode error on new "
        f"states {loss_text(stats['fresh_mode_error'])}, {stats['samples']} samples, "
        f"{stats['rollout_s']:.0f}+{stats['train_s']:.0f} s"
    )
