"""How far a student's actions lie from its teacher's on the student's own flights.

Imitation fits the teacher's actions on the teacher's states; what decides a student's
success is how it acts on the states it reaches itself. :func:`disagreement` flies the
student and asks the teacher, at every control step, what it would have commanded there. A
student that looks close to its teacher on held-out teacher states can be several times
further off on its own flights, most of the large gaps being the teacher wanting the other
way round a prism (``reversal_fraction``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from asyncnav.evaluation.evaluate import make_eval_env
from asyncnav.pilots import Pilot, as_pilot
from asyncnav.spec import NAV_DEFAULTS, TABLE_I_SPEED


def disagreement(
    student: Pilot | Any,
    teacher: Pilot | Any,
    *,
    num_envs: int = 64,
    steps: int = 600,
    density: float = NAV_DEFAULTS["density"],
    speed: float = TABLE_I_SPEED,
    timing: str = "async",
    perception_hz: float = NAV_DEFAULTS["perception_hz"],
    seed: int = 777,
    threshold: float = 0.3,
    before_collision_s: float = 0.5,
    **env_kwargs: Any,
) -> dict[str, float | int]:
    """Fly ``student`` in ``num_envs`` envs for ``steps`` control steps (episodes reset as
    they end) and ask ``teacher`` for its action on the same state at every step. Both are
    pilots or what :func:`~asyncnav.pilots.as_pilot` adapts (a TEMPolicy flies its Beta's
    mode; the teacher is typically the planner).

    A step's disagreement is the larger of the forward and lateral differences, in action
    units (the planner's 5 m/s). Returns ``steps`` (env-steps measured), ``mean``, ``p99``,
    ``fraction_above`` (share of steps with a disagreement > ``threshold``),
    ``reversal_fraction`` (of those, the share whose lateral commands have opposite signs:
    the teacher wanting the other way round; nan when none is above), ``collisions`` and
    ``before_collision_mean`` (mean over the steps within ``before_collision_s`` of a
    collision; nan without collisions).
    """
    if num_envs < 1 or steps < 1:
        raise ValueError(f"num_envs and steps must be >= 1, got {num_envs} and {steps}")
    if threshold < 0 or before_collision_s < 0:
        raise ValueError(
            f"threshold and before_collision_s must be >= 0, got {threshold} and "
            f"{before_collision_s}"
        )
    student, teacher = as_pilot(student), as_pilot(teacher)
    env = make_eval_env(
        num_envs,
        seed=seed,
        timing=timing,
        perception_hz=perception_hz,
        density=density,
        speed=speed,
        **env_kwargs,
    )
    window = max(0, round(before_collision_s / env.batch.control_dt))
    try:
        obs, _ = env.reset(seed=seed)
        student.reset()
        teacher.reset()
        gaps = np.zeros((steps, num_envs))
        reversed_lateral = np.zeros((steps, num_envs), dtype=bool)
        collided = np.zeros((steps, num_envs), dtype=bool)
        for step in range(steps):
            label = np.asarray(teacher.act(obs, env), np.float64)
            action = np.asarray(student.act(obs, env), np.float32)
            gaps[step] = np.abs(action[:, :2] - label[:, :2]).max(axis=1)
            reversed_lateral[step] = np.sign(action[:, 1]) * np.sign(label[:, 1]) < 0
            obs, _, term, trunc, info = env.step(action)
            collided[step] = info["collision"] & (term | trunc)
    finally:
        env.close()
    near = np.zeros_like(collided)
    for step, n in zip(*np.nonzero(collided), strict=True):
        near[max(0, step - window) : step + 1, n] = True
    above = gaps > threshold
    return {
        "steps": int(gaps.size),
        "mean": float(gaps.mean()),
        "p99": float(np.percentile(gaps, 99)),
        "fraction_above": float(above.mean()),
        "reversal_fraction": float(reversed_lateral[above].mean()) if above.any() else np.nan,
        "collisions": int(collided.sum()),
        "before_collision_mean": float(gaps[near].mean()) if near.any() else np.nan,
    }
