"""ROS 2 messages <-> the flight runtime's arrays, for rclpy's messages and rosbags' alike.

The functions read fields by name only, so they take the message classes of rclpy (live
topics) and of rosbags (recorded bags) the same way. Frames: nav_msgs/Odometry gives the pose
in its header's frame (the world) and the twist in ``child_frame_id`` (the body), the layout
of :class:`~asyncnav.deploy.runtime.Odometry`; quaternions are (x, y, z, w) in ROS and
(w, x, y, z) here.
"""

from __future__ import annotations

import numpy as np

from asyncnav.deploy.runtime import Odometry

#: sensor_msgs/PointField datatypes -> numpy scalar types.
POINT_FIELD_TYPES = {
    1: np.int8,
    2: np.uint8,
    3: np.int16,
    4: np.uint16,
    5: np.int32,
    6: np.uint32,
    7: np.float32,
    8: np.float64,
}
FLOAT32 = 7


def stamp_seconds(stamp) -> float:
    """A builtin_interfaces/Time as seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def seconds_stamp(seconds: float, stamp_class):
    """``stamp_class`` (builtin_interfaces/Time) of a time in s (>= 0)."""
    ns = int(round(seconds * 1e9))
    return stamp_class(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def cloud_points(msg) -> np.ndarray:
    """(N, 3) float32 x, y, z of a sensor_msgs/PointCloud2 (any point layout that has float
    x, y, z fields, either byte order, rows padded or not); ValueError naming what is wrong
    for a message that cannot hold such points."""
    fields = {f.name: f for f in msg.fields}
    missing = [n for n in "xyz" if n not in fields]
    if missing:
        raise ValueError(f"the cloud has no {', '.join(missing)} field (fields {list(fields)})")
    bad = [n for n in "xyz" if fields[n].datatype not in (7, 8)]
    if bad:
        raise ValueError(f"cloud fields {bad} are not float32/float64")
    width, height, step = int(msg.width), int(msg.height), int(msg.point_step)
    row_step = int(msg.row_step)
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if width * height == 0:
        return np.empty((0, 3), np.float32)
    if step <= 0 or row_step < width * step or len(data) < row_step * (height - 1) + width * step:
        raise ValueError(
            f"cloud of {width} x {height} points of {step} bytes (rows of {row_step}) needs "
            f"more than its {len(data)} bytes"
        )
    for n in "xyz":
        size = np.dtype(POINT_FIELD_TYPES[fields[n].datatype]).itemsize
        if fields[n].offset + size > step:
            raise ValueError(f"cloud field {n} lies outside its {step}-byte points")
    order = ">" if msg.is_bigendian else "<"
    dtype = np.dtype(
        {
            "names": list("xyz"),
            "formats": [
                order + np.dtype(POINT_FIELD_TYPES[fields[n].datatype]).str[1:] for n in "xyz"
            ],
            "offsets": [int(fields[n].offset) for n in "xyz"],
            "itemsize": step,
        }
    )
    rows = [
        np.frombuffer(data, dtype=dtype, count=width, offset=r * row_step) for r in range(height)
    ]
    points = np.concatenate(rows) if height > 1 else rows[0]
    return np.column_stack([points["x"], points["y"], points["z"]]).astype(np.float32)


def cloud_message(points: np.ndarray, stamp: float, frame_id: str, classes):
    """A sensor_msgs/PointCloud2 (``classes``: PointCloud2, PointField, Header, Time) of
    (N, 3) float32 points: one row, x, y, z float32, little-endian, dense."""
    cloud_class, field_class, header_class, time_class = classes
    points = np.ascontiguousarray(points, dtype="<f4")
    n = len(points)
    return cloud_class(
        header=header_class(stamp=seconds_stamp(stamp, time_class), frame_id=frame_id),
        height=1,
        width=n,
        fields=[
            field_class(name=c, offset=4 * i, datatype=FLOAT32, count=1)
            for i, c in enumerate("xyz")
        ],
        is_bigendian=False,
        point_step=12,
        row_step=12 * n,
        data=points.tobytes(),
        is_dense=True,
    )


def odometry_from_message(msg) -> Odometry:
    """The runtime's :class:`Odometry` of a nav_msgs/Odometry (ValueError for non-finite or
    degenerate values)."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    v, w = msg.twist.twist.linear, msg.twist.twist.angular
    return Odometry.checked(
        stamp_seconds(msg.header.stamp),
        [p.x, p.y, p.z],
        [q.w, q.x, q.y, q.z],
        [v.x, v.y, v.z],
        [w.x, w.y, w.z],
    )


def fill_odometry(msg, odometry: Odometry, stamp_class) -> None:
    """Write ``odometry`` into a nav_msgs/Odometry ``msg`` (pose in the world, twist in the
    body frame)."""
    msg.header.stamp = seconds_stamp(odometry.stamp, stamp_class)
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    p.x, p.y, p.z = (float(c) for c in odometry.position)
    q.w, q.x, q.y, q.z = (float(c) for c in odometry.quaternion)
    v, w = msg.twist.twist.linear, msg.twist.twist.angular
    v.x, v.y, v.z = (float(c) for c in odometry.velocity)
    w.x, w.y, w.z = (float(c) for c in odometry.angular_velocity)
