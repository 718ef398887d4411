"""Success, collision, limit and timeout rates of a pilot over a fixed set of worlds.

Each of E envs flies a fixed quota of episodes (``trials`` in all), and env e's k-th episode
always has the world drawn from the stream (seed, e) at episode k: every pilot evaluated with
the same seed meets the same worlds, whatever order its episodes end in.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from asyncnav.envs.nav import ForestNavVectorEnv
from asyncnav.pilots import Pilot, ShieldedPilot, as_pilot
from asyncnav.safety import SafetyShield
from asyncnav.spec import NAV_DEFAULTS, TABLE_I_SPEED, Outcome


def make_eval_env(
    num_envs: int,
    *,
    seed: int,
    timing: str,
    perception_hz: float,
    density: float,
    speed: float,
    **env_kwargs: Any,
) -> ForestNavVectorEnv:
    """The vector env an evaluation flies: ``num_envs`` envs of the worlds of ``seed`` at
    ``density`` (prisms per m^2) and the fixed desired speed ``speed`` (m/s)."""
    return ForestNavVectorEnv(
        num_envs,
        seed=seed,
        timing=timing,
        perception_hz=perception_hz,
        density=density,
        v_des=float(speed),
        **env_kwargs,
    )


def evaluate(
    policy: Pilot | Any,
    *,
    trials: int = 100,
    density: float = NAV_DEFAULTS["density"],
    speed: float = TABLE_I_SPEED,
    timing: str = "async",
    perception_hz: float = NAV_DEFAULTS["perception_hz"],
    seed: int = 0,
    num_envs: int | None = None,
    deterministic: bool = True,
    shield: SafetyShield | None = None,
    **env_kwargs: Any,
) -> dict[str, float | int]:
    """Fly ``trials`` episodes with ``policy``: a :class:`~asyncnav.pilots.Pilot`, or anything
    :func:`~asyncnav.pilots.as_pilot` adapts (a TEMPolicy flies its Beta's mode unless not
    ``deterministic``; a scripted pilot with ``act_in``). ``deterministic`` applies only to a
    TEMPolicy: a ready Pilot (a :class:`~asyncnav.pilots.LearnedPilot` included) flies as it
    was built.

    Returns success_rate, collision_rate, timeout_rate (limit violations count as neither and
    are reported as limit_rate), mean_speed (m/s, over all episodes), mean_aoi (s) and trials.
    With a ``shield`` (or a :class:`~asyncnav.pilots.ShieldedPilot` as ``policy``) every action
    passes through the shield first, and shield_rate is the fraction of the scored control
    steps whose action it changed; a ShieldedPilot together with a ``shield`` is a ValueError
    (the actions would pass through two shields). Worlds: ``min(trials, num_envs or 64)`` envs
    of :func:`make_eval_env` (density in prisms per m^2, speed in m/s, perception_hz in Hz);
    ``env_kwargs`` go to the env.
    """
    if trials < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    pilot = as_pilot(policy, deterministic=deterministic)
    if shield is not None:
        if isinstance(pilot, ShieldedPilot):
            raise ValueError(
                "policy is a ShieldedPilot, which applies its own shield: pass shield=None, "
                "or the unshielded pilot with shield=..."
            )
        pilot = ShieldedPilot(pilot, shield)
    shielded = pilot if isinstance(pilot, ShieldedPilot) else None
    envs = min(trials, num_envs or 64)
    quota = np.full(envs, trials // envs)
    quota[: trials % envs] += 1
    env = make_eval_env(
        envs,
        seed=seed,
        timing=timing,
        perception_hz=perception_hz,
        density=density,
        speed=speed,
        **env_kwargs,
    )
    try:
        obs, _ = env.reset(seed=seed)
        pilot.reset()
        flown = np.zeros(envs, dtype=np.int64)
        counts = dict.fromkeys(Outcome, 0)
        speeds, aois = [], []
        steps = overridden = 0
        while (flown < quota).any():
            action = pilot.act(obs, env)
            if shielded is not None:
                # Count only the steps of episodes that are scored (an env past its quota
                # flies on).
                scored = flown < quota
                steps += int(scored.sum())
                overridden += int((shielded.last_overridden & scored).sum())
            obs, _, term, trunc, info = env.step(action)
            for k in np.flatnonzero(term | trunc):
                if flown[k] < quota[k]:
                    counts[Outcome(int(info["outcome"][k]))] += 1
                    speeds.append(float(info["mean_speed"][k]))
                    aois.append(float(info["mean_aoi"][k]))
                flown[k] += 1
    finally:
        env.close()
    result = {
        "success_rate": counts[Outcome.GOAL] / trials,
        "collision_rate": counts[Outcome.COLLISION] / trials,
        "limit_rate": counts[Outcome.LIMIT] / trials,
        "timeout_rate": counts[Outcome.TIMEOUT] / trials,
        "mean_speed": float(np.mean(speeds)),
        "mean_aoi": float(np.mean(aois)),
        "trials": trials,
    }
    if shielded is not None:
        result["shield_rate"] = overridden / max(steps, 1)
    return result
