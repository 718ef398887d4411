"""Closed loop over ROS 2 against the same flights in process.

    python benches/bench_ros2.py [--trials 100] [--seed 2024] [--policy pretrained] [--json]

Flies trials 0..N-1 of ``--seed`` (Table I's setting: 0.2 obstacles/m^2, 2.5 m/s, the
Mid-360-like LiDAR at 10 Hz with its 5-30 ms latency) three ways: the flight runtime called
in process (:func:`asyncnav.deploy.simflight.fly_in_process`), the simulator node and the
policy node in one process over Fast DDS, and the policy node in a second process
(``asyncnav ros2 run``). Prints the success rate of each, how many flights ended as in
process, the AoI the policy saw over DDS (p50 / p99 / max) and the wall time per flight.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _timing import machine  # noqa: E402

DENSITY, SPEED = 0.2, 2.5


def in_process(policy: str, seed: int, trials: int) -> list[str]:
    from asyncnav.deploy.runtime import FlightRuntime, RuntimeConfig
    from asyncnav.deploy.simflight import SimulatedFlight, fly_in_process

    runtime = FlightRuntime(policy, RuntimeConfig(desired_speed=SPEED))
    outcomes = []
    for t in range(trials):
        flight = SimulatedFlight(seed=seed, trial=t, density=DENSITY, speed=SPEED)
        # A new runtime per flight would reload the policy; the clock going back between
        # flights resets the runtime's state instead, as over ROS 2.
        outcomes.append(fly_in_process(runtime, flight).outcome)
    return outcomes


def over_ros(policy: str, seed: int, trials: int, two_processes: bool):
    import rclpy

    from asyncnav.ros2 import spin_each
    from asyncnav.ros2.policy_node import PolicyNode
    from asyncnav.ros2.sim_node import SimNode

    rclpy.init()
    nodes, server = [], None
    try:
        sim = SimNode(range(trials), seed=seed, density=DENSITY, speed=SPEED)
        nodes.append(sim)
        if two_processes:
            server = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "asyncnav.cli",
                    "ros2",
                    "run",
                    "--policy",
                    policy,
                    "--ros-args",
                    "-p",
                    "trigger:=odometry",
                    "-p",
                    f"desired_speed:={SPEED}",
                ],
                env={**os.environ, "OMP_NUM_THREADS": "1"},
            )
            deadline = time.monotonic() + 60
            while sim.count_subscribers(sim.topics["odometry_topic"]) == 0:
                if time.monotonic() > deadline or server.poll() is not None:
                    raise RuntimeError("the policy node did not come up")
                time.sleep(0.2)
        else:
            nodes.append(PolicyNode(policy=policy, trigger="odometry", desired_speed=SPEED))
        executors = spin_each(nodes)
        results = sim.run()
        for executor in executors:
            executor.shutdown()
        return [r.outcome for r in results], np.asarray(sim.aois), sim.resends
    finally:
        if server is not None:
            server.terminate()
            server.wait(timeout=30)
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--seed", type=int, default=2024)
    parser.add_argument("--policy", default="pretrained")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)
    print(
        f"# {machine()}, {datetime.date.today()}, policy {args.policy}, seed {args.seed}, "
        f"{args.trials} trials at {DENSITY} /m^2 and {SPEED} m/s"
    )
    print(
        f"{'how':<22} {'success':>8} {'as in process':>14} {'AoI p50/p99/max ms':>20} "
        f"{'resends':>8} {'s/flight':>9}",
        flush=True,
    )
    summary, reference = {}, None
    modes = (("in process", None), ("ROS 2, one process", False), ("ROS 2, two processes", True))
    for name, two in modes:
        t0 = time.perf_counter()
        if two is None:
            outcomes, aois, resends = in_process(args.policy, args.seed, args.trials), None, 0
            reference = outcomes
        else:
            outcomes, aois, resends = over_ros(args.policy, args.seed, args.trials, two)
        wall = time.perf_counter() - t0
        success = float(np.mean([o == "goal" for o in outcomes]))
        same = sum(a == b for a, b in zip(outcomes, reference, strict=True))
        aoi = (
            ""
            if aois is None
            else "/".join(
                f"{1e3 * v:.0f}"
                for v in (np.nanpercentile(aois, 50), np.nanpercentile(aois, 99), np.nanmax(aois))
            )
        )
        print(
            f"{name:<22} {success:8.3f} {same:>14} {aoi:>20} {resends:>8} "
            f"{wall / args.trials:9.2f}",
            flush=True,
        )
        summary[name] = {"success_rate": success, "same_outcome": same, "resends": resends}
    if args.json:
        print(json.dumps(summary))


if __name__ == "__main__":
    main()
