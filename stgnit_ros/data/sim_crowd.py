"""Simulated crowds around static obstacles: the JuPedSim run of one scene.

Pedestrians enter at random points of the area's edges (a Poisson stream),
optionally pass a random waypoint, and leave at another edge; JuPedSim
(collision-free speed model) walks them around the obstacles of the scene's
layout (:mod:`stgnit_ros.data.sim_layout`). People sitting still (box height
about 1.1 m) are placed too, as STCrowd has them. Positions are sampled every
0.4 s after a warm-up. Every random choice comes from one ``numpy`` generator
seeded with ``SceneConfig.seed``, so a seed gives the same scene.

JuPedSim is imported only inside :func:`simulate_scene`: it is not a runtime
dependency of the node.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stgnit_ros.config import STEP_S
from stgnit_ros.data.sim_layout import LAYOUTS, Layout, make_layout, walkable_area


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
