"""The geometry of a simulated scene: a walkable rectangle, its static obstacles and where people sit.

A scene is a rectangular walkable area in front of a static LiDAR at the
origin (the STCrowd rig's frame: x forward, z up), with one of three obstacle
layouts (:data:`LAYOUTS`):

- ``columns``: six round or square columns on a jittered grid;
- ``doorway``: a wall across the area with one doorway, and a column;
- ``kiosk``: a rotated rectangular kiosk and two columns.

Obstacles are polygons extruded from the ground. shapely is imported only
inside the functions that need it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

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
