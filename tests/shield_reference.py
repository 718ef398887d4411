"""A numpy version of the safety filter (asyncnav-shield), the reference its tests compare to.

Written from the description in ``asyncnav.safety``, vectorised over envs and candidates, with
no culling of far points: every return counts. ``p`` is a :class:`~asyncnav.safety.SafetyShield`
whose parameters are read.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from asyncnav.evaluation.evaluate import make_eval_env
from asyncnav.pilots.learned import policy_action


def obstacle_points(p, image, state, aoi):
    """(N, C, 2) horizontal points (m, body frame now) of the nearest return per image column;
    empty columns far away (1e6 m)."""
    theta = p.theta_min + (np.arange(image.shape[-1]) + 0.5) * p.dtheta
    r = image[:, 0].min(axis=1).astype(np.float64)
    far = r >= p.r_max - 1e-3
    x = np.where(far, 1e6, r * np.cos(theta))
    y = np.where(far, 1e6, r * np.sin(theta))
    moved = state[:, 7:9].astype(np.float64) * np.asarray(aoi, np.float64)[:, None]
    return np.stack([x, y], axis=-1) - moved[:, None, :]


def predict_paths(p, v0, commands):
    """Positions (B, K, T, 2) (m, from now) flown from velocity v0 (B, 2) under commands
    (B, K, 2) (m/s), every dt for the horizon."""
    steps = max(1, round(p.horizon / p.dt))
    v = np.broadcast_to(v0[:, None, :], commands.shape).astype(np.float64)
    pos = np.zeros(commands.shape)
    out = np.empty(commands.shape[:2] + (steps, 2))
    for t in range(steps):
        if t * p.dt >= p.delay:
            acc = (commands - v) / p.tau
            norm = np.sqrt((acc**2).sum(axis=-1, keepdims=True))
            v = v + acc * np.minimum(1.0, p.a_max / np.maximum(norm, 1e-12)) * p.dt
        pos = pos + v * p.dt
        out[:, :, t] = pos
    return out


def clearance(p, paths, points, lateral=None, yaw=None):
    """(B, K) least distance of each path (B, K, T, 2) to the points (B, M, 2), and to the
    band's edges where lateral (y - y_goal, B) and yaw (B,) are given."""
    gap = paths[:, :, :, None, :] - points[:, None, None, :, :]
    least = np.sqrt((gap**2).sum(axis=-1)).min(axis=(2, 3))
    if lateral is not None:
        s, c = np.sin(yaw)[:, None, None], np.cos(yaw)[:, None, None]
        y = lateral[:, None, None] + s * paths[..., 0] + c * paths[..., 1]
        least = np.minimum(least, (p.half_width - np.abs(y)).min(axis=2))
    return least


def band_position(state):
    """(y - y_goal (N,), yaw (N,)) from p_rel (body frame) and q (w, x, y, z)."""
    w, x, y, z = (state[:, i].astype(np.float64) for i in range(3, 7))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    row = np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1)
    return -(row * state[:, 0:3].astype(np.float64)).sum(axis=1), yaw


def candidates(p, speed):
    """(B, K, 2) candidate commands (m/s): every direction at every speed fraction, clipped to
    the action box, then a stop."""
    dirs = np.linspace(-math.pi / 2, math.pi / 2, p.n_dirs)
    unit = np.stack([np.cos(dirs), np.sin(dirs)], axis=-1)
    speeds = speed[:, None] * np.asarray(p.speed_fractions)
    moving = (speeds[:, :, None, None] * unit[None, None]).reshape(len(speed), -1, 2)
    box = np.asarray(p.v_max[:2])
    moving = np.clip(moving, -box, box)  # what is checked is what flies
    return np.concatenate([moving, np.zeros((len(speed), 1, 2))], axis=1)


def shield_filter(p, action, image, state, aoi):
    """(safe actions (N, 3) float32, overridden (N,)) as SafetyShield.filter."""
    aoi = np.asarray(aoi, np.float64).reshape(-1)
    points = obstacle_points(p, image, state, aoi)
    lateral = yaw = None
    if p.half_width is not None:
        lateral, yaw = band_position(state)
    command = np.clip(action[:, :2].astype(np.float64), -1.0, 1.0) * np.asarray(p.v_max[:2])
    v0 = state[:, 7:9].astype(np.float64)
    own = clearance(p, predict_paths(p, v0, command[:, None]), points, lateral, yaw)[:, 0]
    overridden = own < p.radius
    out = np.array(action, dtype=np.float32)
    idx = np.flatnonzero(overridden)
    if len(idx) == 0:
        return out, overridden
    cand = candidates(p, np.sqrt((command[idx] ** 2).sum(axis=1)))
    sub = (lambda a: None) if lateral is None else (lambda a: a[idx])
    room = clearance(p, predict_paths(p, v0[idx], cand), points[idx], sub(lateral), sub(yaw))
    safe = room >= p.radius
    safe[:, -1] &= ~safe[:, :-1].any(axis=1)
    cost = ((cand - command[idx, None, :]) ** 2).sum(axis=-1)
    pick = np.where(safe, cost, np.inf).argmin(axis=1)
    pick = np.where(safe.any(axis=1), pick, room.argmax(axis=1))
    chosen = cand[np.arange(len(idx)), pick] / np.asarray(p.v_max[:2])
    out[idx, :2] = np.clip(chosen, -1.0, 1.0)
    return out, overridden


@torch.no_grad()
def record_shielded_flights(policy, shield, envs: int, steps: int, seed: int = 777) -> dict:
    """Observations (image, state, aoi) and the policy's own actions of ``steps`` control steps
    of ``envs`` async flights (density 0.2, 2.5 m/s) flown through ``shield``."""
    env = make_eval_env(envs, seed=seed, timing="async", perception_hz=10.0, density=0.2, speed=2.5)
    obs, _ = env.reset(seed=seed)
    z = torch.zeros(envs, policy.cnn.feature_dim)
    fresh = np.ones(envs, dtype=bool)
    seen = {k: [] for k in ("image", "state", "aoi", "action")}
    for _ in range(steps):
        action = policy_action(policy, z, fresh, obs, True)
        for k in ("image", "state", "aoi"):
            seen[k].append(obs[k].copy())
        seen["action"].append(action)
        safe, _ = shield.filter(action, obs["image"], obs["state"], obs["aoi"])
        obs, _, _, _, info = env.step(safe)
        fresh = info["new_frame"]
    env.close()
    return {k: np.concatenate(v) for k, v in seen.items()}
