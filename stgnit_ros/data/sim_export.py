"""A simulated scene written out as an STCrowd-format sequence.

:func:`write_stcrowd` writes ``anno/N.json`` (every pedestrian at every step:
the ground truth, with the scene's settings and obstacles under
``simulation``) and one LiDAR-like ``pcd/N/<k>.bin`` per step, ray-cast by
:class:`~stgnit_ros.data.sim_lidar.LidarModel`. The bytes are deterministic for
a given scene (the LiDAR noise is seeded from the scene's seed).
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from stgnit_ros.data.sim_crowd import SimulatedScene
from stgnit_ros.data.sim_lidar import LidarConfig, LidarModel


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
        "generator": "stgnit_ros.data.sim_crowd (JuPedSim collision-free speed model)",
        "config": asdict(scene.config),
        "obstacles": [{"kind": o.kind, "height": o.height, "polygon": np.round(o.polygon, 3).tolist()} for o in scene.layout.obstacles],
    }
