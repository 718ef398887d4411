"""A scripted gap-following pilot that sees exactly what the policy sees.

It reads the pseudo-image and the state of a ForestNav observation, so every action it takes is
one a network could learn from the same inputs; that is what makes it a teacher for behaviour
cloning (see :mod:`asyncnav.learning.imitation`). It is also a baseline for the evaluation
tables: a reactive planner without learning.

Per image column (azimuth theta_c in the body frame) the clearance is the nearest return over
the rows. A return at range r blocks every direction within asin(clearance_radius / r) of it,
because a vehicle of that radius flying along such a direction would pass closer than its
radius to the return. Among directions whose free distance reaches the look-ahead, the pilot
takes the one nearest the goal bearing (plus a cost for turning away from its previous
command); if none does, one free for half of it, slower; else the freest one, slowly. Height
follows the z of the body-frame goal offset.

Variants that measured worse on the tuning worlds and were left out: height and
bearing in the heading frame instead of the (tilted) body frame; a push away from the nearest
return within 0.9-1.6 m (fewer collisions, but stalls); a cap on how far off the nose it flies.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from asyncnav.spec import DEFAULT_GRID, DESIRED_SPEED, STATE, STATE_DIM, V_MAX


@dataclass(frozen=True)
class GapFollower:
    """Parameters of the pilot (m, s, rad). Defaults suit ForestNav's default PillarGrid."""

    theta_min: float = DEFAULT_GRID.theta_min
    dtheta: float = DEFAULT_GRID.dtheta
    #: Vehicle radius plus margin: how close to a return the pilot lets its path pass.
    clearance_radius: float = 0.75
    #: Free distance wanted ahead, as seconds of flight at the desired speed (at least 2 m).
    look_ahead_s: float = 1.5
    #: Cost per radian of turning away from the previous command's direction, relative to
    #: one per radian away from the goal: keeps the pilot from flipping between two gaps.
    hysteresis: float = 0.5
    #: Gain from height error (m) to vertical speed (m/s).
    height_gain: float = 1.5
    #: Action scale of the env (heading-frame m/s per unit action).
    v_max: tuple[float, float, float] = V_MAX

    def reset(self) -> None:
        """Nothing to forget: the pilot keeps no state between steps."""

    def act(self, obs: Any, env: Any = None) -> np.ndarray:
        """Actions (N, 3) float32 in [-1, 1] for the latest observation ``obs`` of a
        ForestNavVectorEnv (the env is not read: the pilot sees only what the policy sees).

        Called as ``act(image, state)`` with arrays, it is :meth:`actions` (deprecated)."""
        if isinstance(obs, Mapping):
            return self.actions(obs["image"], obs["state"])
        warnings.warn(
            "GapFollower.act(image, state) is deprecated: call GapFollower.actions(image, "
            "state), or act(obs, env) with the env's observation dict",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.actions(obs, env)

    def act_in(self, env: Any, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """Deprecated spelling of :meth:`act` (arguments swapped)."""
        warnings.warn(
            "act_in(env, obs) is deprecated: use act(obs, env) (asyncnav.pilots.GapFollower)",
            DeprecationWarning,
            stacklevel=2,
        )
        if type(self).act is not GapFollower.act:
            # A subclass that overrides the array form act(image, state) keeps being called.
            return self.act(obs["image"], obs["state"])
        return self.actions(obs["image"], obs["state"])

    def actions(self, image: np.ndarray, state: np.ndarray) -> np.ndarray:
        """image (N, 1, n_phi, n_theta) ranges in m, state (N, 17) (layout
        :data:`asyncnav.spec.STATE`) -> actions (N, 3) float32 in [-1, 1]."""
        image = np.asarray(image, dtype=np.float64)
        state = np.asarray(state, dtype=np.float64)
        if image.ndim != 4 or state.ndim != 2 or state.shape[1] != STATE_DIM:
            raise ValueError(
                f"expected image (N, 1, n_phi, n_theta) and state (N, {STATE_DIM}), got "
                f"{image.shape} and {state.shape}"
            )
        n_theta = image.shape[-1]
        theta = self.theta_min + (np.arange(n_theta) + 0.5) * self.dtheta  # (C,)
        clearance = image[:, 0].min(axis=1)  # (N, C): nearest return per azimuth column
        # free[n, c] = min over returns c' that block direction c of their range.
        half_width = np.arcsin(np.clip(self.clearance_radius / clearance, 0.0, 1.0))  # (N, C')
        gap = np.abs(theta[:, None] - theta[None, :])  # (C, C')
        blocks = gap[None] <= half_width[:, None, :] + 0.5 * self.dtheta  # (N, C, C')
        free = np.where(blocks, clearance[:, None, :], np.inf).min(axis=2)  # (N, C)

        p_rel, v_des = state[:, STATE.goal_offset], state[:, DESIRED_SPEED]
        bearing = np.arctan2(p_rel[:, 1], p_rel[:, 0])  # (N,)
        need = np.maximum(2.0, self.look_ahead_s * v_des)  # (N,)
        a_prev = state[:, STATE.previous_action][:, :2] * np.asarray(self.v_max[:2])
        moving = np.linalg.norm(a_prev, axis=1) > 0.1
        previous = np.arctan2(a_prev[:, 1], a_prev[:, 0])
        cost = np.abs(theta[None, :] - bearing[:, None]) + self.hysteresis * moving[:, None] * (
            np.abs(theta[None, :] - previous[:, None])
        )
        # Nearest the goal among directions free for the whole look-ahead; else for half of
        # it (slower); else the freest direction.
        choice = free.argmax(axis=1)
        for fraction in (0.5, 1.0):
            ok = free >= fraction * need[:, None]
            pick = np.where(ok, cost, np.inf).argmin(axis=1)
            choice = np.where(ok.any(axis=1), pick, choice)
        rows = np.arange(len(state))
        heading = theta[choice]
        speed = v_des * np.clip(free[rows, choice] / need, 0.25, 1.0)
        speed = np.minimum(speed, np.linalg.norm(p_rel[:, :2], axis=1) * 2.0 + 0.5)
        # A goal behind the image's half plane (overshot while dodging near it): back straight
        # towards it, slowly, through the space just flown.
        behind = np.abs(bearing) > np.pi / 2
        heading = np.where(behind, bearing, heading)
        speed = np.where(behind, np.minimum(speed, 1.0), speed)
        vx, vy = speed * np.cos(heading), speed * np.sin(heading)
        vz = np.clip(self.height_gain * p_rel[:, 2], -1.0, 1.0)
        action = np.stack([vx, vy, vz], axis=1) / np.asarray(self.v_max)
        return np.clip(action, -1.0, 1.0).astype(np.float32)
