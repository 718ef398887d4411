"""Evaluation throughput with the policy in the loop: env-steps/s of ``evaluate`` flying the
shipped policy, async 10 Hz perception, the env's default LiDAR, beside the simulator alone.

    python benches/bench_eval.py [--trials 512] [--repeats 3] [--workers 2] [--json]

Each repeat is one whole ``evaluate_trials`` call (worker start-up included) over ``trials``
worlds at Table I's setting; env-steps are the control steps of the scored episodes. The
reference is the same envs (``num_envs``, the default layout) stepped with random actions by
the simulator alone, on every core, in the same run. With ``--json`` only
``{"env_steps_per_s": ...}`` (and the details) is printed.
"""

from __future__ import annotations

import argparse
import datetime
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import asyncnav  # noqa: E402
from asyncnav.envs.nav import ForestNavVectorEnv  # noqa: E402
from asyncnav.evaluation.evaluate import DEFAULT_EVAL_ENVS, evaluate_trials  # noqa: E402
from asyncnav.pilots import make_pilot  # noqa: E402
from asyncnav.spec import NAV_DEFAULTS, TABLE_I_SPEED  # noqa: E402
from asyncnav.threads import available_cores, thread_counts  # noqa: E402

from _timing import machine  # noqa: E402


def policy_rate(trials: int, workers: int, num_envs: int) -> tuple[float, float]:
    """(env-steps/s, wall s) of one evaluation of the shipped policy."""
    pilot = make_pilot("pretrained")
    t0 = time.perf_counter()
    results = evaluate_trials(
        pilot, trials=trials, seed=12345, workers=workers, num_envs=num_envs, timing="async"
    )
    wall = time.perf_counter() - t0
    return results.env_steps / wall, wall


def simulator_rate(num_envs: int, steps: int = 200) -> float:
    """env-steps/s of the simulator alone (random actions, every core), the same envs."""
    env = ForestNavVectorEnv(num_envs, seed=0, timing="async", v_des=TABLE_I_SPEED)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-0.3, 0.6, (steps, num_envs, 3)).astype(np.float32)
    for k in range(10):
        env.step(actions[k])
    t0 = time.perf_counter()
    for k in range(steps):
        env.step(actions[k])
    rate = num_envs * steps / (time.perf_counter() - t0)
    env.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=512)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, default=available_cores())
    parser.add_argument("--num-envs", type=int, default=DEFAULT_EVAL_ENVS)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    with thread_counts(torch_threads=1):
        runs = [policy_rate(args.trials, args.workers, args.num_envs) for _ in range(args.repeats)]
        sim = statistics.median(simulator_rate(args.num_envs) for _ in range(3))
    rate = statistics.median(r for r, _ in runs)
    wall = statistics.median(w for _, w in runs)
    result = {
        "env_steps_per_s": rate,
        "simulator_env_steps_per_s": sim,
        "ratio_to_simulator": rate / sim,
        "wall_s": wall,
        "trials": args.trials,
        "workers": args.workers,
        "num_envs": args.num_envs,
        "lidar": NAV_DEFAULTS["lidar"],
        "cores": available_cores(),
    }
    if args.json:
        print(json.dumps(result))
        return
    print(
        f"# eval benchmark, {datetime.date.today()}, {machine()}, asyncnav {asyncnav.__version__}"
    )
    print(
        f"shipped policy, async 10 Hz, {result['lidar']} LiDAR, {args.trials} trials, "
        f"{args.workers} workers, {args.num_envs} envs; median of {args.repeats}"
    )
    print("| what | env-steps/s | wall s |\n|---|---|---|")
    print(f"| evaluate (policy in the loop) | {rate:,.0f} | {wall:.1f} |")
    print(f"| simulator alone, random actions | {sim:,.0f} | |")
    print(f"ratio: {rate / sim:.2f}")


if __name__ == "__main__":
    main()
