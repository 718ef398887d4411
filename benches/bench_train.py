"""End-to-end PPO throughput: env-steps/s of the from-scratch recipe per curriculum stage.

    python benches/bench_train.py [--json] [--updates 4] [--recipe ppo-scratch | --config F]

Runs the recipe's trainer (its envs, network and PPO settings) for one warm-up update and
``--updates`` timed ones in each stage, rollout and update included, and prints the median
env-steps/s with the split of wall time (simulation, rollout inference, update) per stage.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from asyncnav.learning.trainer import TrainConfig, Trainer  # noqa: E402
from asyncnav.recipes import ppo_recipe_path  # noqa: E402

from _timing import machine  # noqa: E402

STAGE_KEYS = ("stage_i_env_steps_per_s", "stage_ii_env_steps_per_s")


def stage_figures(config: TrainConfig, stage: int, updates: int) -> dict[str, float]:
    """Median throughput and wall-time shares of ``updates`` updates of ``stage`` alone."""
    spec = config.curriculum()[stage]
    one = dataclasses.replace(
        spec, env_steps=(updates + 1) * config.num_envs * config.rollout_steps
    )
    # From random weights: no start policy, so no anchor to it and no critic-only warm-up.
    ppo = {**config.ppo, "anchor_kl": 0.0}
    cfg = dataclasses.replace(
        config,
        stages=[dataclasses.asdict(one)],
        init_policy=None,
        ppo=ppo,
        critic_warmup_updates=0,
    )
    trainer = Trainer(cfg, log=False)
    trainer.update_once()  # warm-up: thread pools, first frames, allocator
    runs = [trainer.update_once() for _ in range(updates)]
    keys = ("env_steps_per_s", "sim_fraction", "policy_fraction", "update_fraction")
    return {k: statistics.median(r[k] for r in runs) for k in keys}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--recipe", default="ppo-scratch", help="a shipped PPO recipe")
    source.add_argument("--config", help="a TrainConfig file instead of a recipe")
    parser.add_argument("--updates", type=int, default=4)
    parser.add_argument("--device", default=None, help="the learner's device (the recipe's)")
    parser.add_argument("--stage", type=int, choices=(1, 2), help="measure this stage only")
    parser.add_argument("--envs", type=int, help="envs instead of the recipe's")
    parser.add_argument("--rollout-steps", type=int, help="rollout length instead of the recipe's")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    config = TrainConfig.from_file(args.config or ppo_recipe_path(args.recipe))
    with tempfile.TemporaryDirectory() as out:
        config = dataclasses.replace(config, out_dir=out)
        for field, value in (
            ("device", args.device),
            ("num_envs", args.envs),
            ("rollout_steps", args.rollout_steps),
        ):
            if value is not None:
                config = dataclasses.replace(config, **{field: value})
        count = len(config.curriculum())
        if args.stage and args.stage > count:
            parser.error(f"--stage {args.stage}: the config has {count} stage(s)")
        stages = [args.stage - 1] if args.stage else list(range(min(count, 2)))
        figures = [stage_figures(config, k, args.updates) for k in stages]
    names = [("I (ideal)", "II (async)")[k] for k in stages]
    keys = [STAGE_KEYS[k] for k in stages]
    result = {key: round(f["env_steps_per_s"]) for key, f in zip(keys, figures, strict=True)}
    if args.json:
        print(json.dumps(result))
        return
    print(f"# {machine()}, {datetime.date.today()}, {args.config or 'recipe ' + args.recipe}")
    print("| stage | env-steps/s | simulation | rollout inference | update |")
    print("|---|---|---|---|---|")
    for name, f in zip(names, figures, strict=True):
        print(
            f"| {name} | {f['env_steps_per_s']:,.0f} | {f['sim_fraction']:.2f} | "
            f"{f['policy_fraction']:.2f} | {f['update_fraction']:.2f} |"
        )


if __name__ == "__main__":
    main()
