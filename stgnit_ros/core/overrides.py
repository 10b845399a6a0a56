"""The node's settings over the checkpoint's: which node parameters set which fields of the model's config, and
where the two differ.

A checkpoint stores the settings its model was trained with (``StgnitConfig``). Nine of them are node
parameters as well (:data:`NODE_OVER_CHECKPOINT`, each under the same name where the model's config allows): the
node's value is used (to trade accuracy for speed, or to run without the map) and every difference from the
checkpoint is reported (:func:`differences`): the service logs them at start and names the checkpoint's value
when a reconfigure sets one. The checkpoint's other settings (sizes, cell size, the ordering's
``ad`` / ``fd``) are the model's alone; ``occupied_threshold`` and ``num_modes`` (published modes, at most the
model's) are the node's alone.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from stgnit_ros.config import StgnitConfig
from stgnit_ros.core.service_config import ServiceConfig

#: Node parameter -> ``(section, field)`` of the checkpoint's :class:`StgnitConfig` that it sets.
NODE_OVER_CHECKPOINT: dict[str, tuple[str, str]] = {
    "use_obstacles": ("obstacles", "enabled"),
    "obstacle_distance": ("obstacles", "obstacle_distance"),
    "max_obstacle_nodes": ("obstacles", "max_obstacle_nodes"),
    "use_clustering": ("ordering", "enabled"),
    "stop_at_obstacles": ("obstacles", "stop_at_obstacles"),
    "smooth_history": ("model", "smooth_history"),
    "edge_radius": ("model", "edge_radius"),
    "obstacle_edge_radius": ("model", "obstacle_edge_radius"),
    "edge_radius_min_tracks": ("model", "edge_radius_min_pedestrians"),
}


def node_settings(config: ServiceConfig) -> dict[str, Any]:
    """``{node parameter: value as the model's field takes it}`` for :data:`NODE_OVER_CHECKPOINT` (edge radii 0 = None)."""
    limits = config.graph_limits()
    return {
        "use_obstacles": config.use_obstacles,
        "obstacle_distance": config.obstacle_distance,
        "max_obstacle_nodes": config.max_obstacle_nodes,
        "use_clustering": config.use_clustering,
        "stop_at_obstacles": config.stop_at_obstacles,
        "smooth_history": config.smooth_history,
        "edge_radius": limits["edge_radius"],
        "obstacle_edge_radius": limits["obstacle_edge_radius"],
        "edge_radius_min_tracks": limits["edge_radius_min_pedestrians"],
    }


def effective_config(config: ServiceConfig, trained: StgnitConfig) -> StgnitConfig:
    """The checkpoint's settings ``trained`` with the node's values of :data:`NODE_OVER_CHECKPOINT` in place."""
    sections: dict[str, dict[str, Any]] = {"model": {}, "ordering": {}, "obstacles": {}}
    for name, value in node_settings(config).items():
        section, key = NODE_OVER_CHECKPOINT[name]
        sections[section][key] = value
    return replace(trained, model=replace(trained.model, **sections["model"]),
                   ordering=replace(trained.ordering, **sections["ordering"]),
                   obstacles=replace(trained.obstacles, **sections["obstacles"]))


def checkpoint_value(trained: StgnitConfig, name: str) -> Any:
    """The checkpoint's value of node parameter ``name`` (one of :data:`NODE_OVER_CHECKPOINT`)."""
    section, key = NODE_OVER_CHECKPOINT[name]
    return getattr(getattr(trained, section), key)


def differences(config: ServiceConfig, trained: StgnitConfig) -> dict[str, tuple[Any, Any]]:
    """``{node parameter: (node value, checkpoint value)}`` where the node's setting differs from the checkpoint's."""
    return {name: (value, checkpoint_value(trained, name)) for name, value in node_settings(config).items()
            if value != checkpoint_value(trained, name)}


def describe(diffs: dict[str, tuple[Any, Any]]) -> str:
    """One line naming each difference: ``edge_radius 4.0 (checkpoint model.edge_radius None)``."""
    return ", ".join(f"{name} {node!r} (checkpoint {'.'.join(NODE_OVER_CHECKPOINT[name])} {ckpt!r})"
                     for name, (node, ckpt) in diffs.items())
