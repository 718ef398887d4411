"""Fly single ForestNav episodes with a pilot and save pictures of them."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from asyncnav.envs.nav import ForestNavEnv
from asyncnav.envs.render import write_gif, write_png
from asyncnav.pilots import Pilot, as_pilot
from asyncnav.spec import OUTCOME_NAMES


def fly(
    pilot: Pilot | Any,
    seed: int = 0,
    out_dir: str | Path | None = ".",
    gif: bool = True,
    **env_kwargs: Any,
) -> dict:
    """Fly one episode of a :class:`~asyncnav.envs.nav.ForestNavEnv` (``env_kwargs``) with
    ``pilot`` (a Pilot, or what :func:`~asyncnav.pilots.as_pilot` adapts); unless ``out_dir``
    is None write ``flight.png`` (and ``flight.gif``, a frame every 10 control steps) there.

    Returns outcome (its name), steps, return, path_length (m), mean_speed (m/s), mean_aoi
    (s) and the last rendered frame (H, W, 3) uint8 as ``"frame"``.
    """
    pilot = as_pilot(pilot)
    env = ForestNavEnv(render_mode="rgb_array", **env_kwargs)
    obs, _ = env.reset(seed=seed)
    pilot.reset()
    frames = [env.render()] if gif else []
    steps, total = 0, 0.0
    while True:
        batch = {k: v[None] for k, v in obs.items()}
        obs, reward, terminated, truncated, info = env.step(pilot.act(batch, env.vector)[0])
        steps += 1
        total += reward
        if gif and steps % 10 == 0:
            frames.append(env.render())
        if terminated or truncated:
            break
    last = env.render()
    env.close()
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        write_png(last, out_dir / "flight.png")
        if gif:
            write_gif(frames + [last], out_dir / "flight.gif", fps=10)
    return {
        "outcome": OUTCOME_NAMES[int(info["outcome"])],
        "steps": steps,
        "return": total,
        "path_length": float(info["path_length"]),
        "mean_speed": float(info["mean_speed"]),
        "mean_aoi": float(info["mean_aoi"]),
        "frame": last,
    }


def flights_picture(
    pilot: Pilot | Any,
    seeds: Sequence[int],
    out: str | Path,
    columns: int = 2,
    **env_kwargs: Any,
) -> list[dict]:
    """Fly one episode per seed (:func:`fly`, no files) and tile their last frames (rows of
    ``columns``) into one PNG at ``out``; returns the flights' results without their frames."""
    pilot = as_pilot(pilot)
    results = [fly(pilot, seed=s, out_dir=None, gif=False, **env_kwargs) for s in seeds]
    frames = [r.pop("frame") for r in results]
    blank = np.full_like(frames[0], 255)
    rows = []
    for i in range(0, len(frames), columns):
        row = frames[i : i + columns]
        row += [blank] * (columns - len(row))
        rows.append(np.concatenate(row, axis=1))
    write_png(np.concatenate(rows, axis=0), out)
    return results
