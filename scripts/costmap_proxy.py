"""Which costmap input would a planner handle better: the cloud (an obstacle layer) or the graded cost grid?

A stated proxy, on the bundled bags (``bags/sim_*``, replayed through the node's callbacks with the default
parameters): at every tick, for every published track (model or fallback) with ground truth,

- **coverage**: the share of its true future positions (up to ``--horizons`` seconds ahead) that lie in a
  blocked cell: a planner that avoids blocked cells keeps clear of where the person really goes;
- **blocked**: free-space area (m^2, map-occupied cells left out) blocked per person and tick: the room it takes
  from the planner.

Cells are ``cost_grid_resolution_m`` wide and a person has ``cost_grid_radius_m`` of extent in both inputs. The
cloud is what an obstacle layer does with ``predicted_points``: every point is lethal, so a cell is blocked if a
point lies within the radius. The grid is ``predicted_costmap``: a cell is blocked at a threshold (a share of
``cost_grid_max_value``, e.g. 0.5 = the cost of a certain position about 0.8 s ahead). Writes JSON (``--out``)
and prints a table.

    .venv/bin/python scripts/costmap_proxy.py --out docs/results/costmap_proxy.json
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from stgnit_ros.bags.replay import replay
from stgnit_ros.config import STEP_S
from stgnit_ros.core.cost_grid import cost_grid, tick_cost_grid
from stgnit_ros.core.service import ServiceConfig, TickResult
from stgnit_ros.ros.point_cloud import predicted_points

REPO = Path(__file__).resolve().parents[1]

#: The inputs compared: (name, kind, settings). Clouds: the cloud_* settings, read as the latest cloud only (a layer
#: whose marks decay within a period, as STVL's) or by an obstacle layer (marks persist until a ray from the sensor to
#: a later point crosses them, clearing: true); grids: the blocking threshold.
INPUTS = [
    ("cloud, latest only: all modes, 4.8 s (old defaults)", "cloud", {"cloud_modes": "all", "cloud_horizon_s": 4.8}),
    ("cloud, obstacle layer: all modes, 4.8 s (old defaults)", "layer", {"cloud_modes": "all", "cloud_horizon_s": 4.8}),
    ("cloud, latest only: top mode, 1.2 s (defaults)", "cloud", {"cloud_modes": "top1", "cloud_horizon_s": 1.2}),
    ("cloud, obstacle layer: top mode, 1.2 s (defaults)", "layer", {"cloud_modes": "top1", "cloud_horizon_s": 1.2}),
    ("cloud, latest only: top mode, 2.4 s", "cloud", {"cloud_modes": "top1", "cloud_horizon_s": 2.4}),
    ("grid: cost > 0 (graded)", "grid", {"threshold": 1e-9}),
    ("grid: cost >= 0.5 of max", "grid", {"threshold": 0.5}),
    ("grid: cost >= 0.25 of max", "grid", {"threshold": 0.25}),
    ("grid: cost >= 0.1 of max", "grid", {"threshold": 0.1}),
]


class ObstacleLayer:
    """What Nav2's obstacle layer keeps of a cloud source with ``clearing: true``: each cloud first clears the cells on
    the rays from the sensor to its points (not the points' own cells), then marks its points; marks stay until a
    later ray crosses them (``observation_persistence: 0``, no footprint clearing)."""

    def __init__(self, origin: np.ndarray, shape: tuple[int, int], resolution: float, sensor: np.ndarray) -> None:
        self.origin, self.resolution, self.sensor = np.asarray(origin, dtype=np.float64), resolution, sensor
        self.marked = np.zeros(shape, dtype=bool)

    def _cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ij = np.floor((xy - self.origin) / self.resolution).astype(np.int64)
        h, w = self.marked.shape
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        return ij[inside], inside

    def update(self, xy: np.ndarray) -> np.ndarray:
        """Take one cloud ``xy [N, 2]``; returns ``[M, 2]`` centres of the marked cells."""
        if len(xy):
            length = np.hypot(*(xy - self.sensor).T)
            n = int(np.ceil(length.max() / (self.resolution / 4))) + 1
            frac = np.arange(n) / n  # [0, 1): the endpoint itself is not cleared
            ray = self.sensor + frac[None, :, None] * (xy - self.sensor)[:, None, :]  # [N, n, 2]
            end = np.floor((xy - self.origin) / self.resolution).astype(np.int64)
            cells = np.floor((ray - self.origin) / self.resolution).astype(np.int64)
            not_end = (cells != end[:, None, :]).any(axis=2)
            ij, _ = self._cells(cells[not_end].reshape(-1, 2))
            self.marked[ij[:, 1], ij[:, 0]] = False
            ij, _ = self._cells(xy)
            self.marked[ij[:, 1], ij[:, 0]] = True
        iy, ix = np.nonzero(self.marked)
        return self.origin + (np.stack([ix, iy], axis=1) + 0.5) * self.resolution


def cloud_xy(tick: TickResult, settings: dict, config: ServiceConfig) -> np.ndarray:
    pts = predicted_points(tick, replace(config, **settings))
    return np.stack([pts["x"], pts["y"]], axis=1).astype(np.float64)


def blocked_cells(tick: TickResult, kind: str, settings: dict, config: ServiceConfig,
                  layer: ObstacleLayer | None = None) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """``(blocked [H, W] bool, origin [2], resolution, cost [H, W] in 0 .. 1)`` of one tick's input ``kind``: for
    clouds, every cell within a person's radius of a point (the latest cloud's, or the obstacle layer's marks), cost 1
    (lethal); for the grid, its cost over ``cost_grid_max_value`` and the cells at or above the threshold."""
    if kind in ("cloud", "layer"):
        xy = cloud_xy(tick, settings, config)
        if layer is not None:
            xy = layer.update(xy)
        grid = cost_grid(xy, np.full(len(xy), 100.0), np.full(len(xy), config.cost_grid_radius_m),
                         config.cost_grid_resolution_m, 1e6)
        return grid.values > 0, grid.origin, grid.resolution, (grid.values > 0).astype(np.float64)
    grid = tick_cost_grid(tick, config)
    cost = grid.values / config.cost_grid_max_value
    return cost >= settings["threshold"], grid.origin, grid.resolution, cost


def lookup(mask: np.ndarray, origin: np.ndarray, resolution: float, xy: np.ndarray) -> np.ndarray:
    """``[N]``: ``mask`` at the points ``xy [N, 2]`` (0 / False outside)."""
    ij = np.floor((xy - origin) / resolution).astype(np.int64)
    h, w = mask.shape
    inside = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
    out = np.zeros(len(xy), dtype=mask.dtype)
    out[inside] = mask[ij[inside, 1], ij[inside, 0]]
    return out


def measure(bag: Path, horizons: list[float], config: ServiceConfig, sensor: np.ndarray) -> dict:
    result = replay(bag, config)
    truth = result.ground_truth
    occupied = result.grid
    layers = {name: ObstacleLayer(occupied.origin, occupied.occupied.shape, config.cost_grid_resolution_m, sensor)
              for name, kind, _ in INPUTS if kind == "layer"}
    rows = {name: {"covered": {h: 0 for h in horizons}, "cost": {h: 0.0 for h in horizons}, "blocked_m2": 0.0, "cost_m2": 0.0}
            for name, _, _ in INPUTS}
    n_truth = {h: 0 for h in horizons}
    person_ticks = 0
    for tick in result.ticks:
        keys = tick.keys + list(zip(tick.fallback_namespaces.tolist(), tick.fallback_ids.tolist()))
        if not keys:
            continue
        future = truth.future(keys, tick.stamp_ns)  # [T, N, 2]
        person_ticks += len(keys)
        for name, kind, settings in INPUTS:
            mask, origin, res, cost = blocked_cells(tick, kind, settings, config, layers.get(name))
            iy, ix = np.nonzero(cost > 0)
            centres = origin + (np.stack([ix, iy], axis=1) + 0.5) * res
            # free space only: cells the map holds occupied are blocked anyway
            free = ~lookup(occupied.occupied, occupied.origin, occupied.resolution, centres) if occupied is not None else True
            rows[name]["blocked_m2"] += float((mask[iy, ix] & free).sum()) * res * res
            rows[name]["cost_m2"] += float((cost[iy, ix] * free).sum()) * res * res
            for h in horizons:
                steps = round(h / STEP_S)
                xy = future[:steps].reshape(-1, 2)
                xy = xy[np.isfinite(xy).all(axis=1)]
                rows[name]["covered"][h] += int(lookup(mask, origin, res, xy).sum())
                rows[name]["cost"][h] += float(lookup(cost, origin, res, xy).sum())
        for h in horizons:
            xy = future[: round(h / STEP_S)].reshape(-1, 2)
            n_truth[h] += int(np.isfinite(xy).all(axis=1).sum())
    out = {"bag": bag.name, "ticks": len(result.ticks), "person_ticks": person_ticks, "truth_positions": n_truth, "inputs": {}}
    for name, _, _ in INPUTS:
        r = rows[name]
        out["inputs"][name] = {"coverage": {str(h): r["covered"][h] / max(n_truth[h], 1) for h in horizons},
                               "cost_at_truth": {str(h): r["cost"][h] / max(n_truth[h], 1) for h in horizons},
                               "blocked_m2_per_person": r["blocked_m2"] / max(person_ticks, 1),
                               "cost_m2_per_person": r["cost_m2"] / max(person_ticks, 1)}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--bags", nargs="*", type=Path, default=sorted((REPO / "bags").glob("sim_*")))
    p.add_argument("--horizons", type=float, nargs="*", default=[1.2, 2.4])
    p.add_argument("--sensor", type=float, nargs=2, default=[0.0, 0.0], help="the obstacle layer's sensor_frame origin (the "
                   "bundled bags' simulated lidar stands at 0, 0)")
    p.add_argument("--out", type=Path)
    args = p.parse_args(argv)
    config = ServiceConfig()
    results = [measure(bag, args.horizons, config, np.asarray(args.sensor)) for bag in args.bags]
    hs = [str(h) for h in args.horizons]
    print("| bag | input | " + " | ".join(f"coverage {h} s" for h in hs) + " | blocked free m^2 / person | "
          + " | ".join(f"mean cost at truth {h} s" for h in hs) + " | cost-weighted free m^2 / person |")
    print("|---|---|" + "---|" * (2 * len(hs) + 2))
    for r in results:
        for name, v in r["inputs"].items():
            cov = " | ".join(f"{100 * v['coverage'][h]:.1f} %" for h in hs)
            cost = " | ".join(f"{v['cost_at_truth'][h]:.2f}" for h in hs)
            print(f"| {r['bag']} | {name} | {cov} | {v['blocked_m2_per_person']:.2f} | {cost} | {v['cost_m2_per_person']:.2f} |")
    if args.out:
        settings = {k: getattr(config, k) for k in ("cost_grid_horizon_s", "cost_grid_decay_s", "cost_grid_radius_m",
                                                     "cost_grid_resolution_m", "cost_grid_max_value", "num_modes")}
        args.out.write_text(json.dumps({"config": settings, "results": results}, indent=1) + "\n")
        print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
