"""A pilot whose actions pass through the safety shield: the one place the shield is applied."""

from __future__ import annotations

import weakref
from collections.abc import Mapping
from typing import Any

import numpy as np

from asyncnav.pilots.adapt import as_pilot
from asyncnav.safety import SafetyShield


class ShieldedPilot:
    """``pilot``'s actions filtered by ``shield`` (a default :class:`SafetyShield` if None).

    The shield is bound to each env it flies (:meth:`SafetyShield.for_env`: the env's v_max
    and flight band), so its commands are read in that env's units. After every :meth:`act`,
    :attr:`last_overridden` (N,) bool tells which envs' actions it changed; :attr:`steps` and
    :attr:`overrides` count env-steps and changed actions since :meth:`reset`.
    """

    def __init__(self, pilot: Any, shield: SafetyShield | None = None):
        self.pilot = as_pilot(pilot)
        self.shield = SafetyShield() if shield is None else shield
        self._bound: tuple[weakref.ref, SafetyShield] | None = None
        self.last_overridden: np.ndarray | None = None
        self.steps = 0
        self.overrides = 0

    def reset(self) -> None:
        """Reset the wrapped pilot and the override counts."""
        self.pilot.reset()
        self.last_overridden = None
        self.steps = self.overrides = 0

    def __getstate__(self) -> dict:
        # The env binding is a weak reference to a local env: a copy sent to a worker process
        # binds to the env it flies there.
        return {**self.__dict__, "_bound": None}

    def _shield_for(self, env: Any) -> SafetyShield:
        if self._bound is None or self._bound[0]() is not env:
            self._bound = (weakref.ref(env), self.shield.for_env(env))
        return self._bound[1]

    def act(self, obs: Mapping[str, np.ndarray], env: Any) -> np.ndarray:
        """The wrapped pilot's actions (N, 3) float32, each replaced by the shield's safe
        command where its predicted path comes too close to a return or the band's edge."""
        action = self.pilot.act(obs, env)
        safe, changed = self._shield_for(env).filter(action, obs["image"], obs["state"], obs["aoi"])
        self.last_overridden = changed
        self.steps += len(changed)
        self.overrides += int(changed.sum())
        return safe

    @property
    def override_rate(self) -> float:
        """Fraction of env-steps since :meth:`reset` whose action the shield changed."""
        return self.overrides / max(self.steps, 1)
