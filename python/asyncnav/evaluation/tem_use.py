"""How much a trained policy reads its Temporal Encoding Module.

The TEM code of an age t is [sin t, cos t, sin t/100, cos t/100] (:mod:`asyncnav.tem`). At
10 Hz perception the AoI spans about 0.01-0.13 s, where that code is close to [t, 1, 0, 1]:
one channel moving by about 0.12. Whether a policy uses so small a signal is a property of
the trained weights, not of the architecture. :func:`aoi_sensitivity` flies a policy with its
true AoI and asks it, at every step, what it would command had the frame been of another
age; flying with :class:`~asyncnav.pilots.LearnedPilot`'s ``fixed_aoi`` gives the effect on
success.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from asyncnav.evaluation.evaluate import make_eval_env
from asyncnav.models.policy import TEMPolicy
from asyncnav.pilots.base import frame_is_new
from asyncnav.pilots.learned import encode_new_frames
from asyncnav.spec import NAV_DEFAULTS, TABLE_I_SPEED
from asyncnav.tem import temporal_encoding


@torch.no_grad()
def aoi_sensitivity(
    policy: TEMPolicy,
    *,
    probe_ages: Sequence[float] = (0.0, 0.1),
    num_envs: int = 64,
    steps: int = 600,
    density: float = NAV_DEFAULTS["density"],
    speed: float = TABLE_I_SPEED,
    perception_hz: float = NAV_DEFAULTS["perception_hz"],
    seed: int = 777,
    **env_kwargs: Any,
) -> dict[str, Any]:
    """Fly ``policy`` by its Beta's mode at async timing in ``num_envs`` envs for ``steps``
    control steps (episodes reset as they end) and, at every step, also take its mode with the
    AoI replaced by each of ``probe_ages`` (seconds, >= 0), the same feature and state.

    Returns ``steps`` (env-steps measured), ``aoi_s`` (min, median, max of the true AoI),
    ``tem_code_span`` (4,): the range of each TEM channel over the true AoIs, ``action_std``
    (3,): each action channel's spread over the flight, and for each probe age (key: the age,
    e.g. ``"0.0"``) the mean absolute action change (3,) against the action flown, in action
    units ([-1, 1]). A policy that ignores its TEM has changes near zero beside
    ``action_std``.
    """
    if not isinstance(policy, TEMPolicy):
        raise TypeError(f"aoi_sensitivity needs a TEMPolicy, got {type(policy).__name__}")
    if num_envs < 1 or steps < 1:
        raise ValueError(f"num_envs and steps must be >= 1, got {num_envs} and {steps}")
    ages = [float(a) for a in probe_ages]
    if not ages or not all(np.isfinite(a) and a >= 0 for a in ages):
        raise ValueError(f"probe_ages must be one or more ages >= 0 seconds, got {probe_ages}")
    env = make_eval_env(
        num_envs,
        seed=seed,
        timing="async",
        perception_hz=perception_hz,
        density=density,
        speed=speed,
        **env_kwargs,
    )
    policy.eval()
    z = torch.zeros(num_envs, policy.cnn.feature_dim)
    flown = np.zeros((steps, num_envs, policy.actor.action_dim))
    change_sums = {a: np.zeros(policy.actor.action_dim) for a in ages}
    true_aoi = np.zeros((steps, num_envs))
    try:
        obs, _ = env.reset(seed=seed)
        fresh = np.ones(num_envs, dtype=bool)
        for step in range(steps):
            encode_new_frames(policy, z, fresh, obs["image"])
            state = torch.from_numpy(obs["state"])
            aoi = torch.from_numpy(obs["aoi"][:, 0])
            action = policy.mode_action(z, state, aoi)
            flown[step] = action.numpy()
            true_aoi[step] = obs["aoi"][:, 0]
            for age in ages:
                probe = policy.mode_action(z, state, torch.full_like(aoi, age))
                change_sums[age] += np.abs(probe.numpy() - flown[step]).sum(axis=0)
            obs, *_ = env.step(action.numpy())
            fresh = frame_is_new(env, num_envs)
    finally:
        env.close()
    code = temporal_encoding(true_aoi, policy.tem_frequency)
    result: dict[str, Any] = {
        "steps": int(true_aoi.size),
        "aoi_s": [float(np.min(true_aoi)), float(np.median(true_aoi)), float(np.max(true_aoi))],
        "tem_code_span": (code.max(axis=(0, 1)) - code.min(axis=(0, 1))).tolist(),
        "action_std": flown.reshape(-1, policy.actor.action_dim).std(axis=0).tolist(),
    }
    for age in ages:
        result[str(age)] = (change_sums[age] / true_aoi.size).tolist()
    return result
