"""Simulated crowds around static obstacles, written out as an STCrowd-format dataset.

A scene is a rectangular walkable area in front of a static LiDAR at the
origin (the STCrowd rig's frame: x forward, z up, the ground at
``-LidarConfig.height``), with one of three obstacle layouts (:data:`LAYOUTS`):

- ``columns``: six round or square columns on a jittered grid;
- ``doorway``: a wall across the area with one doorway, and a column;
- ``kiosk``: a rotated rectangular kiosk and two columns.

Pedestrians enter at random points of the area's edges (a Poisson stream),
optionally pass a random waypoint, and leave at another edge; JuPedSim
(collision-free speed model) walks them around the obstacles. People sitting
still (box height about 1.1 m) are placed too, as STCrowd has them. Positions
are sampled every 0.4 s after a warm-up. Every random choice comes from one
``numpy`` generator seeded with ``SceneConfig.seed``, so a seed gives the same
bytes.

:func:`write_stcrowd` writes ``anno/N.json`` (every pedestrian at every step:
the ground truth) and one LiDAR-like ``pcd/N/<k>.bin`` per step: a ray-cast of
a 16-beam spinning sensor against the ground, the obstacles (extruded
polygons) and the pedestrians (cylinders), float32 ``x, y, z, intensity``.

JuPedSim is imported only inside :func:`simulate_scene`: it is not a runtime
dependency of the node.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stgnit_ros.config import STEP_S

LAYOUTS = ("columns", "doorway", "kiosk")


@dataclass
class Obstacle:
    """A static obstacle: a polygon ``[K, 2]`` (metres, LiDAR frame) extruded from the ground to ``height``."""

    polygon: np.ndarray
    height: float
    kind: str


@dataclass
class Layout:
    """Obstacles of one scene plus where people sit.

    Attributes:
        name: the layout family (one of :data:`LAYOUTS`).
        area: ``(x0, y0, x1, y1)`` of the walkable rectangle.
        obstacles: the static obstacles.
        seats: ``[Q, 2]`` positions of sitting people.
    """

    name: str
    area: tuple[float, float, float, float]
    obstacles: list[Obstacle]
    seats: np.ndarray


@dataclass
class SceneConfig:
    """One simulated scene (all lengths in metres, times in seconds).

    Attributes:
        seed: seeds the layout, the spawns, the speeds and the LiDAR noise.
        layout: one of :data:`LAYOUTS`.
        duration_s: recorded time (steps of 0.4 s).
        warmup_s: simulated before recording starts, so the scene starts populated.
        area: ``(x0, y0, x1, y1)`` walkable rectangle; the LiDAR is at the origin.
        spawn_rate: pedestrians entering per second.
        speed_mean, speed_std: desired walking speed (clipped to 0.6..1.8 m/s).
        body_radius: JuPedSim body radius.
        waypoint_share: share of pedestrians who pass a random waypoint on the way.
        n_sitting: people sitting still.
        dt: simulator step.
    """

    seed: int = 0
    layout: str = "columns"
    duration_s: float = 90.0
    warmup_s: float = 15.0
    area: tuple[float, float, float, float] = (2.0, -6.0, 20.0, 6.0)
    spawn_rate: float = 0.7
    speed_mean: float = 1.25
    speed_std: float = 0.2
    body_radius: float = 0.2
    waypoint_share: float = 0.5
    n_sitting: int = 1
    dt: float = 0.01

    def __post_init__(self) -> None:
        if self.layout not in LAYOUTS:
            raise ValueError(f"unknown layout {self.layout!r}; expected one of {LAYOUTS}")
        if not self.duration_s >= STEP_S:
            raise ValueError(f"duration_s must be at least one step ({STEP_S} s), got {self.duration_s}")
        x0, y0, x1, y1 = self.area
        if not (x1 - x0 >= 8 and y1 - y0 >= 6):
            raise ValueError(f"area must be at least 8 m x 6 m, got {self.area}")
        if not self.spawn_rate > 0:
            raise ValueError(f"spawn_rate must be > 0, got {self.spawn_rate}")


@dataclass
class LidarConfig:
    """A static spinning LiDAR at the origin of the STCrowd frame.

    Attributes:
        height: sensor height above the ground (the ground is at z = -height).
        n_beams: vertical beams, evenly from ``min_elevation_deg`` to ``max_elevation_deg``.
        azimuth_step_deg: horizontal resolution.
        max_range: points farther than this (metres, 3D) are not returned.
        range_noise: standard deviation of the range noise (metres).
    """

    height: float = 1.2
    n_beams: int = 16
    min_elevation_deg: float = -15.0
    max_elevation_deg: float = 15.0
    azimuth_step_deg: float = 0.25
    max_range: float = 30.0
    range_noise: float = 0.01


@dataclass
class SimulatedScene:
    """A simulated scene on the 0.4 s grid.

    Attributes:
        config: what made it.
        layout: its obstacles.
        positions: ``[S, P, 2]`` walkers' positions, NaN where not in the scene.
        ped_ids: ``[P]`` walker ids.
        heights: ``[P]`` walker heights (metres).
        seat_ids: ``[Q]`` ids of the sitting people (at ``layout.seats``).
        seat_heights: ``[Q]`` their box heights.
    """

    config: SceneConfig
    layout: Layout
    positions: np.ndarray
    ped_ids: np.ndarray
    heights: np.ndarray
    seat_ids: np.ndarray
    seat_heights: np.ndarray = field(default_factory=lambda: np.zeros(0))


def _regular_polygon(centre: np.ndarray, radius: float, sides: int, angle: float) -> np.ndarray:
    a = angle + np.arange(sides) * 2 * np.pi / sides
    return centre + radius * np.stack([np.cos(a), np.sin(a)], axis=1)


def _rectangle(centre: np.ndarray, length: float, width: float, angle: float) -> np.ndarray:
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * np.array([length, width]) / 2
    c, s = np.cos(angle), np.sin(angle)
    return centre + corners @ np.array([[c, s], [-s, c]])


def _column(rng: np.random.Generator, centre: np.ndarray) -> Obstacle:
    if rng.random() < 0.5:
        return Obstacle(_regular_polygon(centre, rng.uniform(0.25, 0.4), 12, 0.0), 3.0, "column")
    side = rng.uniform(0.5, 0.8)
    return Obstacle(_rectangle(centre, side, side, rng.uniform(0, np.pi / 2)), 3.0, "column")


def make_layout(name: str, rng: np.random.Generator, area: tuple[float, float, float, float], n_sitting: int = 1) -> Layout:
    """Random obstacles of layout family ``name`` inside ``area`` (see the module doc)."""
    import shapely

    x0, y0, x1, y1 = area
    w, h = x1 - x0, y1 - y0
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    obstacles: list[Obstacle] = []
    if name == "columns":
        for gx in (0.25, 0.5, 0.75):
            for gy in (0.3, 0.7):
                centre = np.array([x0 + gx * w, y0 + gy * h]) + rng.uniform(-0.8, 0.8, 2)
                obstacles.append(_column(rng, centre))
    elif name == "doorway":
        wall_x = x0 + rng.uniform(0.5, 0.65) * w
        door_y = cy + rng.uniform(-0.25, 0.25) * h
        door_w = rng.uniform(1.6, 2.4)
        t = 0.3
        obstacles.append(
            Obstacle(
                np.array([[wall_x, y0 - 1], [wall_x + t, y0 - 1], [wall_x + t, door_y - door_w / 2], [wall_x, door_y - door_w / 2]]),
                2.5,
                "wall",
            )
        )
        obstacles.append(
            Obstacle(
                np.array([[wall_x, door_y + door_w / 2], [wall_x + t, door_y + door_w / 2], [wall_x + t, y1 + 1], [wall_x, y1 + 1]]),
                2.5,
                "wall",
            )
        )
        side = 1 if door_y < cy else -1
        obstacles.append(_column(rng, np.array([x0 + rng.uniform(0.25, 0.35) * w, cy + side * rng.uniform(0.1, 0.25) * h])))
    elif name == "kiosk":
        centre = np.array([cx + rng.uniform(-0.1, 0.1) * w, cy + rng.uniform(-0.1, 0.1) * h])
        obstacles.append(Obstacle(_rectangle(centre, rng.uniform(2.5, 4.0), rng.uniform(1.5, 2.5), rng.uniform(-0.5, 0.5)), 2.4, "kiosk"))
        for gx in (0.2, 0.8):
            obstacles.append(_column(rng, np.array([x0 + gx * w, cy + rng.uniform(-0.3, 0.3) * h])))
    else:
        raise ValueError(f"unknown layout {name!r}; expected one of {LAYOUTS}")

    blocked = shapely.union_all([shapely.Polygon(o.polygon) for o in obstacles])
    seats = []
    inner = shapely.box(x0 + 2, y0 + 1.5, x1 - 2, y1 - 1.5)
    for _ in range(200):
        if len(seats) >= n_sitting:
            break
        p = np.array([rng.uniform(x0 + 2, x1 - 2), rng.uniform(y0 + 1.5, y1 - 1.5)])
        pt = shapely.Point(p)
        if inner.contains(pt) and blocked.distance(pt) > 0.9 and all(np.hypot(*(p - q)) > 1.5 for q in seats):
            seats.append(p)
    return Layout(name, area, obstacles, np.array(seats, dtype=np.float64).reshape(-1, 2))


def walkable_area(layout: Layout, seat_radius: float = 0.35) -> Any:
    """The area minus the obstacles and the sitting people (a shapely geometry)."""
    import shapely

    area = shapely.box(*layout.area)
    blocked = [shapely.Polygon(o.polygon) for o in layout.obstacles] + [shapely.Point(*s).buffer(seat_radius) for s in layout.seats]
    walk = area.difference(shapely.union_all(blocked)) if blocked else area
    if walk.geom_type == "MultiPolygon":  # keep the connected part people walk in
        walk = max(walk.geoms, key=lambda g: g.area)
    return walk


_EDGES = ("left", "right", "bottom", "top")


def _edge_point(edge: str, area: tuple[float, float, float, float], u: float, inset: float) -> tuple[float, float]:
    x0, y0, x1, y1 = area
    along_y = y0 + 1.0 + u * (y1 - y0 - 2.0)
    along_x = x0 + 1.0 + u * (x1 - x0 - 2.0)
    return {
        "left": (x0 + inset, along_y),
        "right": (x1 - inset, along_y),
        "bottom": (along_x, y0 + inset),
        "top": (along_x, y1 - inset),
    }[edge]


def _exit_strip(edge: str, area: tuple[float, float, float, float], depth: float = 0.4) -> list[tuple[float, float]]:
    x0, y0, x1, y1 = area
    boxes = {
        "left": (x0, y0 + 0.5, x0 + depth, y1 - 0.5),
        "right": (x1 - depth, y0 + 0.5, x1, y1 - 0.5),
        "bottom": (x0 + 0.5, y0, x1 - 0.5, y0 + depth),
        "top": (x0 + 0.5, y1 - depth, x1 - 0.5, y1),
    }
    a, b, c, d = boxes[edge]
    return [(a, b), (c, b), (c, d), (a, d)]


def simulate_scene(config: SceneConfig) -> SimulatedScene:
    """Run JuPedSim for one scene (deterministic from ``config.seed``)."""
    import jupedsim as jps
    import shapely

    rng = np.random.default_rng(config.seed)
    layout = make_layout(config.layout, rng, config.area, config.n_sitting)
    walk = walkable_area(layout)
    spawn_ok = walk.buffer(-(config.body_radius + 0.1))
    wp_ok = walk.buffer(-1.0)
    sim = jps.Simulation(model=jps.CollisionFreeSpeedModel(), geometry=walk, dt=config.dt)
    exits = {e: sim.add_exit_stage(_exit_strip(e, config.area)) for e in _EDGES}
    x0, y0, x1, y1 = config.area
    lengths = np.array([y1 - y0, y1 - y0, x1 - x0, x1 - x0])

    per_step = int(round(STEP_S / config.dt))
    warm_steps = int(round(config.warmup_s / STEP_S))
    n_steps = int(round(config.duration_s / STEP_S))
    next_spawn = rng.exponential(1.0 / config.spawn_rate)
    our_id: dict[int, int] = {}  # JuPedSim agent id -> pedestrian id
    heights: dict[int, float] = {}
    records: list[tuple[int, int, float, float]] = []
    next_id = 1
    for k in range(warm_steps + n_steps):
        t = k * STEP_S
        while next_spawn <= t:
            next_spawn += rng.exponential(1.0 / config.spawn_rate)
            src = int(rng.choice(4, p=lengths / lengths.sum()))
            others = [e for e in range(4) if e != src]
            dst = int(rng.choice(others, p=lengths[others] / lengths[others].sum()))
            speed = float(np.clip(rng.normal(config.speed_mean, config.speed_std), 0.6, 1.8))
            height = float(rng.uniform(1.55, 1.9))
            use_wp = rng.random() < config.waypoint_share
            wp = (float(rng.uniform(x0 + 1.5, x1 - 1.5)), float(rng.uniform(y0 + 1.5, y1 - 1.5)))
            candidates = [_edge_point(_EDGES[src], config.area, float(u), 0.6) for u in rng.random(6)]
            current = np.array([a.position for a in sim.agents()], dtype=np.float64).reshape(-1, 2)
            start = next(
                (
                    p
                    for p in candidates
                    if spawn_ok.contains(shapely.Point(p)) and (len(current) == 0 or np.hypot(*(current - p).T).min() > 0.7)
                ),
                None,
            )
            if start is None:
                continue
            stage = exits[_EDGES[dst]]
            if use_wp and wp_ok.contains(shapely.Point(wp)):
                wp_stage = sim.add_waypoint_stage(wp, 0.8)
                journey = jps.JourneyDescription([wp_stage, stage])
                journey.set_transition_for_stage(wp_stage, jps.Transition.create_fixed_transition(stage))
                first = wp_stage
            else:
                journey = jps.JourneyDescription([stage])
                first = stage
            jid = sim.add_journey(journey)
            params = jps.CollisionFreeSpeedModelAgentParameters(
                position=start, journey_id=jid, stage_id=first, desired_speed=speed, radius=config.body_radius
            )
            try:
                agent = sim.add_agent(params)
            except RuntimeError:  # JuPedSim refuses a start too close to a wall or another body: skip this arrival
                continue
            our_id[agent] = next_id
            heights[next_id] = height
            next_id += 1
        if k >= warm_steps:
            for a in sim.agents():
                x, y = a.position
                records.append((k - warm_steps, our_id[a.id], x, y))
        sim.iterate(per_step)

    if records:
        arr = np.array(records, dtype=np.float64)
        ped_ids, col = np.unique(arr[:, 1].astype(np.int64), return_inverse=True)
        positions = np.full((n_steps, len(ped_ids), 2), np.nan)
        positions[arr[:, 0].astype(np.int64), col] = np.round(arr[:, 2:4], 3)
    else:
        ped_ids = np.zeros(0, dtype=np.int64)
        positions = np.full((n_steps, 0, 2), np.nan)
    seat_ids = np.arange(len(layout.seats), dtype=np.int64) + next_id
    seat_heights = rng.uniform(1.0, 1.15, len(layout.seats))
    return SimulatedScene(config, layout, positions, ped_ids, np.array([heights[i] for i in ped_ids]), seat_ids, seat_heights)


def _static_segments(layout: Layout) -> tuple[np.ndarray, np.ndarray]:
    """``([K, 4] segments x0 y0 x1 y1, [K] heights)`` of the obstacles' outlines."""
    segs, heights = [], []
    for o in layout.obstacles:
        p = np.asarray(o.polygon)
        segs.append(np.concatenate([p, np.roll(p, -1, axis=0)], axis=1))
        heights.append(np.full(len(p), o.height))
    if not segs:
        return np.zeros((0, 4)), np.zeros(0)
    return np.concatenate(segs), np.concatenate(heights)


def _ray_segments(dirs: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """``[A, K]`` distance along unit rays ``dirs`` ``[A, 2]`` from the origin to segments ``[K, 4]`` (inf = miss)."""
    p = segs[:, :2]
    e = segs[:, 2:] - p
    denom = dirs[:, None, 0] * e[None, :, 1] - dirs[:, None, 1] * e[None, :, 0]  # cross(d, e)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (p[None, :, 0] * e[None, :, 1] - p[None, :, 1] * e[None, :, 0]) / denom  # cross(p, e) / cross(d, e)
        s = (p[None, :, 0] * dirs[:, None, 1] - p[None, :, 1] * dirs[:, None, 0]) / denom  # cross(p, d) / cross(d, e)
    ok = (np.abs(denom) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1)
    return np.where(ok, t, np.inf)


def _ray_circles(dirs: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    """``[A, C]`` distance along unit rays from the origin to circles (centres ``[C, 2]``), inf = miss."""
    along = dirs @ centres.T  # [A, C]
    perp2 = (centres**2).sum(axis=1)[None, :] - along**2
    half = np.sqrt(np.maximum(radius**2 - perp2, 0.0))
    t = along - half
    return np.where((perp2 <= radius**2) & (t > 0), t, np.inf)


class LidarModel:
    """Ray-casts LiDAR frames of one layout (static segments precomputed)."""

    #: Intensity per surface kind: ground, obstacle, person.
    INTENSITY = (0.05, 0.6, 0.3)

    def __init__(self, layout: Layout, config: LidarConfig, person_radius: float = 0.22) -> None:
        self.config = config
        self.person_radius = person_radius
        az = np.radians(np.arange(0.0, 360.0, config.azimuth_step_deg))
        self.dirs = np.stack([np.cos(az), np.sin(az)], axis=1)  # [A, 2]
        self.tan_el = np.tan(np.radians(np.linspace(config.min_elevation_deg, config.max_elevation_deg, config.n_beams)))  # [B]
        segs, self.seg_heights = _static_segments(layout)
        self.seg_dist = _ray_segments(self.dirs, segs)  # [A, K]
        with np.errstate(divide="ignore"):
            ground = np.where(self.tan_el < 0, config.height / -self.tan_el, np.inf)
        self.ground_dist = ground  # [B]

    def frame(self, people: np.ndarray, people_heights: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """One frame: ``([M, 4] float32 points, [C] points hitting each person)``; ``people`` ``[C, 2]``."""
        cfg = self.config
        dist = np.concatenate([self.seg_dist, _ray_circles(self.dirs, people, self.person_radius)], axis=1)  # [A, K + C]
        tops = np.concatenate([self.seg_heights, people_heights])  # [K + C]
        z = cfg.height + dist[:, None, :] * self.tan_el[None, :, None]  # [A, B, K + C] height above ground at the hit
        hit = np.where((z >= 0) & (z <= tops[None, None, :]), dist[:, None, :], np.inf)
        first = hit.argmin(axis=2)  # [A, B]
        d_obj = np.take_along_axis(hit, first[..., None], axis=2)[..., 0]
        d = np.minimum(d_obj, self.ground_dist[None, :])
        kind = np.where(d_obj <= self.ground_dist[None, :], np.where(first < len(self.seg_heights), 1, 2), 0)
        cos_el = 1.0 / np.sqrt(1.0 + self.tan_el**2)
        rng3 = d / cos_el[None, :]
        ok = np.isfinite(d) & (rng3 <= cfg.max_range)
        noise = rng.normal(0.0, cfg.range_noise, d.shape) if cfg.range_noise > 0 else np.zeros(d.shape)
        rng3 = rng3 + noise
        a_idx, b_idx = np.nonzero(ok)
        r = rng3[a_idx, b_idx]
        horiz = r * cos_el[b_idx]
        pts = np.stack(
            [
                horiz * self.dirs[a_idx, 0],
                horiz * self.dirs[a_idx, 1],
                horiz * self.tan_el[b_idx],
                np.take(self.INTENSITY, kind[a_idx, b_idx]),
            ],
            axis=1,
        ).astype(np.float32)
        person = first[a_idx, b_idx] - len(self.seg_heights)
        person = person[(kind[a_idx, b_idx] == 2)]
        counts = np.bincount(person, minlength=len(people))
        return pts, counts


def _occlusion_level(points: int) -> int:
    """STCrowd-like occlusion level from the LiDAR points on a person: 0 clear .. 3 not seen."""
    return 0 if points >= 20 else 1 if points >= 5 else 2 if points >= 1 else 3


def _headings(positions: np.ndarray) -> np.ndarray:
    """``[S, P]`` yaw from the displacement to the next step (the previous one at a track's end), 0 if unknown."""
    fwd = np.full_like(positions, np.nan)
    fwd[:-1] = positions[1:] - positions[:-1]
    back = np.full_like(positions, np.nan)
    back[1:] = positions[1:] - positions[:-1]
    disp = np.where(np.isfinite(fwd), fwd, back)
    yaw = np.arctan2(disp[..., 1], disp[..., 0])
    return np.where(np.isfinite(yaw), yaw, 0.0)


def _r3(v: float) -> float:
    return round(float(v), 3)


def write_stcrowd(
    scene: SimulatedScene, root: Path | str, sequence: int = 1, lidar: LidarConfig | None = None, split: str = "train"
) -> Path:
    """Write one scene as STCrowd sequence ``sequence`` under ``root``; returns the ``anno`` file.

    ``split.json`` is created or extended (``split`` part). Deterministic bytes
    for a given scene (the LiDAR noise is seeded from the scene's seed).
    """
    lidar = lidar or LidarConfig()
    root = Path(root)
    pcd = root / "pcd" / str(sequence)
    pcd.mkdir(parents=True, exist_ok=True)
    (root / "anno").mkdir(parents=True, exist_ok=True)
    model = LidarModel(scene.layout, lidar)
    rng = np.random.default_rng([scene.config.seed, sequence])
    yaw = _headings(scene.positions)
    ground = -lidar.height
    frames = []
    n_steps = scene.positions.shape[0]
    for k in range(n_steps):
        present = np.nonzero(np.isfinite(scene.positions[k, :, 0]))[0]
        xy = np.concatenate([scene.positions[k, present], scene.layout.seats])
        tops = np.concatenate([scene.heights[present], scene.seat_heights])
        pts, counts = model.frame(xy, tops, rng)
        name = f"{k:06d}.bin"
        (pcd / name).write_bytes(pts.tobytes())
        items = []
        ids = np.concatenate([scene.ped_ids[present], scene.seat_ids])
        yaws = np.concatenate([yaw[k, present], np.zeros(len(scene.seat_ids))])
        sizes = [(0.5, 0.6)] * len(present) + [(0.7, 0.7)] * len(scene.seat_ids)
        for i in range(len(ids)):
            items.append(
                {
                    "id": int(ids[i]),
                    "position": {"x": _r3(xy[i, 0]), "y": _r3(xy[i, 1]), "z": _r3(ground + tops[i] / 2)},
                    "boundingbox": {"x": sizes[i][0], "y": sizes[i][1], "z": _r3(tops[i])},
                    "rotation": _r3(yaws[i]),
                    "occlusion": _occlusion_level(int(counts[i])),
                }
            )
        frames.append(
            {
                "frame_name": f"STCrowd_sim/pcd/{sequence}/{name}",
                "images": [{"image_name": f"STCrowd_sim/left/{sequence}/{k:06d}.jpg", "items": []}],
                "items": items,
            }
        )
    anno = {"group_id": sequence, "total_number": n_steps, "frames": frames, "simulation": _scene_meta(scene)}
    path = root / "anno" / f"{sequence}.json"
    path.write_text(json.dumps(anno, separators=(",", ":")))
    split_path = root / "split.json"
    parts = json.loads(split_path.read_text()) if split_path.exists() else {"train": [], "val": []}
    parts.setdefault(split, [])
    if sequence not in parts[split]:
        parts[split].append(sequence)
    split_path.write_text(json.dumps(parts))
    return path


def _scene_meta(scene: SimulatedScene) -> dict[str, Any]:
    return {
        "generator": "stgnit_ros.data.simulate (JuPedSim collision-free speed model)",
        "config": asdict(scene.config),
        "obstacles": [{"kind": o.kind, "height": o.height, "polygon": np.round(o.polygon, 3).tolist()} for o in scene.layout.obstacles],
    }


def layout_occupancy(layout: Layout, origin: np.ndarray, shape: tuple[int, int], resolution: float) -> np.ndarray:
    """``[H, W]`` bool: grid cells whose centre lies in an obstacle (the exact map, for comparison)."""
    import shapely

    h, w = shape
    cols, rows = np.meshgrid(np.arange(w), np.arange(h))
    cx = origin[0] + (cols + 0.5) * resolution
    cy = origin[1] + (rows + 0.5) * resolution
    if not layout.obstacles:
        return np.zeros(shape, dtype=bool)
    union = shapely.union_all([shapely.Polygon(o.polygon) for o in layout.obstacles])
    return shapely.contains_xy(union, cx, cy)
