"""QoS of the predictor's topics."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: ``tracks`` and ``tracks_poses`` (in): best effort takes reliable and best-effort trackers; 1 s of a 10 Hz tracker
#: may wait while a tick runs.
TRACKS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
#: ``map`` (in) and ``predicted_costmap`` (out): latched, as Nav2's map server publishes.
MAP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: ``predicted_paths``, ``predicted_points`` and ``predicted_people`` (out).
OUTPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.RELIABLE)
