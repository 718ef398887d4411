"""``asyncnav ros2 sim``: ForestNav flights served over ROS 2 topics, in lockstep.

:class:`SimNode` flies :class:`~asyncnav.deploy.simflight.SimulatedFlight` trials (the worlds of
an evaluation's trials) and speaks the topics of the policy node
(:mod:`asyncnav.ros2.policy_node`): it publishes the goal (geometry_msgs/PoseStamped), each
Mid-360-like frame as sensor_msgs/PointCloud2 (body-frame points, stamped with the frame's
measurement time, published at the tick its latency ends), and nav_msgs/Odometry every 10 ms
tick, and flies each tick with the geometry_msgs/TwistStamped command stamped with that tick
(world frame). Simulated time runs in lockstep with the policy: a tick waits for the
policy's decision on it, so the flights do not depend on the machine's speed; the policy
node runs with ``trigger: odometry``. A decision that did not see the latest frame or the
goal (a message still in transit) is asked for again by re-sending the tick. With
``record``, every message published and received goes into a ROS 2 bag.
"""

from __future__ import annotations

import dataclasses
import json
import math
import threading
import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rclpy.serialization import serialize_message
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

from asyncnav.deploy.simflight import FlightResult, SimulatedFlight
from asyncnav.geometry import heading_rotation
from asyncnav.ros2.bag import BagRecorder
from asyncnav.ros2.messages import cloud_message, fill_odometry, seconds_stamp, stamp_seconds
from asyncnav.ros2.policy_node import PARAMETERS, decision_values

#: How long (wall s) a tick waits for the policy's decision before it sends the tick again,
#: and how many times it does.
DECISION_WAIT_S = 0.5
RESENDS = 20
WORLD_FRAME = "odom"
BODY_FRAME = "base_link"


class SimNode(Node):
    """Flies ``trials`` (trial numbers of ``seed``) one after another; :meth:`run` returns
    their :class:`FlightResult` s. ``flight_kwargs`` go to SimulatedFlight (density, speed,
    lidar, ...); topic names are the policy node's defaults."""

    def __init__(
        self,
        trials,
        *,
        seed: int = 0,
        record: str | Path | None = None,
        storage: str = "mcap",
        name: str = "asyncnav_sim",
        **flight_kwargs,
    ):
        super().__init__(name)
        self.trials, self.seed, self.flight_kwargs = list(trials), int(seed), flight_kwargs
        self.topics = {k: PARAMETERS[k] for k in PARAMETERS if k.endswith("_topic")}
        reliable = QoSProfile(depth=10)
        self.cloud_pub = self.create_publisher(
            PointCloud2, self.topics["cloud_topic"], qos_profile_sensor_data
        )
        self.odom_pub = self.create_publisher(Odometry, self.topics["odometry_topic"], reliable)
        self.goal_pub = self.create_publisher(PoseStamped, self.topics["goal_topic"], reliable)
        self.create_subscription(
            TwistStamped, self.topics["command_topic"], self._on_command, QoSProfile(depth=100)
        )
        self.create_subscription(
            DiagnosticStatus,
            self.topics["decision_topic"],
            self._on_decision,
            QoSProfile(depth=100),
        )
        self._lock = threading.Condition()
        self._commands: dict[int, np.ndarray] = {}
        self._decisions: dict[int, dict[str, str]] = {}
        self.recorder = BagRecorder(record, storage=storage) if record else None
        self.resends = 0
        #: The AoI (s) of every decision whose command was the policy's (no override).
        self.aois: list[float] = []
        #: Simulated time at the start of the current flight: flights follow each other on
        #: one clock, a second apart, so that the policy's clock never goes back.
        self.clock_offset = 0.0

    # --- messages in --------------------------------------------------------------------

    def _record(self, topic: str, msgtype: str, msg, stamp: float) -> None:
        if self.recorder is not None:
            self.recorder.write(topic, msgtype, int(round(stamp * 1e9)), serialize_message(msg))

    def _on_command(self, msg: TwistStamped) -> None:
        key = _tick_key(stamp_seconds(msg.header.stamp))
        v = msg.twist.linear
        with self._lock:
            self._commands[key] = np.array([v.x, v.y, v.z])
            self._lock.notify_all()

    def _on_decision(self, msg: DiagnosticStatus) -> None:
        values = decision_values(msg)
        key = _tick_key(float(values.get("stamp", "nan")))
        with self._lock:
            self._decisions[key] = values
            self._lock.notify_all()

    # --- messages out -------------------------------------------------------------------

    def _now(self, flight: SimulatedFlight) -> float:
        return self.clock_offset + flight.time

    def _publish_goal(self, flight: SimulatedFlight) -> None:
        goal = PoseStamped()
        goal.header = Header(
            stamp=seconds_stamp(self._now(flight), type(goal.header.stamp)), frame_id=WORLD_FRAME
        )
        goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = (
            float(v) for v in flight.goal
        )
        goal.pose.orientation.w = 1.0
        self.goal_pub.publish(goal)
        self._record(
            self.topics["goal_topic"], "geometry_msgs/msg/PoseStamped", goal, self._now(flight)
        )

    def _publish_cloud(self, stamp: float, points: np.ndarray, now: float) -> None:
        msg = cloud_message(
            points, stamp, BODY_FRAME, (PointCloud2, PointField, Header, type(Header().stamp))
        )
        self.cloud_pub.publish(msg)
        self._record(self.topics["cloud_topic"], "sensor_msgs/msg/PointCloud2", msg, now)

    def _publish_odometry(self, flight: SimulatedFlight) -> None:
        msg = Odometry()
        msg.header.frame_id, msg.child_frame_id = WORLD_FRAME, BODY_FRAME
        odometry = dataclasses.replace(flight.odometry(), stamp=self._now(flight))
        fill_odometry(msg, odometry, type(msg.header.stamp))
        self.odom_pub.publish(msg)
        self._record(self.topics["odometry_topic"], "nav_msgs/msg/Odometry", msg, odometry.stamp)

    # --- the lockstep loop --------------------------------------------------------------

    def _await_decision(self, key: int, timeout: float) -> dict[str, str] | None:
        deadline = time.monotonic() + timeout
        with self._lock:
            while key not in self._decisions or key not in self._commands:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._lock.wait(left)
            return self._decisions[key]

    def fly(self, flight: SimulatedFlight) -> FlightResult:
        """Fly one flight to its end over the topics."""
        latest_frame = None
        self._publish_goal(flight)
        while not flight.done:
            for cloud in flight.clouds():
                cloud = dataclasses.replace(cloud, stamp=self.clock_offset + cloud.stamp)
                self._publish_cloud(cloud.stamp, cloud.points, self._now(flight))
                if len(cloud.points):  # the runtime skips a frame without a return
                    latest_frame = cloud
            key = _tick_key(self._now(flight))
            for attempt in range(RESENDS + 1):
                self._publish_odometry(flight)
                decision = self._await_decision(key, DECISION_WAIT_S)
                if decision is not None and _saw(decision, latest_frame):
                    break
                self.resends += 1
                # The tick again; from the second try on, what the decision missed too (the
                # first try's message was most likely still in transit, not lost).
                if 0 < attempt < RESENDS:
                    self._publish_goal(flight)
                    if latest_frame is not None:
                        self._publish_cloud(
                            latest_frame.stamp, latest_frame.points, self._now(flight)
                        )
                with self._lock:
                    self._decisions.pop(key, None)
            with self._lock:
                command = self._commands.pop(key, np.zeros(3))
                decision = self._decisions.pop(key, None) or decision
            if decision is not None and decision.get("override") == "":
                self.aois.append(float(decision.get("aoi", "nan")))
            cmd = TwistStamped()
            cmd.header.stamp = seconds_stamp(self._now(flight), type(cmd.header.stamp))
            cmd.twist.linear.x, cmd.twist.linear.y, cmd.twist.linear.z = (float(c) for c in command)
            self._record(
                self.topics["command_topic"],
                "geometry_msgs/msg/TwistStamped",
                cmd,
                self._now(flight),
            )
            flight.step(world_to_heading(command, flight.odometry().quaternion))
        assert flight.result is not None
        self.clock_offset += math.ceil(flight.time) + 1.0
        return flight.result

    def run(self) -> list[FlightResult]:
        """Fly every trial; the bag (if recording) is closed whole at the end."""
        results = []
        try:
            for trial in self.trials:
                flight = SimulatedFlight(seed=self.seed, trial=trial, **self.flight_kwargs)
                results.append(self.fly(flight))
        finally:
            if self.recorder is not None:
                self.recorder.close()
        return results


def _tick_key(stamp: float) -> int:
    """A tick's stamp as whole microseconds (stamps cross the wire as s + ns)."""
    return int(round(stamp * 1e6)) if math.isfinite(stamp) else -1


def _saw(decision: dict[str, str], latest_frame) -> bool:
    """Whether a decision saw the goal and the latest frame delivered."""
    if decision.get("override") == "no_goal":
        return False
    if latest_frame is None:
        return True
    return _tick_key(float(decision.get("frame_stamp", "nan"))) == _tick_key(latest_frame.stamp)


def world_to_heading(velocity_world: np.ndarray, quaternion: np.ndarray) -> np.ndarray:
    """A world-frame velocity (3,) in the heading frame of attitude ``quaternion`` (w x y z)."""
    velocity_world = np.asarray(velocity_world, dtype=np.float64)
    horizontal = heading_rotation(np.asarray(quaternion)).T @ velocity_world[:2]
    return np.array([*horizontal, velocity_world[2]])


def write_results(path: str | Path, trials, results: list[FlightResult]) -> None:
    """The flights' outcomes as JSON."""
    from asyncnav.files import write_text_atomically

    rows = [{"trial": t, **r.__dict__} for t, r in zip(trials, results, strict=True)]
    success = float(np.mean([r.outcome == "goal" for r in results])) if results else 0.0
    write_text_atomically(path, json.dumps({"success_rate": success, "flights": rows}, indent=2))
