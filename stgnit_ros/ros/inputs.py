"""Tracker inputs other than MarkerArray: ``geometry_msgs/PoseArray`` on ``tracks_poses``.

A PoseArray carries no ids, so its order does: **pose ``i`` is track ``i``**
(key ``(POSE_ARRAY_NAMESPACE, i)``), as the tracker's fixed slots. The
convention:

- the tracker keeps a person at the same index for as long as it tracks them;
- an empty slot is a pose whose position is NaN (any of x, y): the track in
  that slot ended (as a MarkerArray DELETE), and a later person may take the
  slot again; a tracker that only appends and drops must leave NaN gaps instead
  of shifting the people after the gap;
- the array's ``header.frame_id`` and ``header.stamp`` hold for every pose;
  orientation and z are ignored.

A tracker whose order changes from message to message must publish a
MarkerArray (ids in ``Marker.id``) instead: with this convention its people
would swap histories (the jump check, ``max_speed_mps``, catches only the
larger swaps).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from stgnit_ros.core.tracks import TrackUpdate
from stgnit_ros.ros.messages import stamp_to_ns

#: Marker-namespace-like prefix of PoseArray track keys, so they never collide with MarkerArray ids.
POSE_ARRAY_NAMESPACE = "pose_array"
#: The input topic of PoseArray trackers (relative, remappable).
POSES_TOPIC = "tracks_poses"


def track_update_from_pose_array(msg: Any, namespace: str = POSE_ARRAY_NAMESPACE) -> TrackUpdate:
    """A ``geometry_msgs/PoseArray`` as a :class:`TrackUpdate`: pose ``i`` is track ``(namespace, i)``.

    Poses with a NaN x or y are empty slots: their tracks end (``ended``). Other non-finite values (inf) are kept for
    the service to count (``non_finite_position``), as for markers. An empty array (nobody seen) changes nothing.
    """
    poses = msg.poses
    xy = np.array([(p.position.x, p.position.y) for p in poses], dtype=np.float64).reshape(len(poses), 2)
    empty = np.isnan(xy).any(axis=1)
    slots = np.arange(len(poses))
    observed = slots[~empty]
    return TrackUpdate(
        keys=[(namespace, int(i)) for i in observed],
        positions=xy[~empty],
        stamps_ns=np.full(len(observed), stamp_to_ns(msg.header.stamp), dtype=np.int64),
        frame_ids=[msg.header.frame_id] * len(observed),
        ended=[(namespace, int(i)) for i in slots[empty]],
    )


def pose_array_message(positions: np.ndarray, frame_id: str, stamp_ns: int) -> Any:
    """The PoseArray a slot tracker publishes: ``positions [N, 2]`` (NaN rows = empty slots), identity orientations."""
    from geometry_msgs.msg import Pose, PoseArray

    from stgnit_ros.ros.messages import ns_to_stamp

    msg = PoseArray()
    msg.header.frame_id = frame_id
    msg.header.stamp = ns_to_stamp(int(stamp_ns))
    for x, y in np.asarray(positions, dtype=np.float64).reshape(-1, 2):
        pose = Pose()
        pose.position.x, pose.position.y = float(x), float(y)
        pose.orientation.w = 1.0
        msg.poses.append(pose)
    return msg
