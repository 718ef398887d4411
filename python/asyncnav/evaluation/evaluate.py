"""Success, collision, limit and timeout rates of a pilot over a fixed set of worlds.

Trial t of an evaluation with seed s always flies the world of the stream (s, t)
(:mod:`asyncnav.evaluation.trials`): every pilot evaluated with the same seed meets the same
worlds, whatever the number of envs, of worker processes or the order episodes end in.
"""

from __future__ import annotations

import sys
from typing import Any

from asyncnav.envs.nav import ForestNavVectorEnv
from asyncnav.evaluation.parallel import run_shards, shards
from asyncnav.evaluation.trials import TrialResults
from asyncnav.models.io import sensor_record
from asyncnav.pilots import Pilot, ShieldedPilot, as_pilot
from asyncnav.safety import SafetyShield
from asyncnav.spec import NAV_DEFAULTS, TABLE_I_SPEED

#: Envs flown at once when an evaluation does not say: enough for the CNN and the simulator
#: to run in large batches (env-steps/s in BENCHMARKS.md), split over the workers.
DEFAULT_EVAL_ENVS = 256


def eval_env_kwargs(
    *, timing: str, perception_hz: float, density: float, speed: float, **env_kwargs: Any
) -> dict[str, Any]:
    """The :class:`~asyncnav.envs.nav.ForestNavVectorEnv` keywords of an evaluation's setting:
    ``density`` prisms per m^2, the fixed desired speed ``speed`` m/s, the timing."""
    return {
        "timing": timing,
        "perception_hz": perception_hz,
        "density": density,
        "v_des": float(speed),
        **env_kwargs,
    }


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
    """``num_envs`` envs of an evaluation's setting (:func:`eval_env_kwargs`) on the worlds of
    ``seed``, each env drawing its own episodes (seed, env, episode). :func:`evaluate` flies
    numbered trials instead (``trial_streams``): pass ``trial_streams=(0, 1)`` for its worlds
    in the order of its trials."""
    return ForestNavVectorEnv(
        num_envs,
        seed=seed,
        **eval_env_kwargs(
            timing=timing, perception_hz=perception_hz, density=density, speed=speed, **env_kwargs
        ),
    )


def evaluate_trials(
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
    workers: int = 1,
    ray_address: str | None = None,
    progress: bool | None = False,
    description: str = "trials",
    **env_kwargs: Any,
) -> TrialResults:
    """Fly trials 0 .. ``trials`` - 1 of ``seed`` with ``policy`` and return what each ended
    with (:class:`~asyncnav.evaluation.trials.TrialResults`); :func:`evaluate` tells the
    arguments. ``workers`` > 1 spreads the envs over that many local processes,
    ``ray_address`` over a Ray cluster's CPUs (one task per worker; ``workers`` then says how
    many tasks). ``progress``: a progress bar of trials (tqdm, on stderr) when True, when None
    only if stderr is a terminal; ``description`` labels it."""
    if trials < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    if num_envs is not None and num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    pilot = as_pilot(policy, deterministic=deterministic)
    if shield is not None:
        if isinstance(pilot, ShieldedPilot):
            raise ValueError(
                "policy is a ShieldedPilot, which applies its own shield: pass shield=None, "
                "or the unshielded pilot with shield=..."
            )
        pilot = ShieldedPilot(pilot, shield)
    env_kwargs = eval_env_kwargs(
        timing=timing, perception_hz=perception_hz, density=density, speed=speed, **env_kwargs
    )
    parts = shards(trials, num_envs or DEFAULT_EVAL_ENVS, workers, seed, env_kwargs)
    if progress is None:
        progress = sys.stderr.isatty()
    from tqdm import tqdm

    with tqdm(
        total=trials, desc=description, unit="trial", disable=not progress, leave=False
    ) as bar:
        return run_shards(pilot, parts, workers=workers, ray_address=ray_address, report=bar.update)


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
    workers: int = 1,
    ray_address: str | None = None,
    progress: bool | None = False,
    **env_kwargs: Any,
) -> dict[str, float | int | None]:
    """Fly ``trials`` episodes with ``policy``: a :class:`~asyncnav.pilots.Pilot`, or anything
    :func:`~asyncnav.pilots.as_pilot` adapts (a TEMPolicy flies its Beta's mode unless not
    ``deterministic``; a scripted pilot with ``act_in``). ``deterministic`` applies only to a
    TEMPolicy: a ready Pilot (a :class:`~asyncnav.pilots.LearnedPilot` included) flies as it
    was built.

    Returns success_rate, collision_rate, timeout_rate (limit violations count as neither and
    are reported as limit_rate), mean_speed (m/s, over all episodes), success_speed (m/s, over
    the successful ones; None when none succeeded), mean_aoi (s), trials and sensor (the
    LiDAR, its noise, dropout, offset, perception rate, timing and latency it flew with:
    :func:`~asyncnav.models.io.sensor_record`).
    With a ``shield`` (or a :class:`~asyncnav.pilots.ShieldedPilot` as ``policy``) every action
    passes through the shield first, and shield_rate is the fraction of the scored control
    steps whose action it changed; a ShieldedPilot together with a ``shield`` is a ValueError
    (the actions would pass through two shields). Worlds: trial t flies the world (seed, t) at
    ``density`` (prisms per m^2) and the fixed desired speed ``speed`` (m/s), with
    ``perception_hz`` (Hz) perception under ``timing``; ``min(trials, num_envs or``
    :data:`DEFAULT_EVAL_ENVS` ``)`` envs fly at once, spread over ``workers`` local processes
    or, with ``ray_address``, Ray tasks; ``progress`` shows a bar (None: on a terminal).
    ``env_kwargs`` go to the env (:class:`~asyncnav.envs.nav.ForestNavVectorEnv`).
    """
    results = evaluate_trials(
        policy,
        trials=trials,
        density=density,
        speed=speed,
        timing=timing,
        perception_hz=perception_hz,
        seed=seed,
        num_envs=num_envs,
        deterministic=deterministic,
        shield=shield,
        workers=workers,
        ray_address=ray_address,
        progress=progress,
        **env_kwargs,
    )
    shielded = shield is not None or isinstance(policy, ShieldedPilot)
    result = results.summary(shielded=shielded)
    # What flew: the sensor of these trials (the env's defaults for what the keywords leave).
    result["sensor"] = sensor_record(
        {**env_kwargs, "timing": timing, "perception_hz": perception_hz}
    )
    return result
