"""The one adapter from what callers hand in (a pilot, a policy, an older pilot) to a Pilot."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from asyncnav.pilots.base import Pilot


class ActInPilot:
    """A scripted pilot written against ``act_in(env, obs)`` as a :class:`Pilot`."""

    def __init__(self, scripted: Any):
        self.scripted = scripted

    def reset(self) -> None:
        """Reset the wrapped pilot where it can be reset."""
        reset = getattr(self.scripted, "reset", None)
        if callable(reset):
            reset()

    def act(self, obs: Mapping[str, np.ndarray], env: Any) -> np.ndarray:
        """The wrapped pilot's ``act_in(env, obs)`` (N, 3), as it returns them."""
        return np.asarray(self.scripted.act_in(env, obs))


class CallablePilot:
    """A function ``(obs, env) -> actions (N, 3)`` as a :class:`Pilot` (it keeps no state)."""

    def __init__(self, fn: Callable[[Mapping[str, np.ndarray], Any], np.ndarray]):
        self.fn = fn

    def reset(self) -> None:
        """Nothing to forget."""

    def act(self, obs: Mapping[str, np.ndarray], env: Any) -> np.ndarray:
        """``fn(obs, env)`` (N, 3), as it returns them."""
        return np.asarray(self.fn(obs, env))


def as_pilot(obj: Any, *, deterministic: bool = True) -> Pilot:
    """``obj`` as a :class:`Pilot`: a Pilot as it is; a :class:`~asyncnav.models.TEMPolicy`
    as a :class:`~asyncnav.pilots.LearnedPilot` (its ``default_point_action`` unless not
    ``deterministic``); an object with ``act_in(env, obs)`` (deprecated) or a function
    ``(obs, env) -> actions`` wrapped. A :class:`~asyncnav.pilots.GapFollower` subclass that
    overrides the array form ``act(image, state)`` is flown through its ``act_in``, which
    calls that override (deprecated: override ``actions(image, state)`` instead). TypeError
    for anything else."""
    from asyncnav.pilots.gap import GapFollower

    if isinstance(obj, GapFollower) and type(obj).act is not GapFollower.act:
        warnings.warn(
            f"{type(obj).__name__} overrides GapFollower.act(image, state), which is deprecated: "
            "override actions(image, state) instead (act(obs, env) calls it)",
            DeprecationWarning,
            stacklevel=3,
        )
        return ActInPilot(obj)
    if isinstance(obj, Pilot):
        return obj
    if callable(getattr(obj, "act_in", None)):
        warnings.warn(
            f"{type(obj).__name__} has act_in(env, obs), which is deprecated: give it "
            "reset() and act(obs, env) (the asyncnav.pilots.Pilot protocol)",
            DeprecationWarning,
            stacklevel=3,
        )
        return ActInPilot(obj)
    from asyncnav.models.policy import TEMPolicy

    if isinstance(obj, TEMPolicy):
        from asyncnav.pilots.learned import LearnedPilot

        return LearnedPilot(obj, deterministic=deterministic)
    if callable(obj):
        return CallablePilot(obj)
    raise TypeError(
        f"expected a pilot (reset() and act(obs, env)), a TEMPolicy or a scripted pilot with "
        f"act_in(env, obs); got {type(obj).__name__}"
    )
