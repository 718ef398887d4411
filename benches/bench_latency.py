"""The deployed policy's latency (paper Table III) and the flight runtime's real-time loop.

    python benches/bench_latency.py [--policy pretrained] [--duration 60] [--json]

Part 1, one thread, batch 1, medians: pre-processing of a 20,000-point Mid-360 frame
(asyncnav.pillarize, and the runtime's whole path: mount transform, finite-point filter,
pillarize), the perception network (pseudo-image -> z) and the control network (z, state,
TEM code -> action), each in torch and in onnxruntime, beside the paper's desktop-CPU
figures. Part 2: the runtime's 100 Hz loop (RealTimeLoop) for ``--duration`` s with 20,000-point
frames submitted at 10 Hz, in this one Python process: the period error p50 / p99 / max, the
ticks missed (and the most in a row), and the latency from a frame's arrival to the end of
the first tick that used it, p50 / p99. ``--json`` prints {"preprocess_ms", "perception_ms",
"control_ms", "loop_p99_period_error_ms", "frame_to_command_p99_ms"} (the faster backend's
medians for the first three) after the table.
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
import asyncnav  # noqa: E402
from asyncnav.deploy import OnnxPolicy, export_onnx  # noqa: E402
from asyncnav.deploy.loop import RealTimeLoop  # noqa: E402
from asyncnav.deploy.runtime import FlightRuntime, Odometry  # noqa: E402
from asyncnav.models.io import load_policy  # noqa: E402
from asyncnav.tem import temporal_encoding  # noqa: E402

from _timing import machine, median_seconds  # noqa: E402

#: Table III of the paper, desktop CPU, ms.
PAPER_MS = {"preprocess": 0.54, "perception": 0.26, "control": 0.21}
POINTS = 20_000


def mid360_frame(seed: int = 0) -> np.ndarray:
    """A 20,000-point frame of the Mid-360-like pattern, every ray returning at 0.5-30 m."""
    lidar = asyncnav.Lidar("mid360", points_per_second=POINTS * 10)
    directions = lidar.directions(0.0)[:POINTS]
    ranges = np.random.default_rng(seed).uniform(0.5, 30.0, (len(directions), 1))
    return (directions * ranges).astype(np.float32)


def per_call_ms(fn) -> float:
    return 1e3 * median_seconds(fn, repeats=51, min_time=0.05)


def part_one(policy_source: str, folder: Path) -> dict[str, dict[str, float]]:
    policy = load_policy(policy_source)
    onnx = OnnxPolicy(folder, threads=1)
    frame = mid360_frame()
    runtime = FlightRuntime(folder)
    image = asyncnav.pillarize(frame)[None, None]
    state = np.zeros((1, asyncnav.STATE_DIM), np.float32)
    state[0, asyncnav.STATE.quaternion.start] = 1.0
    state[0, asyncnav.STATE.goal_offset.start] = 15.0
    state[0, asyncnav.STATE.desired_speed] = 2.5
    aoi = np.array([0.05])
    z = onnx.encode(image)
    feeds = {"z": z, "state": state}
    if onnx.use_tem:
        feeds["tem"] = temporal_encoding(aoi)
    control = onnx.graphs["control"]
    t_image, t_state, t_aoi = torch.from_numpy(image), torch.from_numpy(state), torch.tensor(aoi)
    t_z = torch.from_numpy(z)
    stamps = iter(np.arange(1e6) * 0.1)

    def runtime_path():  # a new stamp each call, so that no frame is refused as old
        runtime.on_cloud(frame, next(stamps), 1e6)

    with torch.inference_mode():
        rows = {
            "preprocess": {
                "asyncnav.pillarize": per_call_ms(lambda: asyncnav.pillarize(frame)),
                "runtime perception path (+ onnxruntime encode)": per_call_ms(runtime_path),
            },
            "perception": {
                "torch": per_call_ms(lambda: policy.encode(t_image)),
                "onnxruntime": per_call_ms(lambda: onnx.encode(image)),
            },
            "control": {
                "torch": per_call_ms(lambda: policy.mode_action(t_z, t_state, t_aoi)),
                "onnxruntime": per_call_ms(lambda: control.run(["action"], feeds)),
                "onnxruntime + TEM code": per_call_ms(lambda: onnx.action(z, state, aoi)),
            },
        }
    return rows


def part_two(policy_source: str, folder: Path, duration: float) -> dict[str, float]:
    runtime = FlightRuntime(folder)
    runtime.set_goal([1e3, 0.0, 1.5])
    frame = mid360_frame()

    def odometry_now():
        runtime.on_odometry(
            Odometry.checked(time.monotonic(), [0, 0, 1.5], [1, 0, 0, 0], [0] * 3, [0] * 3)
        )

    odometry_now()
    loop = RealTimeLoop(runtime, on_decision=lambda d: odometry_now())
    stop = threading.Event()

    def lidar():
        next_frame = time.monotonic()
        while not stop.is_set():
            loop.submit_cloud(frame, time.monotonic())
            next_frame += 0.1
            time.sleep(max(next_frame - time.monotonic(), 0.0))

    with loop:
        feeder = threading.Thread(target=lidar, daemon=True)
        feeder.start()
        time.sleep(duration)
        stop.set()
        feeder.join()
    stats = loop.stats
    errors = stats.period_errors_ms()
    latency = np.asarray(stats.frame_to_command) * 1e3
    overrides = {k: v for k, v in runtime.counters.items() if k != "decisions"}
    return {
        "ticks": len(stats.tick_times),
        "period_error_p50_ms": float(np.percentile(errors, 50)),
        "period_error_p99_ms": float(np.percentile(errors, 99)),
        "period_error_max_ms": float(errors.max()),
        "missed_ticks": stats.missed,
        "frame_triggered_decisions": stats.triggered,
        "most_missed_in_a_row": stats.max_missed_in_a_row,
        "frames_used": len(latency),
        "frame_to_command_p50_ms": float(np.percentile(latency, 50)),
        "frame_to_command_p99_ms": float(np.percentile(latency, 99)),
        "counters": overrides,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", default="pretrained")
    parser.add_argument("--duration", type=float, default=60.0, help="loop seconds")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    asyncnav.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        export_onnx(args.policy, folder)
        rows = part_one(args.policy, folder)
        loop = part_two(args.policy, folder, args.duration)
    print(f"# {machine()}, {datetime.date.today()}, policy {args.policy}, one thread")
    print(f"{'stage':<11} {'implementation':<46} {'ms':>8} {'paper ms':>9} {'paper/ours':>10}")
    for stage, impls in rows.items():
        for name, ms in impls.items():
            paper = PAPER_MS[stage]
            print(f"{stage:<11} {name:<46} {ms:8.4f} {paper:9.2f} {paper / ms:10.1f}")
    print(f"# loop: 100 Hz for {args.duration:g} s with 10 Hz {POINTS}-point frames")
    for k, v in loop.items():
        print(f"{k:<28} {v:.3f}" if isinstance(v, float) else f"{k:<28} {v}")
    if args.json:
        print(
            json.dumps(
                {
                    "preprocess_ms": rows["preprocess"]["asyncnav.pillarize"],
                    "perception_ms": min(rows["perception"].values()),
                    "control_ms": min(rows["control"]["torch"], rows["control"]["onnxruntime"]),
                    "loop_p99_period_error_ms": loop["period_error_p99_ms"],
                    "frame_to_command_p99_ms": loop["frame_to_command_p99_ms"],
                }
            )
        )


if __name__ == "__main__":
    main()
