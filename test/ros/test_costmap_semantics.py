"""The costmap semantics of the outputs, against the rules of Nav2 Jazzy's costmap code and the docs' examples.

The rules are those of nav2_costmap_2d (Jazzy): ``ObservationBuffer::bufferCloud`` keeps the points whose z, after
the transform into the costmap's global frame, lies in the source's ``[min_obstacle_height, max_obstacle_height]``
(defaults 0.0 and 0.0); ``ObstacleLayer::updateBounds`` then drops points below the layer's own
``min_obstacle_height`` (default 0.0) or above its ``max_obstacle_height`` (default 2.0); ``isCurrent`` fails a
source whose last cloud is older than a non-zero ``expected_update_rate``; ``StaticLayer::interpretValue`` reads an
OccupancyGrid value as unknown (255 = -1), inscribed (99), lethal (>= ``lethal_cost_threshold``, 100), free
(``trinary_costmap``, the default) or ``value / 100 * 254``. Each test checks one of the docs' choices with these
rules, over the node's real messages (and DDS where a subscriber's view matters).
"""

from __future__ import annotations

import dataclasses
import re
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import Marker, MarkerArray

from stgnit_ros.core.service import ServiceConfig
from stgnit_ros.ros.costmap_message import predicted_cost_message
from stgnit_ros.ros.messages import track_markers_message
from stgnit_ros.ros.point_cloud import cloud_points, predicted_points_message
from test.ros.test_costmap_source import NAV2_SENSOR_QOS, spin_until
from test.ros.test_messages import CV_PATH, tick_result
from test.ros.test_node import predictor_and_peer

pytestmark = pytest.mark.usefixtures("rclpy_context")

REPO = Path(__file__).resolve().parents[2]
#: Nav2 Jazzy ObstacleLayer defaults: the layer's own band, and an observation source's.
LAYER_BAND = (0.0, 2.0)
SOURCE_BAND_DEFAULT = (0.0, 0.0)
#: What nav2_costmap_2d's StaticLayer subscribes map_topic with (map_subscribe_transient_local: true).
STATIC_LAYER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)


def docs_costmap_layers() -> dict[str, dict]:
    """``{plugin: layer parameters}`` of the YAML examples in docs/node.md's "Using it in a Nav2 costmap"."""
    text = (REPO / "docs" / "node.md").read_text()
    section = text[text.index("## Using it in a Nav2 costmap"): text.index("## Parameters")]
    layers = {}
    for block in re.findall(r"```yaml\n(.*?)```", section, flags=re.S):
        data = yaml.safe_load(block)
        params = data.get("local_costmap", {}).get("local_costmap", {}).get("ros__parameters", data)
        for value in params.values():
            if isinstance(value, dict) and "plugin" in value:
                layers[value["plugin"]] = {**value, "_costmap": params}
    return layers


def kept_by_obstacle_layer(cloud: PointCloud2, z_offset: float, source_band: tuple[float, float],
                           layer_band: tuple[float, float] = LAYER_BAND) -> np.ndarray:
    """``[N]`` bool: the points an ObstacleLayer marks after a transform into its frame that adds ``z_offset``."""
    z = cloud_points(cloud)["z"].astype(np.float64) + z_offset
    in_source = (z >= source_band[0]) & (z <= source_band[1])  # bufferCloud: inclusive
    return in_source & ~(z < layer_band[0]) & ~(z > layer_band[1])  # updateBounds


def test_the_cloud_stays_inside_the_height_bands_after_a_small_z_offset() -> None:
    """Catches: points at z = 0 on the band's lower bound (a map -> odom transform adding -1 cm drops them all)."""
    layers = docs_costmap_layers()
    result = tick_result(fallback=[(21, "cv", CV_PATH, 0.0)])
    cloud = predicted_points_message(result)  # the defaults
    for plugin in ("nav2_costmap_2d::ObstacleLayer", "spatio_temporal_voxel_layer/SpatioTemporalVoxelLayer"):
        source = layers[plugin]["predicted"]
        band = (source["min_obstacle_height"], source["max_obstacle_height"])
        layer_band = (layers[plugin].get("min_obstacle_height", LAYER_BAND[0]), layers[plugin].get("max_obstacle_height", LAYER_BAND[1]))
        for dz in (-0.3, -0.05, -0.01, 0.0, 0.01, 0.05, 0.3):
            assert kept_by_obstacle_layer(cloud, dz, band, layer_band).all(), (plugin, dz)
    at_zero = predicted_points_message(result, dataclasses.replace(ServiceConfig(), cloud_z_m=0.0))
    assert not kept_by_obstacle_layer(at_zero, -0.01, (0.0, 2.0)).any()  # the former z = 0: all lost
    assert not kept_by_obstacle_layer(cloud, 0.0, SOURCE_BAND_DEFAULT).any()  # Nav2's source default: set the band


def test_the_costmap_cloud_defaults_are_the_near_term_of_the_top_mode() -> None:
    """Catches: 4.8 s of every mode marked as obstacles now (the former defaults)."""
    prob = np.array([[0.6, 0.5], [0.3, 0.45], [0.1, 0.05]])
    pts = cloud_points(predicted_points_message(tick_result(probabilities=prob)))
    assert set(pts["mode"].tolist()) == {0} and float(pts["t"].max()) <= 1.2 + 1e-6 and len(pts) == 2 * 3


def test_no_source_fails_the_controller_when_the_predictor_pauses() -> None:
    """Catches: expected_update_rate > 0 in the examples (ObservationBuffer::isCurrent turns false after a pause,
    and the controller fails); the obstacle layer and STVL sources watch the cloud only, each in a layer of its own
    (its clearing cannot erase the lidar's obstacles), with sensor_frame set (ranges from the robot)."""
    layers = docs_costmap_layers()
    for plugin in ("nav2_costmap_2d::ObstacleLayer", "spatio_temporal_voxel_layer/SpatioTemporalVoxelLayer"):
        layer = layers[plugin]
        assert layer["observation_sources"] == "predicted", plugin  # the predictions only: a layer of their own
        source = layer["predicted"]
        assert source["topic"] == "/predicted_points" and source["sensor_frame"] == "base_link", plugin
        rate, last_update, now = source["expected_update_rate"], 0.0, 30.0  # a 30 s pause
        assert rate == 0.0 or now - last_update <= rate, plugin  # isCurrent


def static_layer_cost(value: np.ndarray, trinary: bool, lethal: int = 100, inscribed: int = 99, unknown: int = 255) -> np.ndarray:
    """nav2_costmap_2d ``StaticLayer::interpretValue`` (track_unknown_space true) of OccupancyGrid values (as uint8)."""
    v = np.asarray(value, dtype=np.int64) % 256
    out = np.where(v >= lethal, 254, 0 if trinary else np.floor(v / lethal * 254)).astype(np.int64)
    out = np.where(v == inscribed, 253, out)
    return np.where(v == unknown, 255, out)


def test_the_cost_grid_is_graded_and_never_lethal_in_the_documented_static_layer() -> None:
    """Catches: values read as free (trinary_costmap left true), a grid whose strongest cell is lethal or inscribed,
    or a layer that would overwrite the lidar's obstacles (use_maximum false)."""
    layer = docs_costmap_layers()["nav2_costmap_2d::StaticLayer"]
    costmap = layer["_costmap"]
    assert layer["map_topic"] == "/predicted_costmap" and layer["map_subscribe_transient_local"] is True
    assert layer["subscribe_to_updates"] is False  # whole grids each tick
    assert costmap["trinary_costmap"] is False and costmap["use_maximum"] is True and costmap["rolling_window"] is True
    prob = np.array([[0.7, 0.4], [0.2, 0.35], [0.1, 0.25]])
    msg = predicted_cost_message(tick_result(probabilities=prob, fallback=[(21, "cv", CV_PATH, 0.0)]))
    values = np.frombuffer(bytes(msg.data), dtype=np.int8)
    cost = static_layer_cost(values, trinary=costmap["trinary_costmap"])
    assert msg.header.frame_id == "map" and values.min() >= 0 and values.max() <= 98
    assert cost.max() < 253 and len(np.unique(cost)) > 5  # graded, below inscribed and lethal
    assert (static_layer_cost(values, trinary=True) == 0).all()  # Nav2's default would drop it all


def test_predictions_vanish_when_the_node_deactivates(tiny_checkpoint: Path) -> None:
    """Catches: a costmap keeping the last non-empty cloud or grid of a stopped predictor (and RViz its paths)."""
    predictor, peer, executor = predictor_and_peer(tiny_checkpoint, "stgnit_test_vanish")
    clouds: list[PointCloud2] = []
    grids: list[OccupancyGrid] = []
    paths: list[MarkerArray] = []
    peer.create_subscription(PointCloud2, "predicted_points", clouds.append, NAV2_SENSOR_QOS)
    peer.create_subscription(OccupancyGrid, "predicted_costmap", grids.append, STATIC_LAYER_QOS)
    peer.create_subscription(MarkerArray, "predicted_paths", paths.append, 10)
    tracker = peer.create_publisher(MarkerArray, "tracks", 10)
    start, last = time.monotonic(), [0.0]
    ids = np.array([1, 2])

    def publish() -> None:
        if time.monotonic() - last[0] >= 0.1:
            last[0] = time.monotonic()
            t = time.monotonic() - start
            tracker.publish(track_markers_message(ids, np.stack([0.8 * t + 2.0 * ids, -ids], 1), "map",
                                                  peer.get_clock().now().nanoseconds))

    try:
        assert spin_until(executor, lambda: any(c.width > 0 for c in clouds)
                          and any(np.frombuffer(bytes(g.data), np.int8).max() > 0 for g in grids), 20.0, publish)
        shape = (grids[-1].info.width, grids[-1].info.height)
        predictor.trigger_deactivate()
        assert spin_until(executor, lambda: clouds[-1].width == 0 and np.frombuffer(bytes(grids[-1].data), np.int8).max() == 0
                          and any(m.action == Marker.DELETEALL for m in paths[-1].markers), 3.0, lambda: None)
        assert clouds[-1].header.frame_id == "map" and grids[-1].info.width * grids[-1].info.height > 0
        late = Node("stgnit_test_vanish_late", namespace=predictor.get_namespace())  # a StaticLayer starting later
        late_grids: list[OccupancyGrid] = []
        late.create_subscription(OccupancyGrid, "predicted_costmap", late_grids.append, STATIC_LAYER_QOS)
        executor.add_node(late)
        assert spin_until(executor, lambda: bool(late_grids), 3.0, lambda: None)
        assert np.frombuffer(bytes(late_grids[-1].data), np.int8).max() == 0  # the latched grid is the free one
        assert (late_grids[-1].info.width, late_grids[-1].info.height) == shape  # the last grid's geometry, all free
        late.destroy_node()
    finally:
        executor.shutdown()
        peer.destroy_node()
        predictor.destroy_node()


def test_the_cost_grid_cannot_clear_a_lidar_obstacle() -> None:
    """Catches: a StaticLayer that overwrites (use_maximum false: a free prediction cell erases the lidar's lethal one).

    nav2_costmap_2d ``updateWithMax`` (rolling StaticLayer, use_maximum): a layer cell that is not NO_INFORMATION is
    written only where it is higher than the master's or the master's is unknown."""
    prob = np.array([[0.7, 0.4], [0.2, 0.35], [0.1, 0.25]])
    msg = predicted_cost_message(tick_result(probabilities=prob))
    grid = static_layer_cost(np.frombuffer(bytes(msg.data), dtype=np.int8), trinary=False).reshape(msg.info.height, msg.info.width)
    rng = np.random.default_rng(3)
    master = np.where(rng.random(grid.shape) < 0.2, 254, np.where(rng.random(grid.shape) < 0.1, 255, 0))  # lidar + unknown
    use_maximum = docs_costmap_layers()["nav2_costmap_2d::StaticLayer"]["_costmap"]["use_maximum"]
    take = (grid != 255) & ((master == 255) | (grid > master)) if use_maximum else np.ones(grid.shape, dtype=bool)
    merged = np.where(take, grid, master)
    assert (merged[master == 254] == 254).all()  # every lidar obstacle survives
    assert (merged >= np.where(master == 255, 0, master)).all() and (merged[grid > 0] > 0).all()
