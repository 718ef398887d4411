"""The pilot interface every consumer flies through (evaluation, flights, diagnostics, learning).

A pilot turns the latest observation of a :class:`~asyncnav.envs.nav.ForestNavVectorEnv` into
one action per env. It may read the env too: the privileged planner reads the true world there,
the learned pilot the mask of envs whose perception frame is new (``env.new_frame``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Pilot(Protocol):
    """``reset()`` before a new set of flights; ``act(obs, env)`` once per control step.

    ``obs`` is the vector env's observation dict: image (N, 1, n_phi, n_theta) float32 ranges
    in m, state (N, 17) float32 (layout :data:`asyncnav.spec.STATE`), aoi (N, 1) float32 s.
    ``act`` returns (N, 3) float32 actions in [-1, 1]: the heading-frame velocity command
    divided by the env's ``v_max``.
    """

    def reset(self) -> None:
        """Forget what earlier flights left behind (caches of features or plans)."""

    def act(self, obs: Mapping[str, np.ndarray], env: Any) -> np.ndarray:
        """Actions (N, 3) float32 in [-1, 1] for the envs of ``env`` whose latest observation
        is ``obs``."""


def frame_is_new(env: Any, n: int) -> np.ndarray:
    """(N,) bool: which envs' latest observation holds a perception frame the one before did
    not (``env.new_frame`` of a ForestNavVectorEnv); all True for an env that does not tell."""
    mask = getattr(env, "new_frame", None)
    if mask is None:
        return np.ones(n, dtype=bool)
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != (n,):
        raise ValueError(f"env.new_frame must be ({n},), got {mask.shape}")
    return mask
