"""STCrowd reader on a hand-made fixture: gaps, a sitting person, an empty frame, a missing .bin, bad JSON."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from stgnit_ros.data.stcrowd import StcrowdFormatError, read_annotation, read_split
from stgnit_ros.data.stcrowd_grid import GridConfig, build_grid, load_sequence, points_in_boxes, read_points, resolve_frame

GROUND = -1.5  # LiDAR 1.5 m above the ground
#: Sequence 1, frame -> {id: (x, y, box height)}: id 1 walks with gaps at frames 2 and 4,
#: id 2 sits (1.0 m box), id 3 appears at frame 3; frame 4 is empty; frame 2's .bin is missing.
SEQ1 = {
    0: {1: (1.0, -1.0, 1.7), 2: (2.0, 2.0, 1.0)},
    1: {1: (1.4, -1.0, 1.7), 2: (2.0, 2.0, 1.0)},
    2: {2: (2.0, 2.0, 1.0)},
    3: {1: (2.2, -1.0, 1.7), 2: (2.0, 2.0, 1.0), 3: (0.5, 1.0, 1.8)},
    4: {},
    5: {1: (3.0, -1.0, 1.7), 2: (2.0, 2.0, 1.0), 3: (0.9, 1.0, 1.8)},
}
SEQ1_MISSING_BIN = 2
#: Sequence 2: frame names in the 4-part style (``<dataset>/pcd/2/<name>``), one walker.
SEQ2 = {k: {7: (1.0 + 0.5 * k, 0.5, 1.75)} for k in range(4)}
#: The static wall in every frame's points: cells with centres x = 4.05, y = -0.95 .. 0.95.
WALL_X = 4.05
WALL_Y = np.round(np.arange(-0.95, 1.0, 0.1), 2)


def _item(tid: int, x: float, y: float, h: float) -> dict:
    return {
        "id": tid,
        "position": {"x": x, "y": y, "z": GROUND + h / 2},
        "boundingbox": {"x": 0.6, "y": 0.6, "z": h},
        "rotation": 0.0,
        "occlusion": 0,
    }


def _frame_points(frame: dict[int, tuple[float, float, float]], k: int) -> np.ndarray:
    gx, gy = np.meshgrid(np.arange(-3.0, 6.0, 0.25), np.arange(-3.0, 3.0, 0.25))
    ground = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, GROUND)], axis=1)  # dense ground level
    wz = np.arange(GROUND + 0.3, GROUND + 1.9, 0.2)
    wy, wzz = np.meshgrid(WALL_Y, wz)
    wall = np.stack([np.full(wy.size, WALL_X), wy.ravel(), wzz.ravel()], axis=1)
    people = [
        np.array([[x + dx, y + dy, GROUND + z] for dx in (-0.1, 0.1) for dy in (-0.1, 0.1) for z in (0.5, 0.9)])
        for x, y, _ in frame.values()
    ]
    extra = [np.array([[-2.05, 2.05, GROUND + 1.0]])] if k == 0 else []  # something passing by once: not static
    overhead = np.array([[0.05, -2.05, GROUND + 3.0]])  # above the height band in every frame
    pts = np.concatenate([ground, wall, overhead, *people, *extra])
    return np.concatenate([pts, np.full((len(pts), 1), 0.5)], axis=1).astype(np.float32)


def make_stcrowd_fixture(root: Path) -> Path:
    """Write the two-sequence fixture under ``root`` and return it."""
    for seq, frames, style in ((1, SEQ1, 3), (2, SEQ2, 4)):
        (root / "pcd" / str(seq)).mkdir(parents=True, exist_ok=True)
        out_frames = []
        for k, items in frames.items():
            name = f"{k:06d}.bin"
            frame_name = f"/data/STCrowd_official/pcd/{seq}/{name}" if style == 4 else f"pcd/{seq}/{name}"
            out_frames.append(
                {
                    "frame_name": frame_name,
                    "images": [{"image_name": f"left/{seq}/{k:06d}.jpg", "items": []}],
                    "items": [_item(tid, *v) for tid, v in items.items()],
                }
            )
            if not (seq == 1 and k == SEQ1_MISSING_BIN):
                (root / "pcd" / str(seq) / name).write_bytes(_frame_points(items, k).tobytes())
        (root / "anno").mkdir(exist_ok=True)
        (root / "anno" / f"{seq}.json").write_text(json.dumps({"group_id": seq, "total_number": len(frames), "frames": out_frames}))
    (root / "split.json").write_text(json.dumps({"train": [1], "val": [2]}))
    return root


@pytest.fixture
def stcrowd_root(tmp_path: Path) -> Path:
    return make_stcrowd_fixture(tmp_path / "stcrowd")


def test_trajectories_gaps_sitting_and_empty_frames(stcrowd_root: Path):
    seq = read_annotation(stcrowd_root / "anno" / "1.json")
    assert seq.sequence == 1 and len(seq.frame_names) == 6
    assert seq.ped_ids.tolist() == [1, 3]  # id 2 sits: left out
    assert seq.sitting_ids == [2] and seq.sitting_items == 5
    assert seq.empty_frames == [4]
    assert seq.gaps == {1: 2, 3: 1}  # id 1 unseen at 2 and 4, id 3 at 4
    obs = np.isfinite(seq.positions[..., 0])
    assert obs[:, 0].tolist() == [True, True, False, True, False, True]
    assert obs[:, 1].tolist() == [False, False, False, True, False, True]
    assert np.allclose(seq.positions[5, 0], [3.0, -1.0]) and np.allclose(seq.positions[3, 1], [0.5, 1.0])
    assert [len(b) for b in seq.boxes] == [2, 2, 1, 3, 0, 3]  # boxes keep the sitting person
    rep = seq.report()
    assert rep["ids_reappearing_after_gaps"] == 2 and rep["track_gaps"] == 3 and rep["empty_frames"] == 1


def test_keep_sitting(stcrowd_root: Path):
    seq = read_annotation(stcrowd_root / "anno" / "1.json", keep_sitting=True)
    assert seq.ped_ids.tolist() == [1, 2, 3] and seq.sitting_items == 0
    assert seq.gaps[2] == 1  # the sitting person is missing only in the empty frame


def test_grid_from_lidar_frames_with_a_missing_bin(stcrowd_root: Path):
    with pytest.warns(UserWarning, match=r"1 of 6 frames have no \.bin"):
        seq, grid, report = load_sequence(stcrowd_root, 1, GridConfig(resolution=0.1, margin=3.0))
    assert report.frames_read == 5 and report.frames_missing == [SEQ1_MISSING_BIN]
    assert report.ground_z == pytest.approx(GROUND, abs=0.05)
    expected = {(WALL_X, y) for y in WALL_Y}
    got = {(round(x, 2), round(y, 2)) for x, y in grid.cell_centres()}
    assert got == expected  # the wall only: people (boxes), the passer-by (1 of 5 frames) and the overhead point are gone
    # the grid covers every annotated box position plus the margin
    assert np.allclose(grid.origin, [0.5 - 3.0, -1.0 - 3.0])


def test_four_part_frame_names_resolve(stcrowd_root: Path):
    seq, grid, report = load_sequence(stcrowd_root, 2)
    assert report.frames_read == 4 and report.frames_missing == []
    assert grid.occupied.sum() == len(WALL_Y)
    name = seq.frame_names[0]
    assert name.startswith("/data/STCrowd_official/")
    assert resolve_frame(stcrowd_root, 2, name) == stcrowd_root / "pcd" / "2" / "000000.bin"
    assert resolve_frame(stcrowd_root, 2, "/elsewhere/pcd/2/missing.bin") is None


def test_recording_view(stcrowd_root: Path):
    seq = read_annotation(stcrowd_root / "anno" / "2.json")
    rec = seq.recording()
    assert rec.name == "stcrowd_2" and rec.positions.shape == (4, 1, 2) and not rec.removed.any()


def test_split_and_points(stcrowd_root: Path):
    assert read_split(stcrowd_root) == {"train": [1], "val": [2]}
    pts = read_points(stcrowd_root / "pcd" / "1" / "000000.bin")
    assert pts.dtype == np.float32 and pts.shape[1] == 4


def test_points_in_yawed_boxes():
    box = np.array([[0.0, 0.0, 0.0, 2.0, 0.5, 1.0, np.pi / 2]])  # 2 m long along +y after the yaw
    pts = np.array([[0.0, 0.9, 0.0], [0.9, 0.0, 0.0], [0.0, 0.0, 0.6], [0.2, 0.0, 0.0]])
    assert points_in_boxes(pts, box).tolist() == [True, False, False, True]
    assert points_in_boxes(pts, box, margin=0.2).tolist() == [True, False, True, True]


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("{not json", "not valid JSON"),
        ('{"group_id": 1}', r"<root>\.frames: missing field"),
        ('{"frames": [{"items": []}]}', r"frames\[0\]\.frame_name: missing field"),
        (
            '{"frames": [{"frame_name": "a.bin", "items": [{"id": 1, "boundingbox": {"x": 1, "y": 1, "z": 2}}]}]}',
            r"frames\[0\]\.items\[0\]\.position: missing",
        ),
        (
            '{"frames": [{"frame_name": "a.bin", "items": [{"id": 1, "position": {"x": 1, "y": "a", "z": 0}, '
            '"boundingbox": {"x": 1, "y": 1, "z": 2}}]}]}',
            r"frames\[0\]\.items\[0\]\.position\.y: expected a finite number",
        ),
        (
            '{"frames": [{"frame_name": "a.bin", "items": [{"id": "x", "position": {"x": 1, "y": 1, "z": 0}, '
            '"boundingbox": {"x": 1, "y": 1, "z": 2}}]}]}',
            r"frames\[0\]\.items\[0\]\.id: expected an integer id",
        ),
        ('{"frames": {"a": 1}}', r"frames: expected a list"),
    ],
)
def test_malformed_json_names_file_and_field(tmp_path: Path, text: str, field: str):
    path = tmp_path / "anno" / "9.json"
    path.parent.mkdir()
    path.write_text(text)
    with pytest.raises(StcrowdFormatError, match=field) as err:
        read_annotation(path)
    assert str(path) in str(err.value)


def test_duplicate_id_in_a_frame_is_an_error(tmp_path: Path):
    item = _item(4, 1.0, 1.0, 1.7)
    path = tmp_path / "3.json"
    path.write_text(json.dumps({"frames": [{"frame_name": "x.bin", "items": [item, item]}]}))
    with pytest.raises(StcrowdFormatError, match=r"frames\[0\]\.items\[1\]\.id: id 4 appears twice"):
        read_annotation(path)


def test_truncated_bin_is_an_error(tmp_path: Path):
    path = tmp_path / "0.bin"
    path.write_bytes(b"\0" * 20)
    with pytest.raises(StcrowdFormatError, match="not a multiple of 16"):
        read_points(path)


def test_no_bins_at_all_gives_an_empty_map(stcrowd_root: Path):
    for f in (stcrowd_root / "pcd" / "2").iterdir():
        f.unlink()
    with pytest.warns(UserWarning, match="no LiDAR frames found"):
        seq, grid, report = load_sequence(stcrowd_root, 2)
    assert report.frames_read == 0 and not grid.occupied.any()
    with pytest.warns(UserWarning, match="no LiDAR frames found"):
        assert build_grid(stcrowd_root, seq)[0].occupied.shape == grid.occupied.shape
