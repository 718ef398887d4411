"""A trained :class:`~asyncnav.models.TEMPolicy` as a pilot, with its CNN run once per frame.

With 10 Hz perception and 100 Hz control, nine control steps in ten see the frame the step
before saw. :class:`LearnedPilot` keeps each env's perception feature z and re-encodes only the
envs whose frame is new (``env.new_frame``), as the deployed asynchronous policy does; the
others reuse their stale z. This is the one place that cache lives.
"""

from __future__ import annotations

import weakref
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from asyncnav.models.policy import TEMPolicy
from asyncnav.pilots.base import frame_is_new
from asyncnav.spec import POINT_ACTIONS


@torch.no_grad()
def encode_new_frames(
    policy: TEMPolicy, z: torch.Tensor, fresh: np.ndarray, images: np.ndarray
) -> np.ndarray:
    """Re-encode ``z[idx] = policy.encode(images[idx])`` in place for the envs whose frame is
    ``fresh`` (N,) bool; ``images`` (N, 1, n_phi, n_theta) float32. Returns idx (N_new,) int64.
    The one implementation of "the CNN runs once per perception frame"; z and the policy may
    be on another device than the images' CPU."""
    idx = np.flatnonzero(fresh)
    if len(idx):
        rows = torch.from_numpy(idx).to(z.device)
        z[rows] = policy.encode(to_device(images[idx], z.device))
    return idx


def to_device(array: np.ndarray, device: torch.device) -> torch.Tensor:
    """``array`` as a tensor on ``device``: shared with numpy on the CPU, else one copy through
    pinned memory that does not block the host."""
    host = torch.from_numpy(array)
    if device.type == "cpu":
        return host
    return host.pin_memory().to(device, non_blocking=True)


@torch.no_grad()
def policy_action(
    policy: TEMPolicy,
    z: torch.Tensor,
    fresh: np.ndarray,
    obs: Mapping[str, np.ndarray],
    deterministic: bool = True,
    point_action: str = "mode",
) -> np.ndarray:
    """The policy's actions (N, 3) float32 on a vector env's ``obs``, re-encoding the feature
    z (N, F) in place only for the envs whose frame is ``fresh`` (N,) bool (the others reuse
    their stale feature). ``deterministic`` takes the Beta's ``point_action`` ("mode" or
    "mean"), else a sample."""
    encode_new_frames(policy, z, fresh, obs["image"])
    state, aoi = torch.from_numpy(obs["state"]), torch.from_numpy(obs["aoi"][:, 0])
    if deterministic:
        return policy.point_action(z, state, aoi, point_action).numpy()
    return policy.act(z, state, aoi, deterministic=False)[0].numpy()


class LearnedPilot:
    """A TEMPolicy flying a ForestNavVectorEnv: the Beta's ``point_action`` ("mode" or "mean";
    None: the policy's ``default_point_action``, the one its file records) when
    ``deterministic`` (the default), else a sample from it (torch's global RNG).

    The feature cache is per env of the env flown; a new env, a new number of envs or
    :meth:`reset` starts it afresh (every env re-encoded, the policy put in eval mode). With
    ``every_step`` the CNN runs on every env at every call (no cache), as a student trained on
    single observations is queried. With ``fixed_aoi`` (seconds) the TEM is fed that age
    instead of the frame's: a diagnostic of how much the trained policy reads its TEM.
    """

    def __init__(
        self,
        policy: TEMPolicy,
        *,
        deterministic: bool = True,
        every_step: bool = False,
        fixed_aoi: float | None = None,
        point_action: str | None = None,
    ):
        if not isinstance(policy, TEMPolicy):
            raise TypeError(f"LearnedPilot needs a TEMPolicy, got {type(policy).__name__}")
        if fixed_aoi is not None and not (np.isfinite(fixed_aoi) and fixed_aoi >= 0):
            raise ValueError(f"fixed_aoi must be a finite age >= 0 seconds, got {fixed_aoi}")
        if point_action is None:
            point_action = policy.default_point_action
        if point_action not in POINT_ACTIONS:
            raise ValueError(f"point_action must be one of {POINT_ACTIONS}, got {point_action!r}")
        self.policy = policy
        self.deterministic = bool(deterministic)
        self.point_action = point_action
        self.every_step = bool(every_step)
        self.fixed_aoi = None if fixed_aoi is None else float(fixed_aoi)
        self._z: torch.Tensor | None = None
        self._env: weakref.ref | None = None

    def reset(self) -> None:
        """Drop the cached features: the next :meth:`act` encodes every env."""
        self._z, self._env = None, None

    def act(self, obs: Mapping[str, np.ndarray], env: Any) -> np.ndarray:
        """Actions (N, 3) float32 in [-1, 1]; the CNN runs on the envs whose frame is new."""
        n = len(obs["state"])
        same_env = self._env is not None and self._env() is env
        if self._z is None or not same_env or self._z.shape[0] != n:
            self.policy.eval()
            self._z = torch.zeros(n, self.policy.cnn.feature_dim)
            self._env = weakref.ref(env)
            fresh = np.ones(n, dtype=bool)
        elif self.every_step:
            fresh = np.ones(n, dtype=bool)
        else:
            fresh = frame_is_new(env, n)
        if self.fixed_aoi is not None:
            obs = {**obs, "aoi": np.full_like(obs["aoi"], self.fixed_aoi)}
        return policy_action(
            self.policy, self._z, fresh, obs, self.deterministic, self.point_action
        )
