"""Replaying a recorded flight through the runtime: the commands it would have sent.

The runtime meets the bag's messages in the order they were received: each cloud at its
arrival time (the bag's receive stamp) with its measurement stamp, each odometry message at
its stamp followed by a decision at that time (the policy node's ``trigger: odometry``).
Writes the decisions (CSV), a summary (JSON) and a picture (AoI over time, the replayed
commands beside the recorded ones, a few pseudo-images).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from asyncnav.deploy.log import read_decision_log
from asyncnav.deploy.runtime import FlightRuntime, RuntimeConfig
from asyncnav.files import write_text_atomically


def replay(flight, policy, out: str | Path, config: RuntimeConfig | None = None) -> dict[str, Any]:
    """Run ``policy`` on a :class:`~asyncnav.ros2.bag.RecordedFlight`; write
    ``decisions.csv``, ``summary.json`` and ``replay.png`` into ``out``; return the summary."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    images = []
    with FlightRuntime(policy, config, log=out / "decisions.csv") as runtime:
        clouds = iter(flight.clouds)
        goals = iter(flight.goals)
        next_cloud, next_goal = next(clouds, None), next(goals, None)
        for odometry in flight.odometry:
            while next_goal is not None and next_goal[0] <= odometry.stamp:
                runtime.set_goal(next_goal[1])
                next_goal = next(goals, None)
            while next_cloud is not None and next_cloud[1] <= odometry.stamp + 1e-9:
                stamp, arrival, points = next_cloud
                if runtime.on_cloud(points, stamp, max(arrival, stamp)) and len(images) < 3:
                    images.append((stamp, runtime.latest_image()))
                next_cloud = next(clouds, None)
            runtime.on_odometry(odometry)
            runtime.step(odometry.stamp)
        counters = dict(runtime.counters)
    log = read_decision_log(out / "decisions.csv")
    summary = _summary(log, counters, flight.commands)
    write_text_atomically(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    _picture(log, flight.commands, images, out / "replay.png")
    return summary


def _summary(log: dict[str, np.ndarray], counters: dict, recorded: np.ndarray) -> dict[str, Any]:
    aoi = log["aoi"][np.isfinite(log["aoi"])]
    summary: dict[str, Any] = {
        "decisions": len(log["stamp"]),
        "duration_s": float(log["stamp"][-1] - log["stamp"][0]) if len(log["stamp"]) else 0.0,
        "aoi_p50_s": float(np.percentile(aoi, 50)) if aoi.size else None,
        "aoi_p99_s": float(np.percentile(aoi, 99)) if aoi.size else None,
        "overrides": {
            k: int(v)
            for k, v in zip(*np.unique(log["override"], return_counts=True), strict=True)
            if k
        },
        "counters": {k: int(v) for k, v in counters.items()},
    }
    if len(recorded):
        keys = np.round(log["stamp"] * 1e6).astype(np.int64)
        index = {k: i for i, k in enumerate(keys)}
        pairs = [
            (index[k], j)
            for j, k in enumerate(np.round(recorded[:, 0] * 1e6).astype(np.int64))
            if k in index
        ]
        if pairs:
            mine = np.column_stack([log[f"cmd_world_{c}"] for c in "xyz"])[[i for i, _ in pairs]]
            theirs = recorded[[j for _, j in pairs], 1:]
            summary["recorded_commands_matched"] = len(pairs)
            summary["max_abs_command_difference_m_s"] = float(np.abs(mine - theirs).max())
    return summary


def _picture(log, recorded: np.ndarray, images, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from asyncnav.files import write_atomically

    t0 = log["stamp"][0] if len(log["stamp"]) else 0.0
    fig = plt.figure(figsize=(10, 7))
    grid = fig.add_gridspec(3, 3)
    ax = fig.add_subplot(grid[0, :])
    ax.plot(log["stamp"] - t0, log["aoi"] * 1e3, lw=0.8)
    ax.set_ylabel("AoI (ms)")
    ax = fig.add_subplot(grid[1, :])
    for c, colour in zip("xyz", ("C0", "C1", "C2"), strict=True):
        ax.plot(log["stamp"] - t0, log[f"cmd_world_{c}"], colour, lw=0.9, label=f"v{c} replayed")
    if len(recorded):
        for k, colour in zip(range(1, 4), ("C0", "C1", "C2"), strict=True):
            ax.plot(recorded[:, 0] - t0, recorded[:, k], colour, ls=":", lw=1.2)
    ax.set_ylabel("command (m/s, world)")
    ax.set_xlabel("time (s); dotted: recorded")
    ax.legend(loc="upper right", fontsize=7)
    for i, (stamp, image) in enumerate(images):
        ax = fig.add_subplot(grid[2, i])
        ax.imshow(image, cmap="viridis_r", aspect="auto")
        ax.set_title(f"pseudo-image at {stamp - t0:.2f} s", fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout()
    write_atomically(path, lambda f: fig.savefig(f, format="png", dpi=100))
    plt.close(fig)
