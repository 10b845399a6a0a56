"""``stgnit-convert``: STCrowd fixture -> expected messages, occlusion in bags, ETH/UCY, simulated scenes, replay."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from stgnit_ros.bags.convert import EPOCH_NS, STEP_NS, main
from stgnit_ros.bags.read import bag_grid, read_bag, track_steps
from stgnit_ros.bags.topics import CLOCK_TOPIC, MAP_TOPIC, TRACKS_GT_TOPIC
from test.conftest import with_onnx
from test.unit.test_stcrowd import SEQ1, WALL_X, WALL_Y, make_stcrowd_fixture


@pytest.fixture
def stcrowd_root(tmp_path: Path) -> Path:
    return make_stcrowd_fixture(tmp_path / "stcrowd")


def _as_dict(step) -> dict[int, tuple[float, float]]:
    return {int(i): (round(float(p[0]), 4), round(float(p[1]), 4)) for i, p in zip(step.ids, step.positions)}


def _expected(frames: dict, skip_sitting: bool = True) -> list[dict[int, tuple[float, float]]]:
    return [{tid: (x, y) for tid, (x, y, h) in items.items() if not (skip_sitting and h < 1.2)} for items in frames.values()]


def test_stcrowd_sequence_converts_to_the_expected_messages(stcrowd_root: Path, tmp_path: Path, capsys):
    bag_path = tmp_path / "seq1"
    assert main(["stcrowd", str(stcrowd_root), "--sequence", "1", "--out", str(bag_path), "--report", str(tmp_path / "r.json")]) == 0
    out, err = capsys.readouterr()
    assert "incomplete 8-step histories" in out
    assert "1 of 6 frames have no .bin" in err
    bag = read_bag(bag_path)
    tracks, gt = track_steps(bag), track_steps(bag, TRACKS_GT_TOPIC)
    assert [s.stamp_ns for s in tracks] == [EPOCH_NS + k * STEP_NS for k in range(6)]
    assert [_as_dict(s) for s in tracks] == _expected(SEQ1)  # gaps stay gaps, the sitting person is left out, frame 4 empty
    assert [_as_dict(s) for s in gt] == _expected(SEQ1)  # no occlusion asked for
    assert len(bag.on(CLOCK_TOPIC)) == 6 and len(bag.on(MAP_TOPIC)) == 1
    grid = bag_grid(bag)
    assert {(round(x, 2), round(y, 2)) for x, y in grid.cell_centres()} == {(WALL_X, y) for y in WALL_Y}
    assert grid.frame_id == "map" and bag.on(MAP_TOPIC)[0].message.header.frame_id == "map"
    meta = bag.custom_data
    assert json.loads(meta["stgnit.source"])["source"] == "stcrowd" and meta["stgnit.seed"] == "0"
    assert json.loads(meta["stgnit.occlusion"])["sensor"] is None
    report = json.loads((tmp_path / "r.json").read_text())
    assert report == json.loads(meta["stgnit.report"])
    assert report["stcrowd"]["empty_frames"] == 1 and report["stcrowd"]["sitting_ids"] == 1
    assert report["stcrowd"]["ids_reappearing_after_gaps"] == 2 and report["lidar_map"]["frames_missing_bin"] == 1
    assert str(stcrowd_root) not in meta["stgnit.report"].replace(f'"root": "{stcrowd_root}"', "")  # warnings name <root>


def test_keep_sitting_option(stcrowd_root: Path, tmp_path: Path):
    assert main(["stcrowd", str(stcrowd_root), "--sequence", "1", "--keep-sitting", "--out", str(tmp_path / "b")]) == 0
    assert [_as_dict(s) for s in track_steps(read_bag(tmp_path / "b"))] == _expected(SEQ1, skip_sitting=False)


def test_occlusion_while_converting(stcrowd_root: Path, tmp_path: Path):
    # sensor at (6, 1.5) looking back (-x): the rays to id 1 (y = -1) cross the wall x = 4.0..4.1, |y| <= 1,
    # the rays to id 3 (y = 1) pass above its end (at x = 4.05 they are at y ~ 1.3)
    bag_path = tmp_path / "occ"
    assert main(["stcrowd", str(stcrowd_root), "--sequence", "1", "--sensor", "6,1.5,180", "--fov", "180", "--out", str(bag_path)]) == 0
    bag = read_bag(bag_path)
    tracks, gt = track_steps(bag), track_steps(bag, TRACKS_GT_TOPIC)
    assert [_as_dict(s) for s in gt] == _expected(SEQ1)  # ground truth keeps everyone
    expected = [{tid: xy for tid, xy in step.items() if tid != 1} for step in _expected(SEQ1)]
    assert [_as_dict(s) for s in tracks] == expected
    report = json.loads(bag.custom_data["stgnit.report"])
    assert report["counts"]["hidden_by_map"] == 4 and report["counts"]["hidden_total"] == 4
    assert report["occlusion"]["sensor"]["yaw_deg"] == pytest.approx(180.0)


def test_random_removal_is_seeded(stcrowd_root: Path, tmp_path: Path):
    runs = []
    for name in ("a", "b"):
        assert (
            main(["stcrowd", str(stcrowd_root), "--sequence", "1", "--drop-share", "0.5", "--seed", "3", "--out", str(tmp_path / name)])
            == 0
        )
        runs.append([_as_dict(s) for s in track_steps(read_bag(tmp_path / name))])
    assert runs[0] == runs[1]
    kept = sum(len(s) for s in runs[0])
    assert kept < sum(len(s) for s in _expected(SEQ1))
    for got, want in zip(runs[0], _expected(SEQ1)):
        assert all(want[k] == v for k, v in got.items())  # only removals, no changes


def test_existing_output_needs_force(stcrowd_root: Path, tmp_path: Path, capsys):
    args = ["stcrowd", str(stcrowd_root), "--sequence", "2", "--out", str(tmp_path / "b")]
    assert main(args) == 0
    assert main(args) == 2
    assert "pass --force" in capsys.readouterr().err
    assert main([*args, "--force"]) == 0
    (tmp_path / "plain").mkdir()
    assert main(["stcrowd", str(stcrowd_root), "--sequence", "2", "--out", str(tmp_path / "plain"), "--force"]) == 2


def test_missing_sequence_and_bad_json_are_clear_errors(stcrowd_root: Path, tmp_path: Path, capsys):
    assert main(["stcrowd", str(stcrowd_root), "--sequence", "7", "--out", str(tmp_path / "x")]) == 2
    assert "7.json: no annotation file" in capsys.readouterr().err
    (stcrowd_root / "anno" / "8.json").write_text('{"frames": [{"frame_name": 3}]}')
    assert main(["stcrowd", str(stcrowd_root), "--sequence", "8", "--out", str(tmp_path / "y")]) == 2
    assert "8.json: frames[0].frame_name: expected a string" in capsys.readouterr().err


def test_eth_ucy_hotel_with_map_and_occlusion(data_root: Path, tmp_path: Path, capsys):
    bag_path = tmp_path / "hotel"
    args = [
        "eth-ucy",
        "hotel",
        "--data-root",
        str(data_root),
        "--start",
        "100",
        "--steps",
        "60",
        "--sensor",
        "auto",
        "--out",
        str(bag_path),
    ]
    assert main(args) == 0
    assert "incomplete 8-step histories" in capsys.readouterr().out
    bag = read_bag(bag_path)
    tracks, gt = track_steps(bag), track_steps(bag, TRACKS_GT_TOPIC)
    assert len(gt) == 60 and len(tracks) == 60
    assert sum(len(s.ids) for s in tracks) < sum(len(s.ids) for s in gt)
    assert bag_grid(bag).occupied.any()
    report = json.loads(bag.custom_data["stgnit.report"])
    assert report["map"] == "EWAP map 'hotel'" and report["recording"] == "biwi_hotel"
    assert report["histories"]["incomplete_share"] > report["histories"]["ground_truth_incomplete_share"]


def test_eth_ucy_scene_without_map(data_root: Path, tmp_path: Path):
    assert main(["eth-ucy", "zara1", "--data-root", str(data_root), "--steps", "40", "--out", str(tmp_path / "z")]) == 0
    bag = read_bag(tmp_path / "z")
    assert not bag_grid(bag).occupied.any()
    report = json.loads(bag.custom_data["stgnit.report"])
    assert report["map"].startswith("no obstacle map") and report["counts"]["hidden_total"] == 0


def test_simulated_bag_is_deterministic(tmp_path: Path):
    pytest.importorskip("jupedsim", reason="the simulator (requirements-sim.txt) is not installed")
    digests = []
    for run in ("a", "b"):
        out = tmp_path / run / "sim"
        args = ["simulate", "--layout", "kiosk", "--sim-seed", "4", "--duration", "8", "--out", str(out)]
        assert main(args) == 0
        digests.append({p.name: p.read_bytes() for p in sorted(out.iterdir())})
    assert digests[0] == digests[1]
    bag = read_bag(tmp_path / "a" / "sim")
    report = json.loads(bag.custom_data["stgnit.report"])
    assert report["simulation"]["seed"] == 4 and report["occlusion"]["sensor"]["x"] == 0.0
    assert report["steps"] == 20 and report["counts"]["hidden_total"] > 0
    assert bag.custom_data["stgnit.simulation_seed"] == "4"
    # --stcrowd-dir keeps the STCrowd-format files; converting them again gives the same bag
    keep = tmp_path / "stcrowd"
    args = [
        "simulate",
        "--layout",
        "kiosk",
        "--sim-seed",
        "4",
        "--duration",
        "8",
        "--stcrowd-dir",
        str(keep),
        "--out",
        str(tmp_path / "c" / "sim"),
    ]
    assert main(args) == 0
    assert (keep / "anno" / "1.json").is_file() and len(list((keep / "pcd" / "1").glob("*.bin"))) == 20
    assert {p.name: p.read_bytes() for p in sorted((tmp_path / "c" / "sim").iterdir())} == digests[0]


def _random_checkpoint(path: Path) -> Path:
    import torch

    from stgnit_ros.config import StgnitConfig
    from stgnit_ros.core.model import STGNIT
    from stgnit_ros.core.predictor import save_checkpoint

    torch.manual_seed(0)
    cfg = StgnitConfig()
    save_checkpoint(path, STGNIT(cfg.model), cfg, {"note": "untrained, for the replay test"})
    return with_onnx(path)


def test_converted_bag_replays_with_ground_truth(tmp_path: Path, capsys):
    pytest.importorskip("jupedsim", reason="the simulator (requirements-sim.txt) is not installed")
    replay = pytest.importorskip("stgnit_ros.tools.replay", reason="stgnit-replay is not there yet")
    bag_path = tmp_path / "sim"
    assert main(["simulate", "--layout", "columns", "--sim-seed", "2", "--duration", "16", "--out", str(bag_path)]) == 0
    capsys.readouterr()
    ckpt = _random_checkpoint(tmp_path / "untrained.pt")
    assert replay.main([str(bag_path), "--model-path", str(ckpt), "--json", str(tmp_path / "m.json")]) == 0
    out = capsys.readouterr().out
    assert "minADE_3" in out and "minFDE_3" in out
    figures = json.loads((tmp_path / "m.json").read_text())
    assert figures["n"] > 0 and np.isfinite(figures["ade"]) and figures["fde"] >= 0
