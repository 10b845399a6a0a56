"""Transforms in bags: ``tf2_msgs/TFMessage`` into a :class:`TfBuffer` (replay), and built for test bags."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from stgnit_ros.bags.codec import typestore
from stgnit_ros.bags.topics import TF_MESSAGE
from stgnit_ros.core.tf_buffer import TfBuffer


def feed_tf(buffer: TfBuffer, msg: Any, static: bool = False) -> int:
    """Add the transforms of one ``tf2_msgs/TFMessage`` (rclpy or rosbags) to ``buffer``; returns how many it took
    (the rest, unusable, are counted in ``buffer.rejected``)."""
    taken = 0
    for ts in msg.transforms:
        t, q = ts.transform.translation, ts.transform.rotation
        stamp = int(ts.header.stamp.sec) * 1_000_000_000 + int(ts.header.stamp.nanosec)
        taken += buffer.set_transform(str(ts.header.frame_id), str(ts.child_frame_id), stamp, (t.x, t.y, t.z),
                                      (q.x, q.y, q.z, q.w), static=static)
    return taken


def tf_message(transforms: Iterable[tuple[int, str, str, tuple[float, float, float], tuple[float, float, float, float]]]) -> Any:
    """A ``tf2_msgs/TFMessage`` (rosbags dataclass, for :func:`write_messages`) of
    ``(stamp_ns, parent, child, translation xyz, rotation xyzw)`` transforms."""
    types = typestore().types
    header, time = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    vector, quaternion = types["geometry_msgs/msg/Vector3"], types["geometry_msgs/msg/Quaternion"]
    stamped, transform = types["geometry_msgs/msg/TransformStamped"], types["geometry_msgs/msg/Transform"]
    out = []
    for stamp, parent, child, (x, y, z), (qx, qy, qz, qw) in transforms:
        when = time(sec=int(stamp) // 1_000_000_000, nanosec=int(stamp) % 1_000_000_000)
        pose = transform(translation=vector(x=float(x), y=float(y), z=float(z)),
                         rotation=quaternion(x=float(qx), y=float(qy), z=float(qz), w=float(qw)))
        out.append(stamped(header=header(stamp=when, frame_id=parent), child_frame_id=child, transform=pose))
    return types[TF_MESSAGE](transforms=out)
