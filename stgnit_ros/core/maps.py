"""The service's map: the latest grid, converted once to obstacle points, and whether a tick can use it.

The latest grid wins. Converting it (:meth:`MapStore.prepare`) is the slow half
and changes nothing, so it may run off the timer thread; installing it
(:meth:`MapStore.install`) is quick. An identical grid (shape, resolution,
origin, frame, cells: :func:`map_digest`) is not converted again. A map in a
frame other than ``global_frame`` is used through the frame lookup at each
tick's stamp (``map_frame_not_global`` / ``map_no_transform`` otherwise).
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from stgnit_ros.config import ObstacleConfig
from stgnit_ros.core.frames import RejectFn, transform_to_global
from stgnit_ros.core.health import LogFn
from stgnit_ros.core.obstacles import ObstacleNodes, OccupancyMap
from stgnit_ros.core.service_config import ServiceConfig
from stgnit_ros.core.transforms import FrameLookup


@dataclass
class PreparedMap:
    """A grid converted for the service (:meth:`MapStore.prepare`), ready to install.

    ``nodes`` is None when ``unchanged``: the grid is the one already installed.
    """

    grid: OccupancyMap
    digest: str
    nodes: ObstacleNodes | None
    unchanged: bool = False


def map_digest(grid: OccupancyMap) -> str:
    """A hash of everything that makes a grid: shape, resolution, origin, frame and cells."""
    h = hashlib.blake2b(digest_size=16)
    h.update(repr((grid.occupied.shape, float(grid.resolution), grid.origin.tolist(), grid.frame_id)).encode())
    h.update(np.packbits(grid.occupied).tobytes())
    return h.hexdigest()


class MapStore:
    """The installed grid (``grid``), its obstacle points (``nodes``), and why the last tick could not use it (``problem``)."""

    def __init__(self) -> None:
        self.grid: OccupancyMap | None = None
        self.nodes: ObstacleNodes | None = None
        self.digest: str | None = None
        #: Why the map is not used at the last tick ("" when it is, or there is none).
        self.problem = ""

    def prepare(self, grid: OccupancyMap, obstacles: ObstacleConfig) -> PreparedMap:
        """Convert ``grid`` to obstacle points with ``obstacles`` (changes nothing; any thread)."""
        digest = map_digest(grid)
        if digest == self.digest:
            return PreparedMap(grid, digest, None, unchanged=True)
        return PreparedMap(grid, digest, ObstacleNodes(grid, obstacles))

    def is_current(self, prepared: PreparedMap) -> bool:
        """``prepared`` holds the grid installed now (nothing to install)."""
        return prepared.unchanged or prepared.digest == self.digest or prepared.nodes is None

    def install(self, prepared: PreparedMap, obstacles: ObstacleConfig, log: LogFn) -> None:
        """Make ``prepared`` current, its obstacle nodes under the service's current ``obstacles`` settings."""
        grid = prepared.grid
        prepared.nodes.config = obstacles
        self.grid, self.nodes, self.digest = grid, prepared.nodes, prepared.digest
        log(logging.INFO, f"map {grid.occupied.shape[1]}x{grid.occupied.shape[0]} at {grid.resolution} m in frame "
            f"'{grid.frame_id}': {len(prepared.nodes.points)} obstacle points")

    def configure(self, obstacles: ObstacleConfig) -> None:
        """The service's obstacle settings changed: the installed nodes follow."""
        if self.nodes is not None:
            self.nodes.config = obstacles

    def usable(self, stamp_ns: int, config: ServiceConfig, lookup: FrameLookup | None, reject: RejectFn,
               say_once: Callable[[str, int, str], None]) -> ObstacleNodes | None:
        """The obstacle nodes a tick at ``stamp_ns`` uses, in ``global_frame``; None (first pass only) when obstacles are
        off, no map came yet, or the map's frame has no transform (counted, and ``problem`` says why)."""
        self.problem = ""
        if not config.use_obstacles:
            return None
        if self.nodes is None or self.grid is None:
            say_once("no_map", logging.INFO, "no map received yet: predicting with the first pass only (no obstacle nodes)")
            return None
        frame, target = self.grid.frame_id, config.global_frame
        if frame == target or not frame:
            self.nodes.transform = None
            return self.nodes
        tf, reason = transform_to_global(lookup, target, frame, stamp_ns)
        if tf is None:
            how = "no tf2 in this process" if reason == "frame_not_global" else "no transform at the tick's stamp"
            self.problem = f"map in '{frame}', global_frame is '{target}' ({how}; not used)"
            reject(f"map_{reason}", 1, self.problem, stamp_ns)
            return None
        self.nodes.transform = tf
        return self.nodes

    def state(self, config: ServiceConfig) -> str:
        """The map line of ``/diagnostics``."""
        if not config.use_obstacles:
            return "disabled"
        if self.grid is None:
            return "none yet (first pass only)"
        shape = self.grid.occupied.shape
        return self.problem or f"{shape[1]}x{shape[0]} in '{self.grid.frame_id}'" + (
            f" (used in '{config.global_frame}')" if self.grid.frame_id != config.global_frame else "")
