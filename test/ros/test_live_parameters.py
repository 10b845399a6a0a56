"""Every run-time tunable, set on a running node, changes the behaviour it names (one table, one row per parameter).

Each row runs two active predictor nodes on the same input: a control, left alone, and a tuned one whose parameter is
set mid-run through the node's own ``set_parameters`` (rclpy's range check, the integer-to-float pre-set callback and
the node's reconfigure callback, as ``ros2 param set`` reaches them). Before the change both give identical output, so
a difference after it is the parameter's doing; each row then checks, on the outputs after the change, the effect the
parameter's description names, and that the control shows none of it. The inputs go through the nodes' callbacks at
chosen times (what their subscriptions and timer call), so the run is deterministic and fast: 10 Hz tracks, a tick
every 0.4 s, a wall in the map.

The table covers exactly the parameters the node declares as dynamic (not read-only); a new or renamed tunable fails
:func:`test_the_table_covers_every_tunable_the_node_declares` until it has a row.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rclpy.parameter import Parameter
from visualization_msgs.msg import Marker, MarkerArray

from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.ros.messages import occupancy_grid_message
from stgnit_ros.ros.node import PredictorNode
from stgnit_ros.ros.point_cloud import cloud_points
from stgnit_ros.ros.predicted_tracks import SOURCE_MODEL
from stgnit_ros.weights import weights_dir
from test.ros.test_node import model_override

pytestmark = pytest.mark.usefixtures("rclpy_context")

START = 1_000_000_000_000
TRACKER_DT = 100_000_000
PERIOD = 400_000_000
#: Seconds of input before the change (8 steps of history filled) and after it.
BEFORE_S, AFTER_S = 4.0, 2.4
WALL_X = 3.0
CHANGE_NS = START + round(BEFORE_S * 1e9)


@dataclass
class Scene:
    """What both nodes receive. ``walkers``: ids 1..n walking along a wall (x = 3 m) 0.6 m from it at 0.8 m/s, one
    behind the other ``spacing`` apart (negative: the ids run against the walking direction)."""

    walkers: int = 4
    spacing: float = 1.5
    speed: float = 0.8
    #: Seconds the tracker's stamps lag the receive time.
    lag_s: float = 0.0
    #: Seconds the detections are made after the 0.1 s instants (their stamps say so; received at the instants).
    stamp_offset_s: float = 0.0
    #: A second tracker in marker namespace ``other`` (one walker, 8 m away).
    other_namespace: bool = False
    #: Walker 1 vanishes this many seconds after the change (None: never).
    vanish_after_s: float | None = None
    #: Walker 99 shows up in the last tracker message only (one detection: a stationary fallback).
    newcomer: bool = True
    #: OccupancyGrid value of the wall's cells (100 = certainly occupied).
    wall_value: int = 100
    #: ``(away from the wall, ahead)`` offsets (m) of each walker instead of the file of ``walkers``.
    offsets: tuple[tuple[float, float], ...] | None = None
    #: m/s of every walker towards the wall (+x), on top of ``speed`` along it.
    approach: float = 0.0
    #: m: Gaussian jitter on every detection (seeded by its time: both nodes get the same).
    jitter_m: float = 0.0

    def positions(self, t_s: float) -> np.ndarray:
        if self.offsets is not None:
            away, ahead = np.asarray(self.offsets, dtype=float).T
        else:
            away, ahead = np.zeros(self.walkers), -self.spacing * np.arange(self.walkers, dtype=float)
        return np.stack([WALL_X - 0.6 - away + self.approach * t_s, -3.0 + self.speed * t_s + ahead], axis=1)


def wall_message(value: int) -> Any:
    occupied = np.zeros((200, 200), dtype=bool)  # 0.1 m cells from (-10, -10): a wall at x = 3 m
    occupied[:, int((WALL_X + 10) / 0.1) : int((WALL_X + 10) / 0.1) + 2] = True
    msg = occupancy_grid_message(OccupancyMap(occupied, 0.1, np.array([-10.0, -10.0]), "map"), START)
    data = np.frombuffer(bytes(msg.data), dtype=np.int8).copy()
    data[data == 100] = value
    msg.data = data.tobytes()
    return msg


def markers(ids: np.ndarray, pos: np.ndarray, stamp_ns: int, namespace: str) -> list[Marker]:
    out = []
    for i, (x, y) in zip(ids.tolist(), pos.tolist()):
        m = Marker(ns=namespace, id=int(i), type=Marker.CYLINDER, action=Marker.ADD)
        m.header.frame_id = "map"
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
        m.pose.position.x, m.pose.position.y = float(x), float(y)
        m.pose.orientation.w = 1.0
        out.append(m)
    return out


def inputs(scene: Scene) -> list[tuple[int, str, Any]]:
    """``(time, 'tracks' | 'tick', message or None)`` in time order, from ``START`` to the end of the run."""
    end = START + round((BEFORE_S + AFTER_S) * 1e9)
    change = START + round(BEFORE_S * 1e9)
    events: list[tuple[int, str, Any]] = []
    last_tracks = max(range(START, end + 1, TRACKER_DT))
    for t in range(START, end + 1, TRACKER_DT):
        stamp = t - round(scene.lag_s * 1e9) + round(scene.stamp_offset_s * 1e9)
        t_s = (stamp - START) / 1e9
        ids = np.arange(1, scene.walkers + 1)
        pos = scene.positions(t_s)
        if scene.jitter_m:
            pos = pos + np.random.default_rng(t).normal(0.0, scene.jitter_m, pos.shape)
        if scene.vanish_after_s is not None and t > change + scene.vanish_after_s * 1e9:
            ids, pos = ids[1:], pos[1:]
        ms = markers(ids, pos, stamp, "people")
        if scene.other_namespace:
            ms += markers(np.array([7]), np.array([[-1.0, -3.0 + 0.8 * t_s]]), stamp, "other")
        if scene.newcomer and t == last_tracks:
            ms += markers(np.array([99]), np.array([[-1.5, 5.0]]), stamp, "people")
        events.append((t, "tracks", MarkerArray(markers=ms)))
    for t in range(START + PERIOD // 4, end + PERIOD, PERIOD):
        events.append((t, "tick", None))
    events.sort(key=lambda e: (e[0], e[1] == "tick"))
    return events


@dataclass
class Row:
    """One tunable: the value it is set to, the scene and starting settings of both nodes, and the effect to check
    (``effect(control, tuned)`` on the outputs after the change)."""

    value: Any
    effect: Callable[[Run, Run], None]
    scene: Scene = field(default_factory=Scene)
    start: dict[str, Any] = field(default_factory=dict)
    #: Run both nodes on the shipped default model instead of the random tiny one (a row whose effect needs paths that
    #: follow the walkers).
    shipped_model: bool = False


class Run:
    """One active node fed the scene; ``outputs`` after the change: ``(TickResult, MarkerArray, PointCloud2)`` per tick."""

    def __init__(self, checkpoint: Path, start: dict[str, Any]) -> None:
        self.node = PredictorNode(parameter_overrides=model_override(checkpoint, **start))
        assert self.node.lifecycle_state == "active"
        self._service = self.node.service
        self.before: list[tuple] = []
        self.outputs: list[tuple] = []
        #: ``predicted_costmap`` of each tick in ``outputs``.
        self.costmaps: list[Any] = []

    @property
    def service(self):
        """The node's prediction service (kept after :meth:`close`, with its counters and map)."""
        return self._service

    def close(self) -> None:
        self.node.destroy_node()

    def feed(self, events: list[tuple[int, str, Any]], into: list) -> None:
        cb = self.node.callbacks
        for t, kind, msg in events:
            if kind == "tracks":
                cb.on_tracks(msg, t)
            else:
                out = cb.on_tick(t)
                assert out is not None, dict(self.service.dropped)
                into.append(out)
                if into is self.outputs:
                    self.costmaps.append(cb.costmap)

    def results(self):
        return [r for r, _, _ in self.outputs]

    def last(self):
        return self.outputs[-1][0]

    def cloud_sizes(self) -> list[int]:
        """Points of the model's paths in each cloud (not the fallbacks')."""
        return [int((cloud_points(c)["source"] == SOURCE_MODEL).sum()) for _, _, c in self.outputs]

    def cost_values(self) -> list[np.ndarray]:
        """``[H, W]`` cell values of each ``predicted_costmap``."""
        return [np.frombuffer(bytes(m.data), dtype=np.int8).reshape(m.info.height, m.info.width) for m in self.costmaps]

    def obstacle_counts(self) -> list[int]:
        return [len(r.obstacles) for r in self.results()]


def xy(cloud) -> np.ndarray:
    pts = cloud_points(cloud)
    return np.stack([pts["x"], pts["y"]], axis=1).astype(np.float64)


def same_output(a: tuple, b: tuple) -> bool:
    ra, rb = a[0], b[0]
    return (np.array_equal(ra.ids, rb.ids) and np.array_equal(ra.paths, rb.paths, equal_nan=True)
            and np.array_equal(xy(a[2]), xy(b[2])))


def paths_differ(control: Run, tuned: Run) -> bool:
    return any(not np.array_equal(c[0].paths, t[0].paths, equal_nan=True) for c, t in zip(control.outputs, tuned.outputs))


# --- the effects -------------------------------------------------------------------------------------------------


def fewer_modes(control: Run, tuned: Run) -> None:  # num_modes 3 -> 1
    assert all(r.paths.shape[0] == 1 for r in tuned.results()) and all(r.paths.shape[0] == 3 for r in control.results())
    assert tuned.cloud_sizes()[-1] * 3 == control.cloud_sizes()[-1]
    modes = {m.ns.rsplit("/", 1)[-1] for m in tuned.outputs[-1][1].markers if m.action == Marker.ADD and "/mode" in m.ns}
    assert modes == {"mode0"}


def no_obstacle_nodes(control: Run, tuned: Run) -> None:  # use_obstacles -> False
    assert all(r.first_pass_only and len(r.obstacles) == 0 for r in tuned.results())
    assert all(not r.first_pass_only for r in control.results()) and min(control.obstacle_counts()) > 0


def fewer_obstacle_nodes(control: Run, tuned: Run) -> None:  # obstacle_distance 0.8 -> 0.1, max_obstacle_nodes -> 3
    assert sum(tuned.obstacle_counts()) < sum(control.obstacle_counts())
    assert paths_differ(control, tuned)


def at_most_3_obstacle_nodes(control: Run, tuned: Run) -> None:
    assert max(tuned.obstacle_counts()) <= 3 < max(control.obstacle_counts())


def wall_not_occupied(control: Run, tuned: Run) -> None:  # occupied_threshold 65 -> 90, the wall's cells at 80
    assert tuned.service.map is not None and not tuned.service.map.occupied.any()
    assert control.service.map.occupied.any()
    assert max(tuned.obstacle_counts()) == 0 < min(control.obstacle_counts())


def reordered(control: Run, tuned: Run) -> None:  # use_clustering -> False: input order, different predictions
    assert paths_differ(control, tuned)
    assert all(np.array_equal(c[0].ids, t[0].ids) for c, t in zip(control.outputs, tuned.outputs))


def through_the_wall(control: Run, tuned: Run) -> None:  # stop_at_obstacles -> False, walkers heading into the wall
    # the stop layer ends every path before the wall; without it the network's own paths go into or past it
    assert all(np.nanmax(r.paths[..., 0]) < WALL_X for r in control.results())
    assert any(np.nanmax(r.paths[..., 0]) >= WALL_X for r in tuned.results())
    assert all(not r.first_pass_only for r in tuned.results())


def jitter_read_as_velocity(control: Run, tuned: Run) -> None:  # smooth_history -> False, 5 cm jitter on the walkers
    # the walkers' true motion: 0.8 m/s along +y, 0.32 m a step; the first path's mean step is off by the jitter's
    # velocity when the history is not smoothed
    def step_error(run: Run) -> float:
        errs = []
        for r in run.results():
            ok = np.isin(r.ids, np.arange(1, 5))
            steps = np.diff(r.paths[0][:, ok], axis=0).mean(axis=0)  # [n, 2] mean step of the first path
            errs.append(np.linalg.norm(steps - np.array([0.0, 0.32]), axis=-1))
        return float(np.mean(np.concatenate(errs)))

    assert paths_differ(control, tuned)
    assert step_error(tuned) > 1.15 * step_error(control)  # 0.136 against 0.108 m a step with the shipped model


def forgotten_sooner(control: Run, tuned: Run) -> None:  # stale_timeout_s 3.2 -> 0.8, walker 1 gone 0.4 s after the change
    assert 1 not in tuned.last().scene_ids and 1 in control.last().scene_ids
    assert tuned.service.skipped["stale_track"] >= 1 and control.service.skipped.get("stale_track", 0) == 0


def late_stamps_dropped(control: Run, tuned: Run) -> None:  # max_latency_s 1.5 -> 0.5, stamps 1.0 s behind
    assert tuned.service.dropped.get("stamp_too_late", 0) > 0 and "stamp_too_late" not in control.service.dropped
    assert control.last().latency_ns >= 800_000_000  # the control predicts from the lagging stamps


def other_namespace_ignored(control: Run, tuned: Run) -> None:  # track_namespaces ['*'] -> ['people']
    assert tuned.service.skipped["namespace_not_selected"] > 0 and control.service.skipped.get("namespace_not_selected", 0) == 0
    assert "other" in set(control.last().namespaces) and "other" not in set(tuned.last().namespaces)


def older_window(control: Run, tuned: Run) -> None:  # tick_delay_s 0.1 -> 0.3: the steps end 0.3 s before the tick
    for (c, _, _), (t, _, _) in zip(control.outputs, tuned.outputs):
        assert c.stamp_ns - t.stamp_ns == 200_000_000


def edges_changed(control: Run, tuned: Run) -> None:  # edge_radius, obstacle_edge_radius, edge_radius_min_tracks
    assert paths_differ(control, tuned)


def no_fallback(control: Run, tuned: Run) -> None:  # publish_fallback -> False: walker 99 (one detection) gets none
    assert 99 in control.last().fallback_ids.tolist() and len(tuned.last().fallback_ids) == 0
    fallback_markers = [m for m in tuned.outputs[-1][1].markers if "fallback" in m.ns and m.action == Marker.ADD]
    assert fallback_markers == []
    assert any("fallback" in m.ns and m.action == Marker.ADD for m in control.outputs[-1][1].markers)


def wider_fallback(control: Run, tuned: Run) -> None:  # fallback_radius_m 0.5 -> 2.0
    c, t = control.last(), tuned.last()
    assert t.fallback_radius.tolist() == [2.0] and c.fallback_radius.tolist() == [0.5]
    sizes = {m.scale.x for m in tuned.outputs[-1][1].markers if "fallback" in m.ns and m.action == Marker.ADD}
    assert sizes and all(s != 0.0 for s in sizes)
    assert sizes != {m.scale.x for m in control.outputs[-1][1].markers if "fallback" in m.ns and m.action == Marker.ADD}


def shorter_cloud(control: Run, tuned: Run) -> None:  # cloud_horizon_s 4.8 -> 1.2: 3 of 12 steps
    assert all(t * 4 == c for c, t in zip(control.cloud_sizes(), tuned.cloud_sizes()))


def top_mode_only(control: Run, tuned: Run) -> None:  # cloud_modes all -> top1
    assert all(t * 3 == c for c, t in zip(control.cloud_sizes(), tuned.cloud_sizes()))


def likely_modes_only(control: Run, tuned: Run) -> None:  # cloud_modes 'above' on both, cloud_min_probability 0 -> 0.4
    assert all(t < c for c, t in zip(control.cloud_sizes(), tuned.cloud_sizes()))


def inflated(control: Run, tuned: Run) -> None:  # cloud_inflation_m 0 -> 0.3: a ring around each point
    assert all(t > c for c, t in zip(control.cloud_sizes(), tuned.cloud_sizes()))
    pts, base = (xy(run.outputs[-1][2]) for run in (tuned, control))
    nearest = np.min(np.linalg.norm(pts[:, None] - base[None], axis=2), axis=1)
    assert np.isclose(nearest.max(), 0.3, atol=1e-3)


def capped_predictions(control: Run, tuned: Run) -> None:  # max_predicted_tracks 200 -> 2 with 4 walkers
    assert all(len(r.ids) <= 2 for r in tuned.results()) and len(control.last().ids) == 4
    assert tuned.service.dropped.get("over_max_predicted", 0) > 0 and "over_max_predicted" not in control.service.dropped


def slow_limit(control: Run, tuned: Run) -> None:  # max_speed_mps 10 -> 0.5 with walkers at 0.8 m/s
    assert tuned.service.dropped.get("impossible_jump", 0) > 0 and "impossible_jump" not in control.service.dropped


def split_scenes(control: Run, tuned: Run) -> None:  # scene_split_m 50 -> 1.0 with walkers 1.5 m apart
    assert all(r.scene_groups >= 4 for r in tuned.results()) and all(r.scene_groups == 1 for r in control.results())


#: 30 walkers (above any edge_radius_min_tracks up to 30); neighbours 3 m apart: within edge_radius (4 m) of the next, not of the one after,
#: and a walker's obstacle nodes (at the wall beside it) beyond obstacle_edge_radius (2 m) of the next walker.
def latest_detection_history(control: Run, tuned: Run) -> None:  # history_sampling interpolate -> latest
    # detections made 0.15 s before the grid instants: 'latest' takes the step's latest detection as it is (0.12 m
    # back along the walk), 'interpolate' the position at the instant
    c, t = control.last(), tuned.last()
    assert np.array_equal(c.scene_ids, t.scene_ids)
    walkers = np.isin(c.scene_ids, [1, 2, 3, 4])
    shift = t.history[-1, walkers, 1] - c.history[-1, walkers, 1]  # along the walk (+y)
    np.testing.assert_allclose(shift, -0.8 * 0.15, atol=0.01)


def tighter_tolerance(control: Run, tuned: Run) -> None:  # history_tolerance_s 0.2 -> 0.02, detections 0.05 s off
    # every detection 0.05 s from an instant: none within 0.02 s leaves gaps, and nobody is predicted
    assert np.isnan(tuned.last().history).all() and len(tuned.last().ids) == 0
    assert np.isfinite(control.last().history).any() and len(control.last().ids) == 4


def higher_points(control: Run, tuned: Run) -> None:  # cloud_z_m 0.5 -> 1.2
    for (_, _, c), (_, _, t) in zip(control.outputs, tuned.outputs):
        assert np.all(cloud_points(t)["z"] == np.float32(1.2)) and np.all(cloud_points(c)["z"] == np.float32(0.5))


def fewer_costly_cells(control: Run, tuned: Run) -> None:  # cost_grid_horizon_s 2.4 -> 0.4: one step ahead only
    for c, t in zip(control.cost_values(), tuned.cost_values()):
        assert 0 < (t > 0).sum() < (c > 0).sum()


def slower_decay(control: Run, tuned: Run) -> None:  # cost_grid_decay_s 1.2 -> 100: the far steps cost almost as much
    for c, t in zip(control.cost_values(), tuned.cost_values()):
        assert c.shape == t.shape and (t >= c).all() and t.astype(int).sum() > c.astype(int).sum()


def wider_cost(control: Run, tuned: Run) -> None:  # cost_grid_radius_m 0.3 -> 1.0
    for c, t in zip(control.cost_values(), tuned.cost_values()):
        assert (t > 0).sum() > (c > 0).sum()


def coarser_cost(control: Run, tuned: Run) -> None:  # cost_grid_resolution_m 0.1 -> 0.5
    for c, t in zip(control.costmaps, tuned.costmaps):
        assert t.info.resolution == pytest.approx(0.5) and c.info.resolution == pytest.approx(0.1)
        assert t.info.width * t.info.height < c.info.width * c.info.height


def smaller_cost_grid(control: Run, tuned: Run) -> None:  # cost_grid_size_m 30 -> 2
    for c, t in zip(control.costmaps, tuned.costmaps):
        assert max(t.info.width, t.info.height) * t.info.resolution <= 2.0 + 2 * t.info.resolution
        assert max(c.info.width, c.info.height) * c.info.resolution > 4.0


def capped_cost(control: Run, tuned: Run) -> None:  # cost_grid_max_value 98 -> 10
    for c, t in zip(control.cost_values(), tuned.cost_values()):
        assert 0 < t.max() <= 10 < c.max()


CROWD = Scene(walkers=30, spacing=3.0)

TABLE: dict[str, Row] = {
    "num_modes": Row(1, fewer_modes),
    "use_obstacles": Row(False, no_obstacle_nodes),
    "obstacle_distance": Row(0.1, fewer_obstacle_nodes),
    "max_obstacle_nodes": Row(3, at_most_3_obstacle_nodes),
    "occupied_threshold": Row(90, wall_not_occupied, Scene(wall_value=80)),
    # two walking side by side 0.9 m apart (one DBSCAN cluster) and one 3 m ahead between them: by position the third
    # comes between the pair, by cluster before it
    "use_clustering": Row(False, reordered, Scene(walkers=3, offsets=((0.0, 0.0), (0.9, 0.0), (0.3, 3.0)))),
    # three walkers 4.1-4.9 m from the wall at the start, 0.5 m/s towards it: 1.2-2.0 m from it at the end, their paths
    # (4.8 s ahead) cross it
    "stop_at_obstacles": Row(False, through_the_wall, Scene(walkers=3, approach=0.5,
                                                            offsets=((3.5, 0.0), (3.9, 1.5), (4.3, -1.5))),
                             shipped_model=True),
    "smooth_history": Row(False, jitter_read_as_velocity, Scene(jitter_m=0.05), shipped_model=True),
    "stale_timeout_s": Row(0.8, forgotten_sooner, Scene(vanish_after_s=0.0)),
    "max_latency_s": Row(0.5, late_stamps_dropped, Scene(lag_s=1.0)),
    "track_namespaces": Row(["people"], other_namespace_ignored, Scene(other_namespace=True)),
    "tick_delay_s": Row(0.3, older_window),
    "edge_radius": Row(0.0, edges_changed, CROWD),
    "obstacle_edge_radius": Row(0.0, edges_changed, CROWD),
    "edge_radius_min_tracks": Row(1000, edges_changed, CROWD),
    "publish_fallback": Row(False, no_fallback),
    "fallback_radius_m": Row(2, wider_fallback),  # an integer for a float: taken as 2.0
    "cloud_horizon_s": Row(1.2, shorter_cloud),
    "cloud_modes": Row("top1", top_mode_only),
    "cloud_min_probability": Row(0.4, likely_modes_only, start={"cloud_modes": "above"}),
    "cloud_inflation_m": Row(0.3, inflated),
    "max_predicted_tracks": Row(2, capped_predictions),
    "max_speed_mps": Row(0.5, slow_limit),
    "scene_split_m": Row(1.0, split_scenes),
    "cloud_z_m": Row(1.2, higher_points),
    "cost_grid_horizon_s": Row(0.4, fewer_costly_cells),
    "cost_grid_decay_s": Row(100, slower_decay),  # an integer for a float
    "cost_grid_radius_m": Row(1.0, wider_cost),
    "cost_grid_resolution_m": Row(0.5, coarser_cost),
    "cost_grid_size_m": Row(2.0, smaller_cost_grid),
    "cost_grid_max_value": Row(10, capped_cost),
    "history_sampling": Row("latest", latest_detection_history, Scene(stamp_offset_s=-0.15)),
    "history_tolerance_s": Row(0.02, tighter_tolerance, Scene(stamp_offset_s=-0.05)),
}


def declared_tunables(checkpoint: Path) -> set[str]:
    """The node's dynamic parameters, from its declarations (``read_only`` false), less rclpy's own."""
    node = PredictorNode(parameter_overrides=model_override(checkpoint, autostart=False))
    try:
        names = [n for n in node._parameters if n not in ("use_sim_time", "start_type_description_service")]  # noqa: SLF001
        return {d.name for d in node.describe_parameters(names) if not d.read_only}
    finally:
        node.destroy_node()


#: Settings of both nodes in every row (the cloud of every mode over the whole horizon), then the row's own.
BASE = {"cloud_modes": "all", "cloud_horizon_s": 4.8}


def test_the_table_covers_every_tunable_the_node_declares(tiny_checkpoint: Path) -> None:
    """Catches a tunable added (or renamed) without a row here, and a row for a parameter that is not dynamic."""
    assert set(TABLE) == declared_tunables(tiny_checkpoint)


@pytest.mark.parametrize("name", sorted(TABLE))
def test_a_live_change_has_the_effect_it_names(tiny_checkpoint: Path, name: str) -> None:
    """Catches a tunable that is accepted but not applied (the config changes, the behaviour does not), applied to
    the wrong setting, or applied only at the next configure: the tuned node's outputs after the change must show the
    row's effect and the control's must not."""
    row = TABLE[name]
    checkpoint = weights_dir() / "stgnit_all.pt" if row.shipped_model else tiny_checkpoint
    events = inputs(row.scene)
    start = {**BASE, **row.start}
    control = control_run(checkpoint, row.scene, start, events)
    tuned = Run(checkpoint, start)
    try:
        tuned.node.callbacks.on_map(wall_message(row.scene.wall_value), START)
        tuned.feed([e for e in events if e[0] < CHANGE_NS], tuned.before)
        assert len(control.before) >= 10 and all(same_output(a, b) for a, b in zip(control.before, tuned.before))
        assert control.before[-1][0].ids.size > 0  # predicting before the change
        result = tuned.node.set_parameters([Parameter(name, value=row.value)])[0]
        assert result.successful, result.reason
        got = tuned.node.get_parameter(name).value
        assert (list(got) if isinstance(row.value, list) else got) == row.value
        tuned.feed([e for e in events if e[0] >= CHANGE_NS], tuned.outputs)
        assert len(tuned.outputs) == len(control.outputs) >= 5
        row.effect(control, tuned)
    finally:
        tuned.close()


#: Control runs already made, by scene and settings (rows with the same ones share one; their nodes are gone, their
#: services and outputs kept).
_CONTROLS: dict[str, Run] = {}


def control_run(checkpoint: Path, scene: Scene, start: dict[str, Any], events: list[tuple[int, str, Any]]) -> Run:
    """The control of a row: a node with ``start`` fed the whole scene, nothing changed (one per scene and settings)."""
    key = repr((checkpoint, scene, sorted(start.items())))
    if key not in _CONTROLS:
        run = Run(checkpoint, start)
        try:
            run.node.callbacks.on_map(wall_message(scene.wall_value), START)
            run.feed([e for e in events if e[0] < CHANGE_NS], run.before)
            run.feed([e for e in events if e[0] >= CHANGE_NS], run.outputs)
        finally:
            run.close()
        _CONTROLS[key] = run
    return _CONTROLS[key]
