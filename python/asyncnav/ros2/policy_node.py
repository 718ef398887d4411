"""``asyncnav ros2 run``: the flight runtime as a ROS 2 node.

Subscribes a sensor_msgs/PointCloud2 (sensor-data QoS, as the Livox ROS 2 driver publishes the
Mid-360's frames), nav_msgs/Odometry and a geometry_msgs/PoseStamped goal; publishes the
velocity setpoint as geometry_msgs/TwistStamped (what MAVROS's setpoint_velocity and the PX4
bridges take) in the odometry's world frame, or in the heading frame (parameter
``command_frame``), yaw rate zero; per decision a diagnostic_msgs/DiagnosticStatus on
``decision_topic`` (its time, the frame's stamp, the AoI, the override), and once a second a
diagnostic_msgs/DiagnosticArray on ``/diagnostics`` (AoI, loop jitter, overrides, skipped
frames).

Decisions come from a timer at ``control_hz`` on the node's clock (``trigger: timer``, a
vehicle; ROS time, so ``use_sim_time`` works) or one per odometry message at its stamp
(``trigger: odometry``: a lockstep simulator, or an autopilot that streams odometry at the
control rate). Every setting is a ROS parameter (:data:`PARAMETERS`).
"""

from __future__ import annotations

import math
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import PointCloud2

from asyncnav.deploy.runtime import Decision, FlightRuntime, Mount, RuntimeConfig
from asyncnav.ros2.messages import cloud_points, odometry_from_message, seconds_stamp, stamp_seconds
from asyncnav.spec import TABLE_I_SPEED

#: The node's ROS parameters and their defaults.
PARAMETERS = {
    "policy": "pretrained",
    "desired_speed": TABLE_I_SPEED,
    "control_hz": 100.0,
    "trigger": "timer",
    "max_perception_age_s": RuntimeConfig.max_perception_age_s,
    "max_odometry_age_s": RuntimeConfig.max_odometry_age_s,
    "goal_radius_m": RuntimeConfig.goal_radius_m,
    "mount_translation": [0.0, 0.0, 0.0],
    "mount_rotation": [1.0, 0.0, 0.0, 0.0],
    "shield": False,
    "command_frame": "world",
    "log": "",
    "cloud_topic": "/livox/lidar",
    "odometry_topic": "/odom",
    "goal_topic": "/goal_pose",
    "command_topic": "/cmd_vel",
    "decision_topic": "/asyncnav/decision",
    "threads": 1,
}
TRIGGERS = ("timer", "odometry")
COMMAND_FRAMES = ("world", "heading")


def key_values(values: dict[str, str]) -> list[KeyValue]:
    return [KeyValue(key=k, value=v) for k, v in values.items()]


def decision_values(status: DiagnosticStatus) -> dict[str, str]:
    """{key: value} of a decision status message."""
    return {kv.key: kv.value for kv in status.values}


class PolicyNode(Node):
    """The runtime behind the topics and parameters above; ``overrides`` set parameters, over
    the ROS parameters given at launch (``--ros-args -p``), as rclpy's parameter_overrides do.
    rclpy must be initialised."""

    def __init__(self, name: str = "asyncnav_policy", **overrides):
        super().__init__(
            name, parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()]
        )
        for key, default in PARAMETERS.items():
            self.declare_parameter(key, default)
        self.settings = {k: self.get_parameter(k).value for k in PARAMETERS}
        get = self.settings
        if get["trigger"] not in TRIGGERS:
            raise ValueError(f"parameter trigger must be one of {TRIGGERS}, got {get['trigger']!r}")
        if get["command_frame"] not in COMMAND_FRAMES:
            raise ValueError(
                f"parameter command_frame must be one of {COMMAND_FRAMES}, "
                f"got {get['command_frame']!r}"
            )
        config = RuntimeConfig(
            desired_speed=float(get["desired_speed"]),
            max_perception_age_s=float(get["max_perception_age_s"]),
            max_odometry_age_s=float(get["max_odometry_age_s"]),
            goal_radius_m=float(get["goal_radius_m"]),
            mount=Mount(
                rotation=tuple(float(v) for v in get["mount_rotation"]),
                translation=tuple(float(v) for v in get["mount_translation"]),
            ),
            shield=bool(get["shield"]),
        )
        self.runtime = FlightRuntime(
            get["policy"], config, log=get["log"] or None, threads=int(get["threads"])
        )
        self.world_frame = "odom"
        self.last_odometry_stamp = -math.inf
        self.aoi_window: list[float] = []
        self.jitter_window: list[float] = []
        self.last_tick_wall: float | None = None

        # Two groups, so that a multi-threaded executor may run the CNN beside the control
        # callbacks; asyncnav spins each node on a single-threaded one (asyncnav.ros2).
        perception = MutuallyExclusiveCallbackGroup()
        control = MutuallyExclusiveCallbackGroup()
        sensor = qos_profile_sensor_data
        self.create_subscription(
            PointCloud2, get["cloud_topic"], self.on_cloud, sensor, callback_group=perception
        )
        self.create_subscription(
            Odometry, get["odometry_topic"], self.on_odometry, sensor, callback_group=control
        )
        self.create_subscription(
            PoseStamped,
            get["goal_topic"],
            self.on_goal,
            QoSProfile(depth=10),
            callback_group=control,
        )
        self.command_publisher = self.create_publisher(TwistStamped, get["command_topic"], 10)
        self.decision_publisher = self.create_publisher(
            DiagnosticStatus, get["decision_topic"], 100
        )
        self.diagnostics_publisher = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        if get["trigger"] == "timer":
            self.create_timer(1.0 / float(get["control_hz"]), self.on_timer, callback_group=control)
        self.create_timer(1.0, self.publish_diagnostics, callback_group=control)

    def now_seconds(self) -> float:
        """The decision clock: the node's ROS time, or with trigger odometry the newest
        odometry's stamp."""
        if self.settings["trigger"] == "odometry":
            return self.last_odometry_stamp
        return self.get_clock().now().nanoseconds * 1e-9

    def on_cloud(self, msg: PointCloud2) -> None:
        try:
            points = cloud_points(msg)
        except ValueError as e:
            self.runtime.counters["cloud_malformed"] += 1
            self.get_logger().warning(f"LiDAR frame skipped: {e}")
            return
        self.runtime.on_cloud(points, stamp_seconds(msg.header.stamp), max(self.now_seconds(), 0.0))

    def on_odometry(self, msg: Odometry) -> None:
        try:
            odometry = odometry_from_message(msg)
        except ValueError as e:
            self.runtime.counters["odometry_malformed"] += 1
            self.get_logger().warning(f"odometry skipped: {e}")
            return
        self.world_frame = msg.header.frame_id or self.world_frame
        self.runtime.on_odometry(odometry)
        if self.settings["trigger"] == "odometry":
            self.last_odometry_stamp = max(self.last_odometry_stamp, odometry.stamp)
            self.decide(odometry.stamp)

    def on_goal(self, msg: PoseStamped) -> None:
        p = msg.pose.position
        try:
            self.runtime.set_goal([p.x, p.y, p.z])
        except ValueError as e:
            self.get_logger().warning(f"goal ignored: {e}")

    def on_timer(self) -> None:
        wall = time.monotonic()
        if self.last_tick_wall is not None:
            period = 1.0 / float(self.settings["control_hz"])
            self.jitter_window.append(abs(wall - self.last_tick_wall - period))
        self.last_tick_wall = wall
        self.decide(self.now_seconds())

    def decide(self, now: float) -> Decision:
        """Make the decision of time ``now`` and publish its command and status."""
        decision = self.runtime.step(now)
        velocity, frame = decision.velocity_world, self.world_frame
        if self.settings["command_frame"] == "heading":
            velocity, frame = decision.velocity_heading, "heading"
        twist = TwistStamped()
        twist.header.stamp = seconds_stamp(max(now, 0.0), type(twist.header.stamp))
        twist.header.frame_id = frame
        linear = twist.twist.linear
        linear.x, linear.y, linear.z = (float(v) for v in velocity)
        self.command_publisher.publish(twist)
        status = DiagnosticStatus(name="asyncnav decision", message=decision.override)
        status.values = key_values(
            {
                "stamp": f"{decision.stamp:.9f}",
                "frame_stamp": f"{decision.frame_stamp:.9f}",
                "aoi": f"{decision.aoi:.6f}",
                "override": decision.override,
            }
        )
        self.decision_publisher.publish(status)
        if np.isfinite(decision.aoi):
            self.aoi_window.append(decision.aoi)
        return decision

    def publish_diagnostics(self) -> None:
        aoi, jitter = np.asarray(self.aoi_window), np.asarray(self.jitter_window)
        self.aoi_window, self.jitter_window = [], []
        values = {f"count {k}": str(v) for k, v in sorted(self.runtime.counters.items())}
        if aoi.size:
            values["aoi p50 s"] = f"{np.percentile(aoi, 50):.4f}"
            values["aoi max s"] = f"{aoi.max():.4f}"
        if jitter.size:
            values["tick jitter p99 ms"] = f"{1e3 * np.percentile(jitter, 99):.3f}"
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        status = DiagnosticStatus(name="asyncnav policy", hardware_id="asyncnav")
        status.values = key_values(values)
        array.status = [status]
        self.diagnostics_publisher.publish(array)

    def destroy_node(self) -> None:
        self.runtime.close()
        super().destroy_node()
