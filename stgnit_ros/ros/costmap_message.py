"""The ``predicted_costmap`` output (``nav_msgs/OccupancyGrid``): the graded predicted cost of one tick."""

from __future__ import annotations

import array
import copy
from typing import Any

import numpy as np
from nav_msgs.msg import OccupancyGrid
from std_msgs.msg import Header

from stgnit_ros.core.cost_grid import CostGrid, tick_cost_grid
from stgnit_ros.core.service import ServiceConfig, TickResult
from stgnit_ros.ros.messages import grid_message, ns_to_stamp


def predicted_cost_message(result: TickResult, config: ServiceConfig | None = None) -> OccupancyGrid:
    """``nav_msgs/OccupancyGrid`` ``predicted_costmap``: the graded predicted cost of one tick (``core/cost_grid.py``),
    in ``result.frame_id`` (global_frame) at the prediction stamp; 0 = free, up to ``cost_grid_max_value``."""
    grid = tick_cost_grid(result, config if config is not None else ServiceConfig())
    return cost_grid_message(grid, result.stamp_ns, result.frame_id)


def cost_grid_message(grid: CostGrid, stamp_ns: int, frame_id: str) -> OccupancyGrid:
    """:class:`~stgnit_ros.core.cost_grid.CostGrid` -> ``nav_msgs/OccupancyGrid`` (row-major from the origin cell)."""
    return grid_message(grid.values, grid.resolution, grid.origin, frame_id, stamp_ns)


def empty_cost_message(stamp_ns: int, frame_id: str, like: Any = None) -> OccupancyGrid:
    """A free ``predicted_costmap`` (published when the node stops predicting): the geometry of ``like`` (the last grid
    published) if given, else one cell at the origin."""
    if like is None:
        return cost_grid_message(CostGrid(np.zeros((1, 1), dtype=np.int8), np.zeros(2), 0.1), stamp_ns, frame_id)
    msg = copy.deepcopy(like)
    msg.header = Header(frame_id=frame_id, stamp=ns_to_stamp(stamp_ns))
    msg.data = array.array("b", bytes(len(like.data)))
    return msg
