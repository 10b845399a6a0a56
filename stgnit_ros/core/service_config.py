"""Settings of the predictor node (one dataclass field per ROS parameter) and the step length.

Each field carries its parameter description and range (:func:`_param`); the node
declares its parameters from them and ``config/predictor.yaml`` documents them.
``ServiceConfig.RUNTIME_TUNABLE`` names the fields that may change while the
node runs (``PredictionService.reconfigure``); the others need a restart.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar

from stgnit_ros.config import STEP_S
from stgnit_ros.core.inference import BACKENDS
from stgnit_ros.core.tracks import ALL_NAMESPACES, HISTORY_SAMPLING


def _param(default: Any, description: str, lo: float | None = None, hi: float | None = None) -> Any:
    """A dataclass field that carries its ROS parameter description and range."""
    meta = {"description": description, "range": None if lo is None else (lo, hi)}
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass
class ServiceConfig:
    """Settings of the predictor node; one field per ROS parameter (``config/predictor.yaml``)."""

    rate_hz: float = _param(2.5, "prediction rate (Hz); each tick predicts with the 0.4 s steps that end at it", 0.1, 10.0)
    model_path: str = _param("", "checkpoint to load; empty = the shipped weights stgnit_ros/weights/stgnit_all.pt")
    backend: str = _param("onnxruntime", "network backend: 'onnxruntime' (the exported graphs beside the checkpoint, no torch) "
                          "or 'torch' (the checkpoint itself; needs the training requirements)")
    device: str = _param("cpu", "torch device, e.g. cpu or cuda (backend torch; ONNX Runtime runs on the CPU)")
    num_modes: int = _param(3, "predicted modes published per track (at most the model's modes)", 1, 20)
    obstacle_distance: float = _param(0.8, "occupied cells within this distance (m) of a first-pass path become obstacle nodes", 0.0, 10.0)
    max_obstacle_nodes: int = _param(48, "cap on obstacle nodes per prediction, nearest first", 0, 1000)
    use_obstacles: bool = _param(True, "run the second pass with obstacle nodes from the map")
    use_clustering: bool = _param(True, "order nodes by DBSCAN clusters (as trained); false = input order")
    stop_at_obstacles: bool = _param(
        True, "end each second-pass path before the first occupied cell of the map it would enter (the stop layer, a "
        "post-process); false = the network's own paths, its learned avoidance only",
    )
    smooth_history: bool = _param(
        True, "smooth each track's history before the network (a Kalman / RTS pass whose noise is the track's own jitter: "
        "a clean track is unchanged), so that tracker jitter is not read as velocity; false = the histories as tracked",
    )
    occupied_threshold: int = _param(65, "OccupancyGrid values at or above this are obstacles; -1 (unknown) is free", 1, 100)
    stale_timeout_s: float = _param(3.2, "tracks unseen this long (s) are forgotten", 0.4, 60.0)
    max_tracks: int = _param(
        500, "tracks held at most; when full, new tracks replace unconfirmed ones (seen at one step only) or those of "
        "a namespace holding more than its share, never established tracks (the rest is refused, counted)", 1, 100000,
    )
    track_namespaces: list[str] = _param([ALL_NAMESPACES], "marker namespaces that carry pedestrians; '*' = all")
    inference_threads: int = _param(1, "CPU threads of the network backend (a robot's cores are shared: docs/speed.md)", 1, 64)
    tick_delay_s: float = _param(0.1, "ticks predict with the steps that ended this long (s) before them: late detections count", 0.0, 0.4)
    edge_radius: float = _param(
        4.0, "m: in crowded scenes, pairs farther apart than this at every step both are seen get no edge (cost linear "
        "in the tracks); 0 = fully connected (the paper); overrides the checkpoint's setting (docs/speed.md)", 0.0, 100.0,
    )
    obstacle_edge_radius: float = _param(
        2.0, "m: the same for pairs of a pedestrian and an obstacle node; 0 = as edge_radius (docs/speed.md)", 0.0, 100.0,
    )
    edge_radius_min_tracks: int = _param(
        0, "the edge radii apply to scenes with at least this many tracks in the window, smaller ones are fully "
        "connected; 0 = every scene, as the shipped models were trained (docs/speed.md)", 0, 100000,
    )
    global_frame: str = _param("map", "histories live and outputs are published in this frame (REP-105 'map' or 'odom'); "
                               "detections and maps in other frames are transformed with tf2 or counted")
    max_latency_s: float = _param(
        1.5, "s: tolerated lag of detection stamps behind the clock: the scene's t0 moves back by whole 0.4 s steps "
        "to the newest detection within it; older detections are dropped (stamp_too_late)", 0.0, 3.2,
    )
    publish_fallback: bool = _param(True, "tracks in the window the model does not predict get a flagged fallback path "
                                    "(constant velocity, or stationary with fallback_radius_m when the speed is unknown)")
    fallback_radius_m: float = _param(0.5, "m: radius around a stationary fallback", 0.0, 10.0)
    cloud_horizon_s: float = _param(
        1.2, "s: predicted points up to this far ahead go into predicted_points (a costmap's obstacle layer marks every point "
        "as an obstacle now: the near term only)", 0.4, 4.8,
    )
    cloud_modes: str = _param("top1", "modes in predicted_points: 'all', 'top1' (mode 0: the single guess, or the most likely) or "
                              "'above' (probability >= cloud_min_probability)")
    cloud_min_probability: float = _param(0.0, "with cloud_modes 'above': modes below this probability are left out", 0.0, 1.0)
    cloud_inflation_m: float = _param(0.0, "m: 0 = one point per predicted position; > 0 adds a ring of points at this radius "
                                      "around each", 0.0, 5.0)
    cloud_z_m: float = _param(
        0.5, "m: height of the points of predicted_points, inside a costmap's height band and away from its bounds (Nav2's "
        "obstacle layer keeps 0.0 .. 2.0 by default: a point at z = 0 is lost to any small negative z after a transform)",
        -10.0, 10.0,
    )
    cost_grid_horizon_s: float = _param(2.4, "s: predicted positions up to this far ahead go into predicted_costmap", 0.4, 4.8)
    cost_grid_decay_s: float = _param(
        1.2, "s: predicted_costmap cost of a position t s ahead: cost_grid_max_value * mode probability * exp(-t / this)",
        0.1, 100.0,
    )
    cost_grid_radius_m: float = _param(0.3, "m: predicted_costmap cells within this distance of a predicted position take "
                                       "its cost (a person's extent; the costmap's inflation adds the robot's)", 0.0, 5.0)
    cost_grid_resolution_m: float = _param(0.1, "m: cell size of predicted_costmap", 0.01, 2.0)
    cost_grid_size_m: float = _param(30.0, "m: predicted_costmap covers the predicted positions, at most this on a side", 1.0, 500.0)
    cost_grid_max_value: int = _param(
        98, "predicted_costmap value of a certain position now (0 .. 98; Nav2's StaticLayer reads 99 as inscribed and 100 as "
        "lethal, and scales the rest by 254 / 100 with trinary_costmap false)", 1, 98,
    )
    max_predicted_tracks: int = _param(
        200, "cap on tracks the model predicts per tick, and on fallback paths (bounds the tick's cost whatever arrives): "
        "tracks seen at the most steps first, the rest counted (over_max_predicted, over_max_fallback)", 1, 100000,
    )
    max_speed_mps: float = _param(
        10.0, "m/s: a detection implying a faster move since the track's previous one is rejected (impossible_jump); "
        "three in a row restart the track there", 0.5, 1000.0,
    )
    history_sampling: str = _param(
        "interpolate", "how detections become the 0.4 s history: 'interpolate' (each track's position at the grid's "
        "instants, from the detections around them: trackers at any rate and with jittered stamps) or 'latest' (the "
        "latest detection in each step, at whatever time in the step it was made)",
    )
    history_tolerance_s: float = _param(
        0.2, "s: with history_sampling 'interpolate', detections at most this far from a grid instant give its "
        "position (interpolated, or extrapolated from one side); none that near leaves a gap", 0.01, 0.4,
    )
    scene_split_m: float = _param(
        50.0, "m: tracks farther than this from every track of a group are predicted as a separate scene (an outlier "
        "cannot move the others' predictions); 0 = one scene", 0.0, 1e7,
    )

    #: Fields that may change while the node runs (``PredictionService.reconfigure``); the rest need a restart.
    RUNTIME_TUNABLE: ClassVar[frozenset[str]] = frozenset({
        "num_modes", "use_obstacles", "obstacle_distance", "max_obstacle_nodes", "occupied_threshold", "use_clustering",
        "stop_at_obstacles", "smooth_history", "stale_timeout_s", "max_latency_s", "track_namespaces", "tick_delay_s",
        "edge_radius", "obstacle_edge_radius",
        "edge_radius_min_tracks", "publish_fallback", "fallback_radius_m", "cloud_horizon_s", "cloud_modes",
        "cloud_min_probability", "cloud_inflation_m", "cloud_z_m", "cost_grid_horizon_s", "cost_grid_decay_s",
        "cost_grid_radius_m", "cost_grid_resolution_m", "cost_grid_size_m", "cost_grid_max_value",
        "max_predicted_tracks", "max_speed_mps", "scene_split_m",
        "history_sampling", "history_tolerance_s",
    })
    #: Values of ``cloud_modes``.
    CLOUD_MODES: ClassVar[tuple[str, ...]] = ("all", "top1", "above")

    def graph_limits(self) -> dict[str, Any]:
        """The edge settings as ``ModelConfig`` fields (``edge_radius``, ``obstacle_edge_radius``,
        ``edge_radius_min_pedestrians``; None = no limit)."""
        radius = self.edge_radius or None
        return {"edge_radius": radius, "obstacle_edge_radius": self.obstacle_edge_radius or radius,
                "edge_radius_min_pedestrians": self.edge_radius_min_tracks}

    def __post_init__(self) -> None:
        for f in fields(self):
            bounds = f.metadata.get("range")
            value = getattr(self, f.name)
            default = f.default if f.default_factory is MISSING else f.default_factory()
            if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)  # rate_hz: 5 means 5.0
                setattr(self, f.name, value)
            elif isinstance(default, list) and isinstance(value, tuple):
                value = list(value)
                setattr(self, f.name, value)
            if isinstance(default, bool) != isinstance(value, bool) or not isinstance(value, type(default)):
                raise ValueError(f"{f.name} = {value!r} is a {type(value).__name__}, expected a {type(default).__name__}")
            if bounds is not None and not (bounds[0] <= value <= bounds[1]):
                raise ValueError(f"{f.name} = {value} is outside [{bounds[0]}, {bounds[1]}]")
        if not self.track_namespaces:
            raise ValueError(f"track_namespaces is empty: use ['{ALL_NAMESPACES}'] for all namespaces")
        if not self.global_frame or self.global_frame.startswith("/"):
            raise ValueError(f"global_frame = {self.global_frame!r}: give a tf2 frame name such as 'map' or 'odom' (no leading '/')")
        if self.history_sampling not in HISTORY_SAMPLING:
            raise ValueError(f"history_sampling = {self.history_sampling!r} is not one of {list(HISTORY_SAMPLING)}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend = {self.backend!r} is not one of {list(BACKENDS)}")
        if self.cloud_modes not in self.CLOUD_MODES:
            raise ValueError(f"cloud_modes = {self.cloud_modes!r} is not one of {list(self.CLOUD_MODES)}")

    @property
    def history_tolerance_ns(self) -> int:
        """``history_tolerance_s`` in nanoseconds."""
        return round(self.history_tolerance_s * 1e9)

    @property
    def period_ns(self) -> int:
        """Timer period in nanoseconds."""
        return round(1e9 / self.rate_hz)

    def resolved_model_path(self) -> Path:
        """``model_path``, or the shipped default when empty."""
        from stgnit_ros.weights import default_model_path

        return Path(self.model_path) if self.model_path else default_model_path()

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> ServiceConfig:
        """From a ``ros__parameters`` mapping (unknown keys are an error; ``use_sim_time`` is ROS's own)."""
        names = {f.name for f in fields(cls)}
        values = {k: v for k, v in values.items() if k != "use_sim_time"}
        unknown = set(values) - names
        if unknown:
            raise ValueError(f"unknown parameters: {sorted(unknown)}")
        return cls(**values)

    @classmethod
    def from_params_file(cls, path: Path | str, node_name: str = "stgnit_predictor") -> ServiceConfig:
        """From a ROS params file: the ``ros__parameters`` of the section for ``node_name``
        (``node_name``, ``/node_name``, ``/**/node_name`` or ``/**``)."""
        import yaml

        data = yaml.safe_load(Path(path).read_text()) or {}
        for key in (node_name, f"/{node_name}", f"/**/{node_name}", "/**"):
            if key in data:
                return cls.from_dict(dict(data[key].get("ros__parameters") or {}))
        raise ValueError(f"{path}: no section for {node_name} (or /**) with ros__parameters")


def step_ns() -> int:
    """One grid step in nanoseconds."""
    return round(STEP_S * 1e9)

