"""Topic names and message types of the bags the replay reads and writes, and one step of tracks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TRACKS_TOPIC = "/tracks"
TRACKS_GT_TOPIC = "/tracks_gt"
MAP_TOPIC = "/map"
CLOCK_TOPIC = "/clock"

MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
POSE_ARRAY = "geometry_msgs/msg/PoseArray"
CLOCK = "rosgraph_msgs/msg/Clock"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"

TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"


@dataclass
class TrackStep:
    """The tracks observed at one 0.4 s step (one MarkerArray).

    Attributes:
        stamp_ns: detection time (header.stamp, and the bag's log time).
        ids: ``[N]`` int track ids.
        positions: ``[N, 2]`` float metres in the bag's frame.
    """

    stamp_ns: int
    ids: np.ndarray
    positions: np.ndarray

