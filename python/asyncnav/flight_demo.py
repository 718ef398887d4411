"""Fly one episode of ``asyncnav/ForestNav-v0`` with a scripted reactive pilot and save it.

The pilot is not the learned policy (that is issue 6's job): it steers toward the goal and away
from the nearest returns of the (stale, 10 Hz) pseudo-image, which shows what the observation
holds and how the environment ends an episode.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from asyncnav.envs.nav import OUTCOMES, ForestNavEnv
from asyncnav.envs.render import write_gif, write_png


def _heading_from_body(q: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) taking body-frame vectors to the heading frame (yaw removed)."""
    w, x, y, z = q / np.linalg.norm(q)
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    yaw = np.arctan2(r[1, 0], r[0, 0])
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]]) @ r


def reactive_action(obs: dict[str, np.ndarray], grid_theta_min: float = -np.pi / 2) -> np.ndarray:
    """Goal attraction plus repulsion from near pixels of the image, as an action in [-1, 1].

    The state's p_rel is in the body frame, which tilts with the vehicle; the command is in the
    heading frame, so p_rel is rotated there first.
    """
    p_rel = _heading_from_body(obs["state"][3:7]) @ obs["state"][:3]
    v_des = float(obs["state"][16])
    # Rows 0..8 look 10 deg or more above the body's horizon (phi <= 80 deg): the prisms are
    # there, the ground (which a forward pitch brings into the lower rows) is not.
    image = obs["image"][0, :9]  # ranges, m
    n_theta = image.shape[1]
    theta = grid_theta_min + (np.arange(n_theta) + 0.5) * np.pi / n_theta
    # Follow the gap: the clearance of a column is the nearest return within +-3 columns
    # (+-9 deg, the vehicle's width at a few metres); prefer clear columns near the goal.
    column = image.min(axis=0)
    clearance = np.array([column[max(0, k - 3) : k + 4].min() for k in range(n_theta)])
    goal_theta = np.arctan2(p_rel[1], p_rel[0])
    score = np.minimum(clearance, 6.0) - 2.0 * np.abs(theta - goal_theta)
    best = int(np.argmax(score))
    heading = theta[best] if abs(goal_theta) < np.pi / 2 else goal_theta
    direction = np.array([np.cos(heading), np.sin(heading)])
    speed = v_des * float(np.clip((clearance[best] - 0.5) / 2.5, 0.2, 1.0))
    cmd = np.array([direction[0] * speed, direction[1] * speed, np.clip(p_rel[2], -0.5, 0.5)])
    return np.clip(cmd / np.array([5.0, 5.0, 2.0]), -1, 1).astype(np.float32)


def fly(seed: int = 0, out_dir: str | Path = ".", gif: bool = True, **env_kwargs) -> dict:
    """Fly one episode; write ``flight.png`` (and ``flight.gif``) into ``out_dir``."""
    env = ForestNavEnv(render_mode="rgb_array", **env_kwargs)
    obs, _ = env.reset(seed=seed)
    frames = [env.render()]
    steps, total = 0, 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(reactive_action(obs))
        steps += 1
        total += reward
        if gif and steps % 10 == 0:
            frames.append(env.render())
        if terminated or truncated:
            break
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_png(env.render(), out_dir / "flight.png")
    if gif:
        write_gif(frames, out_dir / "flight.gif", fps=10)
    return {
        "outcome": OUTCOMES[int(info["outcome"])],
        "steps": steps,
        "return": total,
        "path_length": float(info["path_length"]),
        "mean_speed": float(info["mean_speed"]),
        "mean_aoi": float(info["mean_aoi"]),
    }
