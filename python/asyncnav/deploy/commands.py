"""The deployment commands of the ``asyncnav`` command line: ``export``, ``ros2 run``,
``ros2 sim`` and ``replay``."""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable


def add_export(command: Callable[..., argparse.ArgumentParser]) -> None:
    """Add ``asyncnav export`` through ``command(name, help)`` (the main parser's maker)."""
    p = command(
        "export",
        "write a policy's perception and control networks as ONNX, with their metadata",
    )
    p.add_argument(
        "--policy",
        default="pretrained",
        help="a shipped policy's name, a policy file or a training checkpoint",
    )
    p.add_argument(
        "--out",
        required=True,
        help="folder for perception.onnx, control.onnx, "
        "policy.json (files of an earlier export there are replaced)",
    )
    p.add_argument("--opset", type=int, help="ONNX opset (default: the exporter's current one)")
    p.add_argument(
        "--no-check",
        action="store_true",
        help="skip the parity check of the graphs against torch on a flown forest",
    )


def export(args: argparse.Namespace) -> int:
    from asyncnav.deploy.export import export_onnx
    from asyncnav.deploy.parity import parity

    metadata = export_onnx(args.policy, args.out, opset=args.opset)
    print(f"wrote {metadata.parent}: perception.onnx, control.onnx, {metadata.name}")
    if not args.no_check:
        errors = parity(args.policy, metadata.parent)
        print("max abs difference to torch, onnxruntime:", json.dumps(errors))
    return 0


def split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """(asyncnav's arguments, ROS's): everything from ``--ros-args`` on is rclpy's, as ROS
    command lines have it."""
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        return argv[:i], argv[i:]
    return argv, []


def require_ros2(who: str) -> None:
    """ImportError naming the install command unless rclpy and rosbags are importable."""
    import importlib.util

    missing = [m for m in ("rclpy", "rosbags") if importlib.util.find_spec(m) is None]
    if missing:
        raise ImportError(
            f"{who} needs {', '.join(missing)}; install them with: pip install 'asyncnav[ros2]'"
        )


def add_ros2(command: Callable[..., argparse.ArgumentParser]) -> None:
    """Add ``asyncnav ros2 run|sim`` and ``asyncnav replay``."""
    from asyncnav.spec import NAV_DEFAULTS, TABLE_I_SPEED

    ros2 = command("ros2", "fly a policy over ROS 2: the policy node (run) or a simulator (sim)")
    modes = ros2.add_subparsers(dest="ros2_command", metavar="MODE", required=True)
    run = modes.add_parser(
        "run",
        help="the policy node: PointCloud2 + Odometry + goal in, TwistStamped at 100 Hz out",
        description="Run the policy node until interrupted. Every setting is a ROS parameter "
        "(asyncnav.ros2.policy_node.PARAMETERS): pass them after --ros-args as -p NAME:=VALUE, "
        "as ROS tools do.",
    )
    run.add_argument(
        "--policy",
        help="an export folder (onnxruntime), a policy file, a checkpoint or a shipped "
        "policy's name (torch); overrides the ROS parameter policy (default: pretrained)",
    )
    sim = modes.add_parser(
        "sim",
        help="fly ForestNav trials over the policy node's topics, in lockstep (sim time)",
        description="Publish the goal, Mid-360-like clouds and odometry of each trial and fly "
        "the policy node's commands; the policy node must run with -p trigger:=odometry (or "
        "give --policy to run one in this process).",
    )
    sim.add_argument("--trials", type=int, default=10, help="trials 0..N-1 of --seed")
    sim.add_argument("--seed", type=int, default=12345, help="the worlds' seed")
    sim.add_argument(
        "--density", type=float, default=float(NAV_DEFAULTS["density"]), help="obstacles per m^2"
    )
    sim.add_argument("--speed", type=float, default=TABLE_I_SPEED, help="desired speed, m/s")
    sim.add_argument("--policy", help="also run the policy node, on this policy, in this process")
    sim.add_argument("--record", help="write the flights as a ROS 2 bag into this new folder")
    sim.add_argument(
        "--storage", choices=["mcap", "sqlite3"], default="mcap", help="the bag's storage"
    )
    sim.add_argument("--out", help="write the flights' outcomes here as JSON")
    replay = command("replay", "run a policy on a recorded ROS 2 bag: commands, plot, summary")
    replay.add_argument("bag", help="a rosbag2 folder (as `asyncnav ros2 sim --record` writes)")
    replay.add_argument("--policy", default="pretrained", help="as for ros2 run")
    replay.add_argument(
        "--out", required=True, help="folder for decisions.csv, summary.json, replay.png"
    )
    replay.add_argument(
        "--speed",
        type=float,
        default=TABLE_I_SPEED,
        help="the desired speed the policy is asked for, m/s",
    )


def ros2(args: argparse.Namespace) -> int:
    require_ros2("asyncnav ros2")
    import rclpy

    rclpy.init(args=["asyncnav", *getattr(args, "ros_args", [])])
    try:
        return _ros2_run(args) if args.ros2_command == "run" else _ros2_sim(args)
    finally:
        if rclpy.ok():
            rclpy.shutdown()


def _ros2_run(args: argparse.Namespace) -> int:
    from rclpy.executors import ExternalShutdownException

    from asyncnav.ros2 import make_executor
    from asyncnav.ros2.policy_node import PolicyNode

    node = PolicyNode(**({"policy": args.policy} if args.policy else {}))
    executor = make_executor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        executor.shutdown()
    return 0


def _ros2_sim(args: argparse.Namespace) -> int:
    from asyncnav.ros2 import spin_each
    from asyncnav.ros2.sim_node import SimNode, write_results

    if args.trials < 1:
        raise ValueError(f"--trials must be >= 1, got {args.trials}")
    trials = list(range(args.trials))
    sim = SimNode(
        trials,
        seed=args.seed,
        density=args.density,
        speed=args.speed,
        record=args.record,
        storage=args.storage,
    )
    nodes = [sim]
    if args.policy:
        from asyncnav.ros2.policy_node import PolicyNode

        nodes.append(
            PolicyNode(policy=args.policy, trigger="odometry", desired_speed=float(args.speed))
        )
    executors = spin_each(nodes)
    try:
        results = sim.run()
    finally:
        for executor in executors:
            executor.shutdown()
        for node in nodes:
            node.destroy_node()
    success = sum(r.outcome == "goal" for r in results) / len(results)
    print(
        json.dumps(
            {
                "trials": len(results),
                "success_rate": success,
                "outcomes": [r.outcome for r in results],
                "resends": sim.resends,
            }
        )
    )
    if args.out:
        write_results(args.out, trials, results)
    if args.record:
        print(f"bag: {args.record}")
    return 0


def replay(args: argparse.Namespace) -> int:
    require_ros2("asyncnav replay")
    from asyncnav.deploy.replay import replay as run_replay
    from asyncnav.deploy.runtime import RuntimeConfig
    from asyncnav.ros2.bag import read_flight

    flight = read_flight(args.bag)
    summary = run_replay(flight, args.policy, args.out, RuntimeConfig(desired_speed=args.speed))
    print(json.dumps(summary, indent=2))
    return 0


#: The handlers of the commands above, by name.
COMMANDS = {"export": export, "ros2": ros2, "replay": replay}
