"""Print the learning curve of a training run from its TensorBoard logs.

    python benches/training_curve.py RUN_DIR [--points 12]

One row per sampled PPO update: env steps, curriculum stage, success rate over the last 200
episodes, collision rate and mean speed of the episodes that ended in that rollout, and the
end-to-end training throughput with the simulator's share of wall time.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

TAGS = ("stage", "success_rate", "collision_rate", "mean_speed", "env_steps_per_s", "sim_fraction")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run", type=Path)
    parser.add_argument("--points", type=int, default=12)
    args = parser.parse_args()
    acc = EventAccumulator(str(args.run / "tb"))
    acc.Reload()
    series = {t: acc.Scalars(f"train/{t}") for t in TAGS}
    n = len(series["stage"])
    if n == 0:
        raise SystemExit(f"no training scalars under {args.run / 'tb'}")
    first, last = series["stage"][0].wall_time, series["stage"][-1].wall_time
    print(
        f"# {args.run}: {n} updates, {series['stage'][-1].step:,} env steps, "
        f"{(last - first) / 60:.1f} min of wall time"
    )
    print(
        "| env steps | stage | success (last 200) | collisions | mean speed m/s | "
        "env-steps/s | sim share |"
    )
    print("|---|---|---|---|---|---|---|")
    picks = sorted({round(k * (n - 1) / max(args.points - 1, 1)) for k in range(args.points)})
    for i in picks:
        row = {t: series[t][i].value for t in TAGS}
        print(
            f"| {series['stage'][i].step:,} | {'I ideal' if row['stage'] < 0.5 else 'II async'} "
            f"| {row['success_rate']:.3f} | {row['collision_rate']:.2f} | "
            f"{row['mean_speed']:.2f} | {row['env_steps_per_s']:,.0f} | "
            f"{row['sim_fraction']:.2f} |"
        )


if __name__ == "__main__":
    main()
