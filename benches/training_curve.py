"""Print the learning curve of a training run from its TensorBoard logs.

    python benches/training_curve.py RUN_DIR [--points 12]

One row per sampled PPO update: env steps, training time (each update's env steps over its
env-steps/s, summed: the time between sittings of a resumed run is not counted), curriculum stage
(its timing, from the run's config.json), success rate over the stage's success window, the
collision and band-limit rates, mean return, mean speed and mean AoI of the episodes that ended
in that rollout, the critic's
explained variance, the policy's entropy and the end-to-end throughput. A resumed run logs the
updates after its last checkpoint again: each env step keeps the value logged last.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

TAGS = (
    "stage",
    "success_rate",
    "collision_rate",
    "limit_rate",
    "mean_return",
    "mean_speed",
    "mean_aoi",
    "explained_variance",
    "entropy",
    "env_steps_per_s",
)


def stage_names(run: Path) -> list[str]:
    """Each curriculum stage's timing, from the run's config (the two-stage default without)."""
    try:
        config = json.loads((run / "config.json").read_text())
    except (OSError, ValueError):
        return ["ideal", "async"]
    if config.get("stages"):
        return [stage["timing"] for stage in config["stages"]]
    return list(config.get("stage_timings", ["ideal", "async"]))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run", type=Path)
    parser.add_argument("--points", type=int, default=12)
    args = parser.parse_args()
    acc = EventAccumulator(str(args.run / "tb"))
    acc.Reload()
    available = set(acc.Tags().get("scalars", []))
    # Keyed by env step, so a tag first logged in a later sitting and a resumed run's repeated
    # updates line up with the rest.
    series = {
        t: {e.step: e.value for e in acc.Scalars(f"train/{t}")}
        for t in TAGS
        if f"train/{t}" in available
    }
    steps = sorted(series.get("stage", {}))
    if not steps:
        raise SystemExit(f"no training scalars under {args.run / 'tb'}")
    minutes = training_minutes(steps, series.get("env_steps_per_s", {}))
    names = stage_names(args.run)
    n = len(steps)
    print(f"# {args.run}: {n} updates, {steps[-1]:,} env steps, {minutes[-1]:.1f} min of training")
    print(
        "| env steps | training min | stage | success | collisions | limits | mean return | "
        "mean speed m/s | mean AoI ms | explained var. | entropy | env-steps/s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    picks = sorted({round(k * (n - 1) / max(args.points - 1, 1)) for k in range(args.points)})

    def value(tag: str, step: int, fmt: str, scale: float = 1.0) -> str:
        found = series.get(tag, {}).get(step)
        return "-" if found is None else format(found * scale, fmt)

    for i in picks:
        step = steps[i]
        stage = int(series["stage"][step])
        name = names[stage] if stage < len(names) else str(stage)
        print(
            f"| {step:,} | {minutes[i]:.1f} | {stage + 1} {name} | "
            f"{value('success_rate', step, '.3f')} | {value('collision_rate', step, '.2f')} | "
            f"{value('limit_rate', step, '.2f')} | {value('mean_return', step, '.1f')} | "
            f"{value('mean_speed', step, '.2f')} | {value('mean_aoi', step, '.0f', 1000.0)} | "
            f"{value('explained_variance', step, '.2f')} | {value('entropy', step, '.2f')} | "
            f"{value('env_steps_per_s', step, ',.0f')} |"
        )


def training_minutes(steps: list[int], rate: dict[int, float]) -> list[float]:
    """Cumulative training time in minutes at each logged env step: each update's env steps
    over its logged env-steps/s (the first update's steps counted from 0)."""
    total, out, before = 0.0, [], 0
    for step in steps:
        per_s = rate.get(step, 0.0)
        total += (step - before) / per_s / 60.0 if per_s > 0 else 0.0
        out.append(total)
        before = step
    return out


if __name__ == "__main__":
    main()
