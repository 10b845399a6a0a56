"""Simulated scenes: determinism, layouts, JuPedSim output, the LiDAR ray-cast, the STCrowd round trip, the dataset."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("jupedsim", reason="the simulator (requirements-sim.txt) is not installed")
shapely = pytest.importorskip("shapely")

from stgnit_ros.data.eth_ucy import windows  # noqa: E402
from stgnit_ros.data.sim_crowd import SceneConfig, simulate_scene  # noqa: E402
from stgnit_ros.data.sim_dataset import SEED_BASE, SimulatedConfig, load_simulated, scene_configs  # noqa: E402
from stgnit_ros.data.sim_export import write_stcrowd  # noqa: E402
from stgnit_ros.data.sim_layout import LAYOUTS, Layout, Obstacle, make_layout, walkable_area  # noqa: E402
from stgnit_ros.data.sim_lidar import LidarConfig, LidarModel  # noqa: E402
from stgnit_ros.data.stcrowd import read_annotation  # noqa: E402
from stgnit_ros.data.stcrowd_grid import load_sequence  # noqa: E402

SHORT = {"duration_s": 8.0, "warmup_s": 10.0, "spawn_rate": 1.0}


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_same_seed_same_bytes(tmp_path: Path):
    for run in ("a", "b"):
        write_stcrowd(simulate_scene(SceneConfig(seed=11, layout="doorway", **SHORT)), tmp_path / run, 1)
    a, b = _files(tmp_path / "a"), _files(tmp_path / "b")
    assert a.keys() == b.keys() and len(a) == 20 + 2  # 20 frames, the annotation, split.json
    assert a == b
    write_stcrowd(simulate_scene(SceneConfig(seed=12, layout="doorway", **SHORT)), tmp_path / "c", 1)
    assert _files(tmp_path / "c")["anno/1.json"] != a["anno/1.json"]


@pytest.mark.parametrize("name", LAYOUTS)
def test_layouts(name: str):
    area = (2.0, -6.0, 20.0, 6.0)
    layout = make_layout(name, np.random.default_rng(4), area, n_sitting=2)
    assert layout.obstacles and len(layout.seats) == 2
    walk = walkable_area(layout)
    assert walk.geom_type == "Polygon" and walk.area > 0.8 * 18 * 12 * 0.8
    blocked = shapely.union_all([shapely.Polygon(o.polygon) for o in layout.obstacles])
    for seat in layout.seats:
        assert blocked.distance(shapely.Point(seat)) > 0.9
    if name == "doorway":
        walls = [o for o in layout.obstacles if o.kind == "wall"]
        assert len(walls) == 2
        gap = min(p[1] for p in walls[1].polygon) - max(p[1] for p in walls[0].polygon)
        assert 1.6 <= gap <= 2.4
        # the wall splits the area: a straight line through the wall misses the doorway, the doorway connects both sides
        door_y = max(p[1] for p in walls[0].polygon) + gap / 2
        wall_x = walls[0].polygon[:, 0].mean()
        assert walk.contains(shapely.Point(wall_x, door_y))
        assert not walk.contains(shapely.Point(wall_x, door_y + gap / 2 + 0.5))


def test_pedestrians_walk_around_the_obstacles():
    scene = simulate_scene(SceneConfig(seed=5, layout="kiosk", duration_s=30.0))
    pts = scene.positions.reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(axis=1)]
    assert len(pts) > 200 and scene.positions.shape[0] == 75
    blocked = shapely.union_all([shapely.Polygon(o.polygon) for o in scene.layout.obstacles])
    dist = shapely.distance(blocked, shapely.points(pts))
    assert dist.min() > 0.1  # bodies (0.2 m radius) stay outside the obstacles
    x0, y0, x1, y1 = scene.config.area
    assert (pts[:, 0] >= x0).all() and (pts[:, 0] <= x1).all() and (pts[:, 1] >= y0).all() and (pts[:, 1] <= y1).all()
    step = np.linalg.norm(np.diff(scene.positions, axis=0), axis=-1)
    assert np.nanmax(step) < 1.8 * 0.4 + 0.1  # no jumps beyond the top speed


def _box_layout() -> Layout:
    square = np.array([[5.0, -0.5], [6.0, -0.5], [6.0, 0.5], [5.0, 0.5]])
    return Layout("test", (2.0, -6.0, 20.0, 6.0), [Obstacle(square, 3.0, "column")], np.zeros((0, 2)))


def test_lidar_ray_cast_geometry():
    cfg = LidarConfig(range_noise=0.0)
    model = LidarModel(_box_layout(), cfg)
    rng = np.random.default_rng(0)
    pts, _ = model.frame(np.zeros((0, 2)), np.zeros(0), rng)
    assert pts.dtype == np.float32 and pts.shape[1] == 4
    ground = np.abs(pts[:, 2] + cfg.height) < 1e-4
    above = pts[~ground]
    assert len(above) > 0
    # every point above the ground is on the square's front face (x = 5, |y| <= 0.5), the face the sensor sees
    assert np.allclose(above[:, 0], 5.0, atol=1e-4) and (np.abs(above[:, 1]) <= 0.5 + 1e-4).all()
    assert (above[:, 2] <= 3.0 - cfg.height + 1e-4).all()
    # nothing in the square's shadow
    g = pts[ground]
    shadow = (g[:, 0] > 5.0) & (np.abs(g[:, 1]) < 0.5 * g[:, 0] / 6.0)
    assert not shadow.any()
    assert (np.linalg.norm(pts[:, :3], axis=1) <= cfg.max_range + 1e-3).all()
    # a person at (3, 0) is hit (its front at x = 3 - 0.22 on the axis) and hides part of the face
    with_person, counts = model.frame(np.array([[3.0, 0.0]]), np.array([1.7]), rng)
    assert counts[0] > 20
    on_person = np.isclose(with_person[:, 3], LidarModel.INTENSITY[2])
    assert np.isclose(with_person[on_person, 0].min(), 3.0 - 0.22, atol=1e-3)
    face = (~np.isclose(with_person[:, 2], -cfg.height, atol=1e-4)) & np.isclose(with_person[:, 0], 5.0, atol=1e-4)
    assert 0 < face.sum() < len(above)


def test_stcrowd_round_trip(tmp_path: Path):
    scene = simulate_scene(SceneConfig(seed=21, layout="columns", n_sitting=1, **SHORT))
    write_stcrowd(scene, tmp_path, 3)
    seq = read_annotation(tmp_path / "anno" / "3.json")
    assert np.array_equal(seq.ped_ids, scene.ped_ids)  # the sitting person is left out
    assert np.allclose(seq.positions, scene.positions, equal_nan=True)
    assert seq.sitting_ids == scene.seat_ids.tolist()
    seq, grid, report = load_sequence(tmp_path, 3)
    assert report.frames_read == 20 and report.ground_z == pytest.approx(-LidarConfig().height, abs=0.02)
    cells = grid.cell_centres()
    assert len(cells) > 10
    blocked = shapely.union_all([shapely.Polygon(o.polygon) for o in scene.layout.obstacles])
    assert shapely.distance(blocked, shapely.points(cells)).max() < 0.25  # occupied cells are on obstacle faces


def test_simulated_dataset_splits(tmp_path: Path):
    cfg = SimulatedConfig(n_train=2, n_val=1, n_test=1, duration_s=10.0, scene=SceneConfig(warmup_s=10.0, spawn_rate=1.0))
    seeds = {part: [s.seed for s in scene_configs(part, cfg)] for part in SEED_BASE}
    assert seeds == {"train": [10_000, 10_001], "val": [20_000], "test": [30_000]}
    assert [s.layout for s in scene_configs("train", cfg)] == ["columns", "doorway"]
    train = load_simulated("train", cfg, cache_dir=tmp_path)
    assert [r.name for r in train] == ["sim_columns_10000", "sim_doorway_10001"]
    for rec in train:
        obs = np.isfinite(rec.positions[..., 0])
        assert rec.grid is not None and rec.grid.occupied.any()
        assert not (rec.removed & ~obs).any() and rec.removed.any()  # the sensor hides some observations
        assert windows(rec, "p-c", require_scored=False)
    again = load_simulated("train", cfg, cache_dir=tmp_path)  # from the cache
    assert len(list(tmp_path.glob("*.npz"))) == 2
    for a, b in zip(train, again):
        assert np.array_equal(a.positions, b.positions, equal_nan=True) and np.array_equal(a.removed, b.removed)
        assert np.array_equal(a.grid.occupied, b.grid.occupied) and np.allclose(a.grid.origin, b.grid.origin)
    with pytest.raises(ValueError, match="unknown part"):
        load_simulated("dev", cfg)


def test_scene_config_validation():
    with pytest.raises(ValueError, match="unknown layout"):
        SceneConfig(layout="maze")
    with pytest.raises(ValueError, match="spawn_rate"):
        SceneConfig(spawn_rate=0.0)
