"""The predictor's managed outputs: ``predicted_paths``, ``predicted_points``, ``predicted_costmap`` and, where
``stgnit_msgs`` is built, ``predicted_people``; created at configure, enabled while active, destroyed at cleanup."""

from __future__ import annotations

from typing import Any

from nav_msgs.msg import OccupancyGrid
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header
from visualization_msgs.msg import Marker, MarkerArray

from stgnit_ros.ros.costmap_message import empty_cost_message
from stgnit_ros.ros.messages import DELETEALL, ns_to_stamp
from stgnit_ros.ros.point_cloud import empty_cloud_message
from stgnit_ros.ros.qos import MAP_QOS, OUTPUT_QOS
from stgnit_ros.ros.typed_output import TOPIC as PEOPLE_TOPIC


def publish(node: Any, publisher: Any, msg: Any) -> None:
    """Publish, unless the context is shutting down (SIGINT can land inside a timer callback)."""
    if publisher is None:
        return
    try:
        publisher.publish(msg)
    except Exception:
        if node.context.ok():
            raise


class OutputPublishers:
    """The lifecycle publishers of ``node``'s outputs (``people``: None where ``people_type`` is None)."""

    def __init__(self, node: Any, people_type: type | None) -> None:
        self._node = node
        self.paths = node.create_lifecycle_publisher(MarkerArray, "predicted_paths", OUTPUT_QOS)
        self.points = node.create_lifecycle_publisher(PointCloud2, "predicted_points", OUTPUT_QOS)
        self.costmap = node.create_lifecycle_publisher(OccupancyGrid, "predicted_costmap", MAP_QOS)
        self.people = node.create_lifecycle_publisher(people_type, PEOPLE_TOPIC, OUTPUT_QOS) if people_type is not None else None

    def costmap_wanted(self) -> bool:
        """Someone subscribes to ``predicted_costmap`` (else the tick need not build it: it costs milliseconds)."""
        return self.costmap.get_subscription_count() > 0

    def people_wanted(self) -> bool:
        """Someone subscribes to ``predicted_people``."""
        return self.people is not None and self.people.get_subscription_count() > 0

    def publish_tick(self, paths: MarkerArray, points: PointCloud2, costmap: Any, people: Any) -> None:
        """One tick's outputs (``costmap``, ``people``: None = not built this tick)."""
        publish(self._node, self.paths, paths)
        publish(self._node, self.points, points)
        if costmap is not None:
            publish(self._node, self.costmap, costmap)
        if people is not None:
            publish(self._node, self.people, people)

    def publish_nobody(self, frame: str, stamp_ns: int, last_costmap: Any) -> None:
        """Before the outputs go inactive: an empty cloud, a free cost grid (of ``last_costmap``'s geometry) and a
        DELETEALL of the markers, so a costmap or RViz holds no prediction of a node that stopped predicting."""
        publish(self._node, self.points, empty_cloud_message(frame, stamp_ns))
        publish(self._node, self.costmap, empty_cost_message(stamp_ns, frame, last_costmap))
        publish(self._node, self.paths, MarkerArray(markers=[Marker(header=Header(frame_id=frame, stamp=ns_to_stamp(stamp_ns)),
                                                                    action=DELETEALL)]))

    def destroy(self) -> None:
        for pub in (self.paths, self.points, self.costmap, self.people):
            if pub is not None:
                self._node.destroy_lifecycle_publisher(pub)
