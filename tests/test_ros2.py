"""The policy and simulator nodes over ROS 2 (Fast DDS, one process), bags and replay."""

from __future__ import annotations

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("rosbags")
pytest.importorskip("onnxruntime")

from asyncnav.deploy.runtime import FlightRuntime, RuntimeConfig  # noqa: E402
from asyncnav.deploy.simflight import SimulatedFlight, fly_in_process  # noqa: E402
from asyncnav.ros2.bag import read_flight  # noqa: E402
from asyncnav.ros2.messages import cloud_message, cloud_points  # noqa: E402

SEED, TRIALS, SPEED = 12345, [0, 6, 7], 2.5


@pytest.fixture(scope="module")
def ros():
    rclpy.init()
    yield
    rclpy.shutdown()


@pytest.fixture(scope="module")
def flown_over_ros(ros, tmp_path_factory):
    """Trials flown by the sim node and the policy node over DDS, recorded to a bag."""
    from asyncnav.ros2 import spin_each
    from asyncnav.ros2.policy_node import PolicyNode
    from asyncnav.ros2.sim_node import SimNode

    bag = tmp_path_factory.mktemp("bags") / "flights"
    sim = SimNode(TRIALS, seed=SEED, speed=SPEED, density=0.2, record=bag)
    policy = PolicyNode(policy="proposed", trigger="odometry", desired_speed=SPEED)
    executors = spin_each([sim, policy])
    try:
        results = sim.run()
    finally:
        for executor in executors:
            executor.shutdown()
        sim.destroy_node()
        policy.destroy_node()
    return results, bag


def test_flights_over_ros_match_the_same_flights_in_process(flown_over_ros):
    results, _ = flown_over_ros
    for trial, over_ros in zip(TRIALS, results, strict=True):
        flight = SimulatedFlight(seed=SEED, trial=trial, speed=SPEED, density=0.2)
        direct = fly_in_process(
            FlightRuntime("proposed", RuntimeConfig(desired_speed=SPEED)), flight
        )
        assert over_ros.outcome == direct.outcome, trial
        assert over_ros.decisions == direct.decisions
        assert over_ros.mean_speed == pytest.approx(direct.mean_speed, abs=1e-3)


def test_a_replayed_bag_gives_the_commands_that_were_flown(flown_over_ros, tmp_path):
    from asyncnav.deploy.replay import replay

    _, bag = flown_over_ros
    flight = read_flight(bag)
    assert len(flight.odometry) >= sum(r.decisions for r in flown_over_ros[0])
    assert flight.clouds and flight.goals and len(flight.commands)
    summary = replay(flight, "proposed", tmp_path, RuntimeConfig(desired_speed=SPEED))
    assert summary["recorded_commands_matched"] >= 0.95 * len(flight.commands)
    assert summary["max_abs_command_difference_m_s"] < 1e-4  # the log's 6 digits
    assert (tmp_path / "replay.png").stat().st_size > 0
    assert 0.0 < summary["aoi_p50_s"] < 0.2


def test_corrupt_or_truncated_bags_are_refused(flown_over_ros, tmp_path):
    import shutil

    _, bag = flown_over_ros
    cut = tmp_path / "cut"
    shutil.copytree(bag, cut)
    storage = next(cut.glob("*.mcap"))
    data = storage.read_bytes()
    storage.write_bytes(data[: len(data) // 3])
    with pytest.raises(ValueError, match="cannot read a ROS 2 bag"):
        read_flight(cut)
    (cut / "metadata.yaml").write_text("not: [a, bag")
    with pytest.raises(ValueError, match="cannot read a ROS 2 bag"):
        read_flight(cut)
    with pytest.raises(ValueError, match="has no /lidar topic"):
        read_flight(bag, cloud_topic="/lidar")
    with pytest.raises(FileNotFoundError):
        read_flight(tmp_path / "absent")


def test_point_clouds_round_trip_any_layout():
    """Points in a message with extra fields, big-endian, padded rows come back exactly."""
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import PointCloud2, PointField
    from std_msgs.msg import Header

    rng = np.random.default_rng(0)
    points = rng.normal(size=(50, 3)).astype(np.float32)
    msg = cloud_message(points, 1.25, "lidar", (PointCloud2, PointField, Header, Time))
    np.testing.assert_array_equal(cloud_points(msg), points)
    # The Livox driver's layout: x y z intensity (float32), tag, line (uint8), 2 rows, padded.
    step, rows = 18, 2
    layout = np.dtype(
        {
            "names": ["x", "y", "z", "intensity", "tag", "line"],
            "formats": [">f4", ">f4", ">f4", ">f4", "u1", "u1"],
            "offsets": [0, 4, 8, 12, 16, 17],
            "itemsize": step,
        }
    )
    record = np.zeros(50, layout)
    record["x"], record["y"], record["z"] = points.T
    raw = record.tobytes()
    row_step = 25 * step + 6
    data = b"".join(raw[r * 25 * step : (r + 1) * 25 * step] + b"\0" * 6 for r in range(rows))
    livox = PointCloud2(
        header=Header(stamp=Time(sec=1), frame_id="livox_frame"),
        height=rows,
        width=25,
        fields=[
            PointField(name=n, offset=o, datatype=7, count=1)
            for n, o in zip("xyz", (0, 4, 8), strict=True)
        ]
        + [PointField(name="intensity", offset=12, datatype=7, count=1)],
        is_bigendian=True,
        point_step=step,
        row_step=row_step,
        data=data,
        is_dense=True,
    )
    np.testing.assert_array_equal(cloud_points(livox), points)
    livox.data = data[:-100]
    with pytest.raises(ValueError, match="needs more than"):
        cloud_points(livox)
