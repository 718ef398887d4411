"""Flying numbered trials: the one evaluation loop, and what it records per trial.

Trial t of an evaluation with seed s flies the world of the stream (s, t) (the simulator's
``trial_streams``), so which world a trial meets depends on t alone: not on how many envs fly
the trials, in how many batches or processes, nor on the order episodes end in. A batch with
trial streams (``first``, ``stride``) flies the trials first, first + stride, ... below
``trials``, each env taking the next trial when its episode ends: no env waits for the
others until the last trials are under way.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from asyncnav.envs.nav import ForestNavVectorEnv
from asyncnav.pilots import Pilot, ShieldedPilot
from asyncnav.spec import CONTROL_DT, Outcome

#: The per-trial records, each (T,) float64 except ``outcome`` (int64 outcome codes).
RECORDS = ("outcome", "mean_speed", "mean_aoi", "path_length", "duration")


@dataclass(frozen=True)
class TrialResults:
    """What each of T trials ended with, in trial order: ``trial`` (T,) int64 numbers,
    ``outcome`` (T,) int64 codes (:class:`~asyncnav.spec.Outcome`), ``mean_speed`` (T,) m/s,
    ``mean_aoi`` (T,) s, ``path_length`` (T,) m, ``duration`` (T,) s; with a shield, the
    scored control steps and those whose action it changed."""

    trial: np.ndarray
    outcome: np.ndarray
    mean_speed: np.ndarray
    mean_aoi: np.ndarray
    path_length: np.ndarray
    duration: np.ndarray
    shield_steps: int = 0
    shield_overrides: int = 0

    @property
    def trials(self) -> int:
        return len(self.trial)

    def count(self, outcome: Outcome) -> int:
        """How many trials ended with ``outcome``."""
        return int(np.count_nonzero(self.outcome == int(outcome)))

    def rate(self, outcome: Outcome) -> float:
        """The fraction of trials that ended with ``outcome``."""
        return self.count(outcome) / max(self.trials, 1)

    @property
    def success_speed(self) -> float:
        """Mean speed (m/s) of the trials that reached the goal; nan when none did. Beside
        ``mean_speed`` over all trials, it is the speed the successes were bought at: slow,
        stalled flights end as timeouts and pull the mean over all trials down."""
        reached = self.outcome == int(Outcome.GOAL)
        return float(np.mean(self.mean_speed[reached])) if reached.any() else math.nan

    def summary(self, shielded: bool = False) -> dict[str, float | int | None]:
        """success_rate, collision_rate, limit_rate, timeout_rate, mean_speed (m/s, over all
        trials), success_speed (m/s, over the successful trials; None when none succeeded),
        mean_aoi (s), trials; with ``shielded``, shield_rate (the fraction of scored control
        steps whose action the shield changed)."""
        success_speed = self.success_speed
        result: dict[str, float | int | None] = {
            "success_rate": self.rate(Outcome.GOAL),
            "collision_rate": self.rate(Outcome.COLLISION),
            "limit_rate": self.rate(Outcome.LIMIT),
            "timeout_rate": self.rate(Outcome.TIMEOUT),
            "mean_speed": float(np.mean(self.mean_speed)),
            "success_speed": None if math.isnan(success_speed) else success_speed,
            "mean_aoi": float(np.mean(self.mean_aoi)),
            "trials": self.trials,
        }
        if shielded:
            result["shield_rate"] = self.shield_overrides / max(self.shield_steps, 1)
        return result

    def to_dict(self) -> dict[str, Any]:
        """Plain lists, for JSON."""
        out: dict[str, Any] = {k: getattr(self, k).tolist() for k in ("trial", *RECORDS)}
        out["shield_steps"], out["shield_overrides"] = self.shield_steps, self.shield_overrides
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrialResults:
        """The inverse of :meth:`to_dict`."""
        return cls(
            trial=np.asarray(data["trial"], np.int64),
            outcome=np.asarray(data["outcome"], np.int64),
            **{k: np.asarray(data[k], np.float64) for k in RECORDS[1:]},
            shield_steps=int(data.get("shield_steps", 0)),
            shield_overrides=int(data.get("shield_overrides", 0)),
        )

    @classmethod
    def merge(cls, parts: Sequence[TrialResults]) -> TrialResults:
        """The parts' trials together, in trial order; a trial in two parts is a ValueError."""
        trial = np.concatenate([p.trial for p in parts])
        order = np.argsort(trial, kind="stable")
        if len(np.unique(trial)) != len(trial):
            raise ValueError("the parts share trials: each trial must be flown once")
        return cls(
            trial=trial[order],
            **{k: np.concatenate([getattr(p, k) for p in parts])[order] for k in RECORDS},
            shield_steps=sum(p.shield_steps for p in parts),
            shield_overrides=sum(p.shield_overrides for p in parts),
        )

    @property
    def env_steps(self) -> int:
        """Control steps the trials took (their durations over the control period)."""
        return int(np.rint(self.duration / CONTROL_DT).sum())


#: Steps between two questions to ``stopped`` in :func:`fly_trials` (one costs a message to
#: the caller's process; 100 steps of a batch take about a second).
STOP_POLL_STEPS = 100


class TrialsStopped(RuntimeError):
    """:func:`fly_trials` was told to stop before its trials were flown."""


def trials_of_part(first: int, stride: int, trials: int) -> int:
    """How many of the trials 0 .. ``trials`` - 1 are first, first + stride, ...."""
    return max(0, -(-(trials - first) // stride))


def fly_trials(
    pilot: Pilot,
    *,
    trials: int,
    first: int,
    stride: int,
    num_envs: int,
    seed: int,
    env_kwargs: dict[str, Any],
    report: Callable[[int], None] | None = None,
    stopped: Callable[[], bool] | None = None,
) -> TrialResults:
    """Fly the trials first, first + stride, ... below ``trials`` with ``pilot`` on (at most)
    ``num_envs`` envs of a :class:`~asyncnav.envs.nav.ForestNavVectorEnv` (``env_kwargs``)
    whose episodes are those trials in turn (``trial_streams``; see the module docstring).
    ``report(n)`` is called with the number of trials each step ended; ``stopped()`` is asked
    every :data:`STOP_POLL_STEPS` steps, and :class:`TrialsStopped` raised when it says so
    (a worker whose run failed elsewhere)."""
    if not 0 <= first < stride:
        raise ValueError(f"first must lie in [0, stride = {stride}), got {first}")
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    count = trials_of_part(first, stride, trials)
    if count == 0:
        raise ValueError(f"trials {first}, {first} + {stride}, ... include none of {trials}")
    num_envs = min(num_envs, count)
    shielded = pilot if isinstance(pilot, ShieldedPilot) else None
    env = ForestNavVectorEnv(num_envs, seed=seed, trial_streams=(first, stride), **env_kwargs)
    records = {k: np.zeros(count) for k in ("trial", *RECORDS)}
    filled = steps = overridden = taken = 0
    try:
        obs, info = env.reset(seed=seed)
        pilot.reset()
        ended_before = np.zeros(num_envs, dtype=bool)
        while filled < count:
            if stopped is not None and taken % STOP_POLL_STEPS == 0 and stopped():
                raise TrialsStopped(f"stopped after {filled} of {count} trials")
            action = pilot.act(obs, env)
            if shielded is not None:
                # Only the steps of scored trials count: not an env past the last one, nor
                # the step after an episode ended, whose action the autoreset drops.
                scored = (info["episode_id"] < trials) & ~ended_before
                steps += int(scored.sum())
                overridden += int((shielded.last_overridden & scored).sum())
            obs, _, term, trunc, info = env.step(action)
            taken += 1
            ended_before = term | trunc
            ended = 0
            for k in np.flatnonzero(term | trunc):
                trial = int(info["episode_id"][k])  # the trial that ended (reset next step)
                if trial < trials:
                    records["trial"][filled] = trial
                    for name in RECORDS:
                        records[name][filled] = info[name][k]
                    filled += 1
                    ended += 1
            if report is not None and ended:
                report(ended)
    finally:
        env.close()
    order = np.argsort(records["trial"])
    return TrialResults(
        trial=records["trial"][order].astype(np.int64),
        outcome=records["outcome"][order].astype(np.int64),
        **{k: records[k][order] for k in RECORDS[1:]},
        shield_steps=steps,
        shield_overrides=overridden,
    )
