"""How often a clearance test rejects a pilot's own commands on its own flights.

The refinement's barrier (:mod:`asyncnav.learning.refine`) and the safety shield both test a
command by the path it would fly, held constant for a horizon. Flown with the oracle, the
share of its commands such a test rejects says whether the test asks for more than the
vehicle needs: the oracle succeeds, so every rejection of its command is a constraint a
student held to the test must fly around, by slowing if nothing else.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from asyncnav.evaluation.evaluate import make_eval_env
from asyncnav.pilots import Pilot, as_pilot
from asyncnav.safety import SafetyShield
from asyncnav.spec import NAV_DEFAULTS, TABLE_I_SPEED


def shield_rejections(
    pilot: Pilot | Any,
    *,
    horizons: Sequence[float] = (SafetyShield.horizon,),
    radius: float = 0.4,
    num_envs: int = 64,
    steps: int = 800,
    density: float = NAV_DEFAULTS["density"],
    speed: float = TABLE_I_SPEED,
    timing: str = "async",
    perception_hz: float = NAV_DEFAULTS["perception_hz"],
    seed: int = 777,
    **env_kwargs: Any,
) -> dict[str, Any]:
    """Fly ``pilot`` (a pilot or what :func:`~asyncnav.pilots.as_pilot` adapts) unshielded in
    ``num_envs`` envs for ``steps`` control steps (episodes reset as they end) and test its
    command at every step with a :class:`~asyncnav.safety.SafetyShield` of ``radius`` m for
    each path ``horizon`` in s (the refinement's barrier: radius 0.4 m, 0.8 s by default).

    Returns ``steps`` (env-steps tested) and ``rejected_fraction``: {horizon: the share of
    steps whose command that shield would replace}. A longer horizon's path extends a
    shorter one's, so the share never falls as the horizon grows.
    """
    if num_envs < 1 or steps < 1:
        raise ValueError(f"num_envs and steps must be >= 1, got {num_envs} and {steps}")
    horizons = tuple(float(h) for h in horizons)
    if not horizons or not all(h > 0 for h in horizons) or not radius > 0:
        raise ValueError(
            f"expected one or more horizons > 0 s and a radius > 0 m; got {horizons} and {radius}"
        )
    pilot = as_pilot(pilot)
    env = make_eval_env(
        num_envs,
        seed=seed,
        timing=timing,
        perception_hz=perception_hz,
        density=density,
        speed=speed,
        **env_kwargs,
    )
    try:
        shields = [
            dataclasses.replace(SafetyShield(), radius=radius, horizon=h).for_env(env)
            for h in horizons
        ]
        rejected = np.zeros(len(horizons))
        obs, _ = env.reset(seed=seed)
        pilot.reset()
        for _ in range(steps):
            action = np.asarray(pilot.act(obs, env), np.float32)
            for k, shield in enumerate(shields):
                _, changed = shield.filter(action, obs["image"], obs["state"], obs["aoi"])
                rejected[k] += changed.sum()
            obs, _, _, _, _ = env.step(action)
    finally:
        env.close()
    total = steps * num_envs
    return {
        "steps": total,
        "rejected_fraction": {h: float(r / total) for h, r in zip(horizons, rejected, strict=True)},
    }
