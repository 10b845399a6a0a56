"""Simulated scenes as a dataset: :class:`Recording` objects with grids for train / val / test.

Each scene goes the whole STCrowd path the bundled bags take: JuPedSim crowd
(:mod:`stgnit_ros.data.sim_crowd`) -> STCrowd-format annotation + LiDAR frames
(:mod:`stgnit_ros.data.sim_export`, in a temporary folder) ->
:func:`stgnit_ros.data.stcrowd_grid.load_sequence` (trajectories, LiDAR
occupancy grid) -> the egocentric sensor model
(:mod:`stgnit_ros.data.occlusion`, sensor at the LiDAR).

In the returned :class:`Recording`:

- ``positions`` are the annotations (every pedestrian at every step, the
  ground truth), so condition ``p`` is the top-down view;
- ``removed`` marks what the sensor does not see, so condition ``p-c`` gives
  histories as the sensor sees them with complete ground-truth futures (what
  replaying a bundled bag scores);
- ``grid`` is the LiDAR-built occupancy grid (only the obstacle faces the
  sensor sees, as on real data).

Splits use disjoint seeds (:data:`SEED_BASE`) and so different layouts: each
scene draws its own obstacle sizes and positions from its seed, and the
layout families cycle through :data:`LAYOUTS` within each split.
"""

from __future__ import annotations

import hashlib
import json
import tempfile
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.data.eth_ucy import Recording
from stgnit_ros.data.line_of_sight import Sensor
from stgnit_ros.data.occlusion import OcclusionConfig, OcclusionResult, occlude
from stgnit_ros.data.sim_crowd import SceneConfig
from stgnit_ros.data.sim_layout import LAYOUTS
from stgnit_ros.data.sim_lidar import LidarConfig
from stgnit_ros.data.stcrowd import StcrowdSequence
from stgnit_ros.data.stcrowd_grid import GridConfig, load_sequence

#: First seed of each split; scene i of a split has seed ``SEED_BASE[part] + i``.
SEED_BASE = {"train": 10_000, "val": 20_000, "test": 30_000}
PARTS = tuple(SEED_BASE)


def lidar_sensor_occlusion(range_m: float = 20.0, fov_deg: float = 360.0, drop_share: float = 0.0, seed: int = 0) -> OcclusionConfig:
    """The default egocentric occlusion of simulated scenes: the sensor at the LiDAR (origin, facing +x)."""
    return OcclusionConfig(sensor=Sensor(0.0, 0.0, 0.0, range_m, fov_deg), drop_share=drop_share, seed=seed)


@dataclass
class SimulatedConfig:
    """The simulated dataset.

    Attributes:
        n_train, n_val, n_test: scenes per split.
        duration_s: recorded time per scene (seconds).
        scene: template for every scene (its ``seed`` and ``layout`` are set per scene).
        lidar: the simulated LiDAR.
        grid: how the occupancy grid is built from the LiDAR frames.
        occlusion: the sensor model that fills ``Recording.removed``.
    """

    n_train: int = 24
    n_val: int = 6
    n_test: int = 6
    duration_s: float = 120.0
    scene: SceneConfig = field(default_factory=SceneConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    grid: GridConfig = field(default_factory=GridConfig)
    occlusion: OcclusionConfig = field(default_factory=lidar_sensor_occlusion)

    def count(self, part: str) -> int:
        if part not in SEED_BASE:
            raise ValueError(f"unknown part {part!r}; expected one of {PARTS}")
        return {"train": self.n_train, "val": self.n_val, "test": self.n_test}[part]


def scene_configs(part: str, config: SimulatedConfig | None = None) -> list[SceneConfig]:
    """The scene settings of a split: seeds ``SEED_BASE[part] + i``, layouts cycling through :data:`LAYOUTS`."""
    config = config or SimulatedConfig()
    return [
        replace(config.scene, seed=SEED_BASE[part] + i, layout=LAYOUTS[i % len(LAYOUTS)], duration_s=config.duration_s)
        for i in range(config.count(part))
    ]


def scene_name(scene: SceneConfig) -> str:
    return f"sim_{scene.layout}_{scene.seed}"


@dataclass
class ConvertedScene:
    """A simulated scene after the STCrowd round trip and the sensor model."""

    sequence: StcrowdSequence
    grid: OccupancyMap
    occlusion: OcclusionResult
    grid_report: dict


def simulate_and_read(
    scene: SceneConfig,
    lidar: LidarConfig | None = None,
    grid: GridConfig | None = None,
    occlusion: OcclusionConfig | None = None,
    workdir: Path | str | None = None,
    sequence: int = 1,
    frame_id: str = "",
) -> ConvertedScene:
    """Simulate one scene, write it in STCrowd format, read it back and apply the sensor model.

    ``workdir``: where the STCrowd files go (kept); None = a temporary folder (removed).
    """
    from stgnit_ros.data.sim_crowd import simulate_scene
    from stgnit_ros.data.sim_export import write_stcrowd

    occlusion = occlusion or lidar_sensor_occlusion()
    simulated = simulate_scene(scene)

    def run(root: Path) -> ConvertedScene:
        write_stcrowd(simulated, root, sequence, lidar)
        seq, occ_grid, report = load_sequence(root, sequence, grid, frame_id=frame_id)
        return ConvertedScene(seq, occ_grid, occlude(seq.positions, occlusion, occ_grid), report.as_dict())

    if workdir is not None:
        Path(workdir).mkdir(parents=True, exist_ok=True)
        return run(Path(workdir))
    with tempfile.TemporaryDirectory(prefix="stgnit_sim_") as tmp:
        return run(Path(tmp))


def _cache_key(scene: SceneConfig, config: SimulatedConfig) -> str:
    spec = {
        "scene": asdict(scene),
        "lidar": asdict(config.lidar),
        "grid": asdict(config.grid),
        "occlusion": config.occlusion.to_dict(),
        "v": 1,
    }
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:16]


def simulated_recording(scene: SceneConfig, config: SimulatedConfig | None = None, cache_dir: Path | str | None = None) -> Recording:
    """One simulated scene as a :class:`Recording` (see the module doc); cached as ``.npz`` in ``cache_dir`` if given."""
    config = config or SimulatedConfig()
    name = scene_name(scene)
    cache = Path(cache_dir) / f"{name}-{_cache_key(scene, config)}.npz" if cache_dir is not None else None
    if cache is not None and cache.is_file():
        z = np.load(cache)
        grid = OccupancyMap(z["occupied"], float(z["resolution"]), z["origin"])
        return Recording(name, z["positions"], z["ped_ids"], 0, z["removed"], grid)
    conv = simulate_and_read(scene, config.lidar, config.grid, config.occlusion)
    seq = conv.sequence
    rec = Recording(name, seq.positions, seq.ped_ids, 0, conv.occlusion.removed, conv.grid)
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        tmp = cache.with_suffix(".tmp.npz")
        np.savez_compressed(
            tmp,
            positions=rec.positions,
            ped_ids=rec.ped_ids,
            removed=rec.removed,
            occupied=conv.grid.occupied,
            resolution=np.float64(conv.grid.resolution),
            origin=conv.grid.origin,
        )
        tmp.replace(cache)
    return rec


def load_simulated(part: str, config: SimulatedConfig | None = None, cache_dir: Path | str | None = None) -> list[Recording]:
    """All recordings of a split (``train``, ``val`` or ``test``)."""
    config = config or SimulatedConfig()
    return [simulated_recording(s, config, cache_dir) for s in scene_configs(part, config)]
