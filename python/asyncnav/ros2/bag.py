"""ROS 2 bags of flights, written and read with rosbags (no ROS installation needed to read).

:class:`BagRecorder` writes CDR-serialised messages (as rclpy's ``serialize_message`` makes
them) into a rosbag2 folder, mcap or sqlite3 storage; nothing is at the target path until the
bag is closed whole (it is written beside it and renamed). :func:`read_flight` reads the
topics the runtime needs back as arrays, and refuses a bag that is not one, is cut short, or
lacks them, with a message naming what is wrong.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from asyncnav.deploy.runtime import Odometry
from asyncnav.ros2.messages import cloud_points, odometry_from_message, stamp_seconds

#: Storage plugins by name.
STORAGES = ("mcap", "sqlite3")
#: The ROS distribution whose message definitions a bag's types are read with.
TYPESTORE = "ROS2_KILTED"


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(getattr(Stores, TYPESTORE))


class BagRecorder:
    """Write messages to a new rosbag2 at ``path`` (a folder that must not exist)."""

    def __init__(self, path: str | Path, *, storage: str = "mcap"):
        from rosbags.rosbag2 import StoragePlugin, Writer

        if storage not in STORAGES:
            raise ValueError(f"storage must be one of {STORAGES}, got {storage!r}")
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f"{self.path} exists: a bag is written to a new folder")
        # Written in a hidden sibling folder under the bag's own name (rosbags names the
        # storage file after the bag's folder), then moved into place.
        self._partial_root = self.path.with_name(f".{self.path.name}.partial")
        shutil.rmtree(self._partial_root, ignore_errors=True)
        self._partial_root.mkdir(parents=True)
        self._partial = self._partial_root / self.path.name
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self._writer = Writer(self._partial, version=9, storage_plugin=plugin)
        self._writer.open()
        self._typestore = _typestore()
        self._connections: dict[str, object] = {}
        self.messages = 0

    def write(self, topic: str, msgtype: str, stamp_ns: int, data: bytes) -> None:
        """Add one CDR-serialised message of ROS type ``msgtype`` (e.g.
        "sensor_msgs/msg/PointCloud2") on ``topic``, received at ``stamp_ns``."""
        conn = self._connections.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, msgtype, typestore=self._typestore)
            self._connections[topic] = conn
        self._writer.write(conn, int(stamp_ns), bytes(data))
        self.messages += 1

    def close(self) -> Path:
        """Finish the bag and move it to its path; returns the path."""
        self._writer.close()
        self._partial.rename(self.path)
        self._partial_root.rmdir()
        return self.path


@dataclass
class RecordedFlight:
    """The runtime's inputs in a bag, in the order they arrived: ``clouds``
    [(stamp, arrival s, points (N, 3))], ``odometry`` [Odometry], ``goals`` [(stamp,
    (3,) m)], and the commands the vehicle was sent, ``commands`` (T, 4): stamp, vx, vy, vz."""

    clouds: list[tuple[float, float, np.ndarray]] = field(default_factory=list)
    odometry: list[Odometry] = field(default_factory=list)
    goals: list[tuple[float, np.ndarray]] = field(default_factory=list)
    commands: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    skipped: int = 0


def read_flight(
    path: str | Path,
    *,
    cloud_topic: str = "/livox/lidar",
    odometry_topic: str = "/odom",
    goal_topic: str = "/goal_pose",
    command_topic: str = "/cmd_vel",
) -> RecordedFlight:
    """Read a flight's topics from a rosbag2 folder (or an mcap/db3 file): ValueError naming
    the problem for a path that holds no readable bag (not a bag, truncated, damaged) or a
    bag without clouds or odometry on the topics named."""
    from rosbags.highlevel import AnyReader

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no bag at {path}")
    flight, commands = RecordedFlight(), []
    try:
        with AnyReader([path], default_typestore=_typestore()) as reader:
            topics = {c.topic for c in reader.connections}
            missing = [t for t in (cloud_topic, odometry_topic) if t not in topics]
            if missing:
                raise ValueError(
                    f"{path} has no {', '.join(missing)} topic (its topics: {sorted(topics)})"
                )
            wanted = [
                c
                for c in reader.connections
                if c.topic in (cloud_topic, odometry_topic, goal_topic, command_topic)
            ]
            for conn, arrival_ns, raw in reader.messages(connections=wanted):
                msg = reader.deserialize(raw, conn.msgtype)
                try:
                    if conn.topic == cloud_topic:
                        stamp = stamp_seconds(msg.header.stamp)
                        flight.clouds.append((stamp, arrival_ns * 1e-9, cloud_points(msg)))
                    elif conn.topic == odometry_topic:
                        flight.odometry.append(odometry_from_message(msg))
                    elif conn.topic == goal_topic:
                        p = msg.pose.position
                        flight.goals.append(
                            (stamp_seconds(msg.header.stamp), np.array([p.x, p.y, p.z]))
                        )
                    else:
                        v = msg.twist.linear
                        commands.append([stamp_seconds(msg.header.stamp), v.x, v.y, v.z])
                except ValueError:
                    flight.skipped += 1  # a malformed message: the runtime would skip it too
    except ValueError:
        raise
    except Exception as e:  # rosbags raises its own types for damaged storage
        raise ValueError(
            f"cannot read a ROS 2 bag at {path}: {type(e).__name__}: {e} (expected a rosbag2 "
            "folder with metadata.yaml and an mcap or sqlite3 file, complete)"
        ) from e
    if not flight.odometry or not flight.clouds:
        raise ValueError(f"{path} holds no messages on {cloud_topic} and {odometry_topic}")
    # The order of arrival: a bag of several flights on one clock, or a clock that jumped,
    # replays as it was flown.
    flight.clouds.sort(key=lambda c: c[1])
    flight.commands = np.asarray(commands, dtype=np.float64).reshape(-1, 4)
    return flight
