"""Deprecated: :func:`fly` and :func:`flights_picture` live in :mod:`asyncnav.evaluation.flights`,
the pilots in :mod:`asyncnav.pilots` (``make_pilot`` there returns the pilot alone; its
description is :func:`asyncnav.pilots.pilot_description`).

The pilots here are the :mod:`asyncnav.pilots` ones that can also be called as
``pilot(obs, env)``, the form this module's ``Pilot`` type had.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from asyncnav import pilots as _pilots
from asyncnav.evaluation.flights import flights_picture, fly

warnings.warn(
    "asyncnav.flight_demo is deprecated; import fly and flights_picture from "
    "asyncnav.evaluation.flights and the pilots from asyncnav.pilots",
    DeprecationWarning,
    stacklevel=2,
)

Pilot = Callable[[Mapping[str, np.ndarray], Any], np.ndarray]


class _Callable:
    def __call__(self, obs: Mapping[str, np.ndarray], env: Any) -> np.ndarray:
        return self.act(obs, env)


class PolicyPilot(_Callable, _pilots.LearnedPilot):
    """:class:`asyncnav.pilots.LearnedPilot` (deterministic), callable as ``pilot(obs, env)``."""


class ScriptedPilot(_Callable, _pilots.ActInPilot):
    """:class:`asyncnav.pilots.ActInPilot`, callable as ``pilot(obs, env)``."""


class ShieldedPilot(_Callable, _pilots.ShieldedPilot):
    """:class:`asyncnav.pilots.ShieldedPilot`, callable as ``pilot(obs, env)``."""


class _CallablePilot(_Callable):
    def __init__(self, pilot: Any):
        self.pilot = pilot

    def reset(self) -> None:
        self.pilot.reset()

    def act(self, obs: Mapping[str, np.ndarray], env: Any) -> np.ndarray:
        return self.pilot.act(obs, env)


def make_pilot(source: str, shield: bool = False) -> tuple[Any, str]:
    """(:func:`asyncnav.pilots.make_pilot`, callable as ``pilot(obs, env)``; its
    description)."""
    pilot = _CallablePilot(_pilots.make_pilot(source, shield=shield))
    return pilot, _pilots.pilot_description(source, shield=shield)


__all__ = [
    "Pilot",
    "PolicyPilot",
    "ScriptedPilot",
    "ShieldedPilot",
    "flights_picture",
    "fly",
    "make_pilot",
]
