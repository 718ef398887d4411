"""Environment throughput: env-steps/s of the native vector env, one thread and two.

    python benches/bench_env.py [--envs 4096] [--steps 200] [--trunk cylinder | --world FILE]
        [--dynamic-obstacles N] [--vehicle-body X Y Z] [--one-thread]

Async 10 Hz timing (frames really cast), random actions, autoreset on. Both LiDAR patterns:
"grid" (one ray per pillar, 780 rays per frame, the training default) and "mid360" (the
20,000-ray non-repetitive pattern; only the rays that can land in the image are cast). Peak
resident memory of the process is reported after each configuration.
"""

from __future__ import annotations

import argparse
import datetime
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import asyncnav  # noqa: E402
from asyncnav.envs.nav import ForestNavVectorEnv  # noqa: E402

from _timing import machine  # noqa: E402


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def measure(
    envs: int, steps: int, threads: int, lidar: str, repeats: int = 5, **world: object
) -> float:
    """Median env-steps/s over ``repeats`` blocks of ``steps`` steps; ``world``: the
    ``trunk``, ``world``, ``dynamic_obstacles`` and ``vehicle_body`` keywords."""
    asyncnav.set_num_threads(threads)
    venv = ForestNavVectorEnv(envs, seed=0, lidar=lidar, **world)
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.6, (steps, envs, 3)).astype(np.float32)
    for k in range(20):  # warm-up: pools, caches, first frames
        venv.step(actions[k])
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(steps):
            venv.step(actions[k])
        rates.append(envs * steps / (time.perf_counter() - t0))
    venv.close()
    return float(np.median(rates))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--envs", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument(
        "--trunk", choices=["prism", "cylinder"], default="prism", help="the forests' trunks"
    )
    parser.add_argument("--world", help="a world file flown instead of forests")
    parser.add_argument(
        "--dynamic-obstacles", type=int, default=0, help="walkers crossing the route per episode"
    )
    parser.add_argument(
        "--vehicle-body",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="collide as a box of these full sides (m) at the vehicle's attitude",
    )
    parser.add_argument("--one-thread", action="store_true", help="skip the two-thread runs")
    args = parser.parse_args()
    world = {"world": args.world} if args.world else {"trunk": args.trunk}
    world["dynamic_obstacles"] = args.dynamic_obstacles
    if args.vehicle_body:
        world["vehicle_body"] = tuple(args.vehicle_body)
    print(f"# env benchmark, {datetime.date.today()}, {machine()}, {args.envs} envs, async 10 Hz")
    print(f"# worlds: {world}")
    print("| lidar | threads | env-steps/s | per core | two / one | peak RSS MiB |")
    print("|---|---|---|---|---|---|")
    for lidar in ("grid", "mid360"):
        one = measure(args.envs, args.steps, 1, lidar, **world)
        print(f"| {lidar} | 1 | {one:,.0f} | {one:,.0f} | | {peak_rss_mib():.0f} |")
        if args.one_thread:
            continue
        two = measure(args.envs, args.steps, 2, lidar, **world)
        print(
            f"| {lidar} | 2 | {two:,.0f} | {two / 2:,.0f} | {two / one:.2f}x "
            f"| {peak_rss_mib():.0f} |"
        )


if __name__ == "__main__":
    main()
