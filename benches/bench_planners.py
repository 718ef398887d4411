"""What the privileged planners cost: env-steps/s of the kinodynamic planner flying ForestNav
beside the geometric ForestPlanner in the same run, and one plan's elastic band in Rust beside
its numpy form.

    python benches/bench_planners.py [--trials 64] [--density 0.3] [--speed 4.0] [--repeats 3]

The flights are ``fly_trials`` on one process (``trials`` worlds of seed 777, async timing, as
many envs as trials); env-steps are the control steps of the episodes, planning included. The
band runs 500 iterations on the grid paths of those worlds.
"""

from __future__ import annotations

import argparse
import datetime
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).parents[1] / "tests"))
from band_reference import band_reference  # noqa: E402

import asyncnav  # noqa: E402
from asyncnav.envs.nav import ForestNavVectorEnv  # noqa: E402
from asyncnav.evaluation.trials import fly_trials  # noqa: E402
from asyncnav.pilots import ForestPlanner, KinodynamicPlanner  # noqa: E402
from asyncnav.pilots.trajectory import ClearanceField, resample, smooth_path  # noqa: E402
from asyncnav.threads import thread_counts  # noqa: E402

from _timing import machine, median_seconds  # noqa: E402


def flight_rate(pilot, trials: int, density: float, speed: float) -> tuple[float, float]:
    """(env-steps/s, success rate) of ``pilot`` over ``trials`` worlds."""
    t0 = time.perf_counter()
    results = fly_trials(
        pilot, trials=trials, first=0, stride=1, num_envs=trials, seed=777,
        env_kwargs={"density": density, "v_des": speed},
    )  # fmt: skip
    return results.env_steps / (time.perf_counter() - t0), results.rate(1)


def band_times(trials: int, density: float) -> tuple[float, float]:
    """Median seconds of one 500-iteration band, (Rust, numpy), over the worlds' paths."""
    env = ForestNavVectorEnv(trials, seed=777, trial_streams=(0, 1), density=density)
    env.reset(seed=777)
    planner = KinodynamicPlanner()
    options = {"clearance": 0.65, "floor": 0.5, "iterations": 500}
    rust, numpy_ = [], []
    for n in range(min(trials, 16)):
        plan = planner._forest_plan(env.batch, n)
        field = ClearanceField(plan.clearance, plan.origin, planner.cell)
        raw = resample(planner._grid_path(plan, np.asarray(env.batch.start_goal(n)[0])), 0.1)
        rust.append(median_seconds(lambda r=raw, f=field: smooth_path(r, f, **options), repeats=5))
        numpy_.append(
            median_seconds(lambda r=raw, f=field: band_reference(r, f, **options), repeats=3)
        )
    return statistics.median(rust), statistics.median(numpy_)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=64)
    parser.add_argument("--density", type=float, default=0.3)
    parser.add_argument("--speed", type=float, default=4.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with thread_counts(torch_threads=1):
        rows = {}
        for name, make in (("kinodynamic", KinodynamicPlanner), ("planner", ForestPlanner)):
            runs = [
                flight_rate(make(), args.trials, args.density, args.speed)
                for _ in range(args.repeats)
            ]
            rows[name] = (statistics.median(r for r, _ in runs), runs[0][1])
        rust, numpy_ = band_times(args.trials, args.density)
    today, version = datetime.date.today(), asyncnav.__version__
    print(f"# planner benchmark, {today}, {machine()}, asyncnav {version}")
    print(
        f"{args.trials} worlds of seed 777 at {args.density} /m^2 and {args.speed} m/s, async, "
        f"one process; median of {args.repeats}"
    )
    print("| pilot | env-steps/s | success |\n|---|---|---|")
    for name, (rate, success) in rows.items():
        print(f"| {name} | {rate:,.0f} | {success:.1%} |")
    print(f"ratio kinodynamic / planner: {rows['kinodynamic'][0] / rows['planner'][0]:.2f}")
    print(
        f"elastic band, 500 iterations: Rust {rust * 1e3:.2f} ms, numpy {numpy_ * 1e3:.1f} ms "
        f"({numpy_ / rust:.0f}x)"
    )


if __name__ == "__main__":
    main()
