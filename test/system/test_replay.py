"""Bag IO and replay: deterministic bags, the node's predictions equal the core predictor's, scores."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from stgnit_ros.bags.read import bag_grid, read_bag, track_steps
from stgnit_ros.bags.replay import replay
from stgnit_ros.bags.report import summary
from stgnit_ros.bags.scoring import CVM3_ANGLE_DEG, score
from stgnit_ros.bags.topics import CLOCK_TOPIC, MAP_TOPIC, TRACKS_GT_TOPIC, TRACKS_TOPIC, TrackStep
from stgnit_ros.bags.write import write_bag, write_messages
from stgnit_ros.config import ObstacleConfig
from stgnit_ros.core.metrics import min_ade_fde
from stgnit_ros.core.obstacles import ObstacleNodes, OccupancyMap
from stgnit_ros.core.overrides import effective_config
from stgnit_ros.core.predictor import TwoPassPredictor
from stgnit_ros.core.service import ServiceConfig
from stgnit_ros.ros.messages import clock_message, stamp_to_ns, track_markers_message
from stgnit_ros.ros.path_markers import path_markers_to_arrays
from stgnit_ros.ros.point_cloud import cloud_points
from stgnit_ros.tools.replay import main

REPO = Path(__file__).resolve().parents[2]
STEP = 400_000_000
T_START = 2_000_000_000_000


def scene(n_tracks: int = 7, n_steps: int = 36, seed: int = 3) -> tuple[list[TrackStep], list[TrackStep], OccupancyMap]:
    """Walkers past a wall; the tracker misses 25 % of the detections and each walker exists for part of the time."""
    rng = np.random.default_rng(seed)
    start = rng.uniform(0, 8, (n_tracks, 2))
    vel = rng.normal(0, 0.5, (n_tracks, 2)) + np.array([0.5, 0.0])
    alive = np.zeros((n_steps, n_tracks), dtype=bool)
    for i in range(n_tracks):
        a = rng.integers(0, n_steps // 3)
        alive[a : a + rng.integers(n_steps // 2, n_steps), i] = True
    tracks, truth = [], []
    for k in range(n_steps):
        pos = start + k * vel * 0.4 + rng.normal(0, 0.02, (n_tracks, 2))
        ids = np.flatnonzero(alive[k]) + 10
        truth.append(TrackStep(T_START + k * STEP, ids, pos[alive[k]]))
        seen = alive[k] & (rng.random(n_tracks) > 0.25)
        tracks.append(TrackStep(T_START + k * STEP, np.flatnonzero(seen) + 10, pos[seen]))
    occupied = np.zeros((160, 240), dtype=bool)
    occupied[90:94, 20:200] = True  # a wall at y = 4.0 .. 4.4
    return tracks, truth, OccupancyMap(occupied, 0.05, np.array([-1.0, -0.5]), "map")


@pytest.fixture(scope="module")
def written_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tracks, truth, grid = scene()
    path = tmp_path_factory.mktemp("bags") / "walkers"
    write_bag(path, "map", tracks, truth, grid, {"source": "test_replay", "seed": "3"})
    return path


def bundled_bags() -> list[Path]:
    root = REPO / "bags"
    return sorted([p for p in root.glob("*") if (p / "metadata.yaml").is_file() or p.suffix == ".mcap"]) if root.is_dir() else []


def test_write_bag_is_deterministic_and_ros2_readable(tmp_path: Path) -> None:
    tracks, truth, grid = scene(n_steps=10)
    for d in ("a", "b"):
        write_bag(tmp_path / d / "bag", "map", tracks, truth, grid, {"source": "x", "seed": "1"})
    for name in ("bag.mcap", "metadata.yaml"):
        assert (tmp_path / "a" / "bag" / name).read_bytes() == (tmp_path / "b" / "bag" / name).read_bytes()
    info = yaml.safe_load((tmp_path / "a" / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["custom_data"] == {"source": "x", "seed": "1"} and info["storage_identifier"] == "mcap"
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert {n: t["message_count"] for n, t in topics.items()} == {CLOCK_TOPIC: 10, MAP_TOPIC: 1, TRACKS_TOPIC: 10, TRACKS_GT_TOPIC: 10}
    (map_qos,) = topics[MAP_TOPIC]["topic_metadata"]["offered_qos_profiles"]
    assert map_qos["durability"] == "transient_local" and map_qos["reliability"] == "reliable" and map_qos["depth"] == 1
    assert topics[TRACKS_TOPIC]["topic_metadata"]["type"] == "visualization_msgs/msg/MarkerArray"
    assert topics[TRACKS_TOPIC]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    # an independent reader (rosbags' own Jazzy deserializer) sees the same tracks
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(tmp_path / "a" / "bag") as reader:
        conn = [c for c in reader.connections if c.topic == TRACKS_TOPIC]
        msgs = [store.deserialize_cdr(raw, c.msgtype) for c, _, raw in reader.messages(connections=conn)]
    for step, msg in zip(tracks, msgs):
        assert [m.id for m in msg.markers] == step.ids.tolist()
        np.testing.assert_array_equal([[m.pose.position.x, m.pose.position.y] for m in msg.markers], step.positions.reshape(-1, 2))
        assert {stamp_to_ns(m.header.stamp) for m in msg.markers} <= {step.stamp_ns}
    bag = read_bag(tmp_path / "a" / "bag")
    assert bag.custom_data == {"source": "x", "seed": "1"}
    back = track_steps(bag)
    assert [s.ids.tolist() for s in back if len(s.ids)] == [s.ids.tolist() for s in tracks if len(s.ids)]
    np.testing.assert_array_equal(bag_grid(bag).occupied, grid.occupied)


def independent_history(steps: list[TrackStep], t0_end: int) -> tuple[np.ndarray, np.ndarray]:
    """``(ids [S], history [8, S, 2])`` of every track with a detection in the 8 steps ending at ``t0_end``, by id."""
    latest: dict[tuple[int, int], tuple[int, np.ndarray]] = {}
    for step in steps:
        back = (t0_end - step.stamp_ns) // STEP
        if step.stamp_ns > t0_end or back >= 8:
            continue
        for i, p in zip(step.ids.tolist(), step.positions):
            j = 7 - int(back)
            if (i, j) not in latest or latest[(i, j)][0] <= step.stamp_ns:
                latest[(i, j)] = (step.stamp_ns, p)
    ids = np.array(sorted({i for i, _ in latest}), dtype=np.int64)
    hist = np.full((8, len(ids), 2), np.nan)
    for (i, j), (_, p) in latest.items():
        hist[j, int(np.searchsorted(ids, i))] = p
    return ids, hist


def check_replay_equals_core(bag_path: Path, checkpoint: Path, out: Path, max_ticks: int = 40, edge_radius: float | None = None) -> int:
    """Replay ``bag_path``; every published path equals the core predictor on independently built histories.

    ``edge_radius``: the node's parameter (None = its default); the core predictor gets the node's settings over the
    checkpoint's (``core/overrides.py``: the radii, 0 = fully connected, and ``smooth_history``).
    """
    config = ServiceConfig(model_path=str(checkpoint))
    if edge_radius is not None:
        config = replace(config, edge_radius=edge_radius, edge_radius_min_tracks=0)
    result = replay(bag_path, config, out)
    bag = read_bag(bag_path)
    steps = track_steps(bag)
    grid = bag_grid(bag)
    predictor = TwoPassPredictor.load(checkpoint)
    predictor.config = effective_config(config, predictor.config)  # the node's parameters over the checkpoint's
    assert predictor.config.obstacles == ObstacleConfig() and predictor.config.ordering.enabled  # = the node's defaults
    frame = next(m.message.markers[0].header.frame_id for m in bag.on(TRACKS_TOPIC) if m.message.markers)
    nodes = ObstacleNodes(grid, predictor.config.obstacles) if grid is not None and grid.frame_id == frame else None
    published = [m for m in read_bag(out).messages if m.topic == "/predicted_paths"]
    assert len(published) == len(result.ticks) > 0
    compared = 0
    for msg in published:
        adds = path_markers_to_arrays(msg.message)
        if not adds:
            continue
        t0_end = stamp_to_ns(msg.message.markers[0].header.stamp)
        ids, hist = independent_history(steps, t0_end)
        direct = predictor.predict(hist, nodes)
        assert {i for _, i in adds} == set(ids[direct.predicted].tolist())
        for (k, i), path in adds.items():
            np.testing.assert_allclose(path, direct.paths[k, :, int(np.searchsorted(ids, i))], atol=1e-6)
        compared += 1
        if compared >= max_ticks:
            break
    return compared


@pytest.mark.parametrize("edge_radius", [None, 0.0, 2.0])
def test_replay_equals_the_core_predictor(written_bag: Path, small_checkpoint: Path, tmp_path: Path, edge_radius: float | None) -> None:
    assert check_replay_equals_core(written_bag, small_checkpoint, tmp_path / "out.mcap", edge_radius=edge_radius) >= 20


@pytest.mark.parametrize("bag_path", bundled_bags(), ids=lambda p: p.name)
def test_replay_of_bundled_bags_equals_the_core_predictor(bag_path: Path, small_checkpoint: Path, tmp_path: Path) -> None:
    assert check_replay_equals_core(bag_path, small_checkpoint, tmp_path / "out.mcap", max_ticks=15) > 0


def test_scores_follow_the_protocol(written_bag: Path, small_checkpoint: Path) -> None:
    result = replay(written_bag, ServiceConfig(model_path=str(small_checkpoint)))
    truth = {(s.stamp_ns, int(i)): p for s in track_steps(read_bag(written_bag), TRACKS_GT_TOPIC) for i, p in zip(s.ids, s.positions)}
    ade, fde, n_incomplete, made_incomplete = [], [], 0, 0
    for tick in result.ticks:
        for p, i in enumerate(tick.ids.tolist()):
            made_incomplete += int(tick.incomplete[p])
            future = [truth.get((tick.stamp_ns + (j + 1) * STEP, i)) for j in range(12)]
            if any(f is None for f in future):
                continue  # scored only with all 12 future steps in /tracks_gt
            a, f = min_ade_fde(tick.paths[:3, :, p : p + 1], np.array(future)[:, None])
            ade.append(a[0])
            fde.append(f[0])
            n_incomplete += int(tick.incomplete[p])
    figures = result.figures()
    assert figures["n"] == len(ade) > 0 and figures["k"] == 3
    assert figures["ade"] == pytest.approx(np.mean(ade), abs=1e-9) and figures["fde"] == pytest.approx(np.mean(fde), abs=1e-9)
    assert figures["n_incomplete"] == n_incomplete > 0
    assert result.predictions_incomplete == made_incomplete >= n_incomplete
    assert result.predictions > figures["n"]  # some predictions run past the end of the ground truth


def test_cli_writes_bag_json_and_png(written_bag: Path, small_checkpoint: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out, js, png = tmp_path / "out.mcap", tmp_path / "scores.json", tmp_path / "scene.png"
    assert main([str(written_bag), "--out", str(out), "--json", str(js), "--png", str(png), "--model-path", str(small_checkpoint)]) == 0
    printed = capsys.readouterr().out
    assert "minADE_3" in printed and "incomplete histories" in printed
    assert "constant velocity" in printed and "CVM-3" in printed
    figures = json.loads(js.read_text())
    assert set(figures) == {"ade", "fde", "n", "n_incomplete", "k", "ade1", "fde1", "cv", "cvm3", "lscv", "lscv3"} and figures["n"] > 0
    assert figures["cv"]["n"] == figures["cvm3"]["n"] == figures["n"] and figures["cvm3"]["angle_deg"] == CVM3_ANGLE_DEG
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    with Reader(out) as reader:
        assert {c.topic for c in reader.connections} == {"/predicted_paths", "/predicted_points", "/diagnostics"}
        times = [t for _, t, _ in reader.messages()]
    assert times == sorted(times)
    assert main([str(written_bag), "--model-path", str(tmp_path / "missing.pt")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_replay_is_deterministic(written_bag: Path, small_checkpoint: Path, tmp_path: Path) -> None:
    outputs = []
    for _ in range(2):
        result = replay(written_bag, ServiceConfig(model_path=str(small_checkpoint)))
        outputs.append([(topic, t) for topic, t, _ in result.published if topic != "/diagnostics"])
        outputs.append(np.concatenate([r.paths.reshape(-1) for r in result.ticks]))
    assert outputs[0] == outputs[2]
    np.testing.assert_array_equal(outputs[1], outputs[3])


def test_replay_without_map_or_truth(tmp_path: Path, small_checkpoint: Path) -> None:
    tracks, _, _ = scene(n_steps=12)
    write_bag(tmp_path / "bare", "odom", tracks)
    result = replay(tmp_path / "bare", ServiceConfig(model_path=str(small_checkpoint), global_frame="odom"))
    assert result.ground_truth is None and result.grid is None and result.predictions > 0
    assert all(t.first_pass_only and t.frame_id == "odom" for t in result.ticks)
    # in another global_frame, with no /tf in the bag, every detection is counted, none predicted
    elsewhere = replay(tmp_path / "bare", ServiceConfig(model_path=str(small_checkpoint)))
    assert elsewhere.predictions == 0 and elsewhere.dropped["no_transform"] == sum(len(s.ids) for s in tracks)
    assert elsewhere.tf_misses == {"unknown_frame": sum(1 for s in tracks if len(s.ids))}
    assert all(t.frame_id == "map" for t in elsewhere.ticks)
    with pytest.raises(ValueError, match="no /people messages"):
        replay(tmp_path / "bare", ServiceConfig(model_path=str(small_checkpoint)), tracks_topic="/people")


def independent_cv(history: np.ndarray) -> np.ndarray:
    """``[12, 2]`` constant velocity of one ``[8, 2]`` history: from its last two observed steps, written out."""
    seen = [j for j in range(8) if np.isfinite(history[j]).all()]
    last = history[seen[-1]]
    vel = (last - history[seen[-2]]) / (seen[-1] - seen[-2]) if len(seen) > 1 else np.zeros(2)
    return np.array([last + (j + 1 + 7 - seen[-1]) * vel for j in range(12)])


def test_replay_scores_cv_and_cvm3_on_the_same_predictions(written_bag: Path, small_checkpoint: Path) -> None:
    result = replay(written_bag, ServiceConfig(model_path=str(small_checkpoint)))
    figures = result.figures()
    assert figures["n"] > 0 and figures["cv"]["n"] == figures["cvm3"]["n"] == figures["n"]
    assert figures["cv"]["n_incomplete"] == figures["cvm3"]["n_incomplete"] == figures["n_incomplete"] > 0
    steps = track_steps(read_bag(written_bag))
    truth = {(s.stamp_ns, int(i)): p for s in track_steps(read_bag(written_bag), TRACKS_GT_TOPIC) for i, p in zip(s.ids, s.positions)}
    ade, fde, one_tick = [], [], None
    for tick in result.ticks:
        ids, hist = independent_history(steps, tick.stamp_ns)  # from the bag, not from the node
        scored = 0
        for i in tick.ids.tolist():
            future = [truth.get((tick.stamp_ns + (j + 1) * STEP, i)) for j in range(12)]
            if any(f is None for f in future):
                continue
            err = np.linalg.norm(independent_cv(hist[:, int(np.searchsorted(ids, i))]) - np.array(future), axis=-1)
            ade.append(err.mean())
            fde.append(err[-1])
            scored += 1
        if scored >= 2 and one_tick is None:
            one_tick = (tick, ade[-scored:], fde[-scored:])
    assert len(ade) == figures["n"]
    assert figures["cv"]["ade"] == pytest.approx(np.mean(ade), abs=1e-9) and figures["cv"]["fde"] == pytest.approx(np.mean(fde), abs=1e-9)
    # the model's first path alone, on the same predictions: at least its best-of-3
    first = [np.linalg.norm(t.paths[0, :, p] - np.array([truth[(t.stamp_ns + (j + 1) * STEP, i)] for j in range(12)]), axis=-1)
             for t in result.ticks for p, i in enumerate(t.ids.tolist())
             if all((t.stamp_ns + (j + 1) * STEP, i) in truth for j in range(12))]
    assert figures["ade1"] == pytest.approx(np.mean([e.mean() for e in first]), abs=1e-9) and figures["ade1"] >= figures["ade"]
    assert figures["fde1"] == pytest.approx(np.mean([e[-1] for e in first]), abs=1e-9)
    tick, tick_ade, tick_fde = one_tick
    single = score([tick], result.ground_truth, 3)
    assert single["cv"].n == single["model"].n == single["cvm3"].n == len(tick_ade)
    assert single["cv"].ade == pytest.approx(np.mean(tick_ade), abs=1e-9) and single["cv"].fde == pytest.approx(np.mean(tick_fde), abs=1e-9)
    # CVM-3 holds the CV path, so it is never worse; with a 0-degree fan its three paths are CV's
    assert figures["cvm3"]["ade"] <= figures["cv"]["ade"] and figures["cvm3"]["fde"] <= figures["cv"]["fde"]
    flat = score(result.ticks, result.ground_truth, 3, cvm3_angle_deg=0.0)
    assert flat["cvm3"].ade == pytest.approx(figures["cv"]["ade"], abs=1e-12) and flat["model"].ade == figures["ade"]
    wide = score(result.ticks, result.ground_truth, 3, cvm3_angle_deg=30.0)
    assert wide["cvm3"].ade != figures["cvm3"]["ade"]
    text = summary(result, "walkers")
    assert f"same {figures['n']} predictions: constant velocity ADE = {figures['cv']['ade']:.3f} m" in text
    assert f"model / CVM-3 = {figures['ade'] / figures['cvm3']['ade']:.2f} x ADE" in text


def test_replay_publishes_a_path_for_every_tracked_person(written_bag: Path, small_checkpoint: Path, tmp_path: Path) -> None:
    """Model and fallback paths on the same topics: every track seen in the window has one, flagged by source / namespace."""
    out = tmp_path / "out.mcap"
    result = replay(written_bag, ServiceConfig(model_path=str(small_checkpoint)), out)
    published = read_bag(out)
    clouds = [m.message for m in published.messages if m.topic == "/predicted_points"]
    paths = [m.message for m in published.messages if m.topic == "/predicted_paths"]
    assert len(clouds) == len(paths) == len(result.ticks)
    with_fallback = 0
    for tick, cloud, markers in zip(result.ticks, clouds, paths):
        model, fallback = set(tick.ids.tolist()), set(tick.fallback_ids.tolist())
        assert not model & fallback and model | fallback == set(tick.scene_ids.tolist())  # nobody disappears
        pts = cloud_points(cloud)
        assert set(pts["track_id"][pts["source"] == 0].tolist()) == set(tick.output_ids.tolist())  # output ids
        assert set(pts["track_id"][pts["source"] > 0].tolist()) == set(tick.fallback_output_ids.tolist())
        drawn = {m.id for m in markers.markers if m.ns.endswith("/fallback") and m.action == 0}
        assert drawn == fallback and cloud.header.frame_id == "map"
        with_fallback += bool(fallback)
    assert with_fallback > 0 and result.fallbacks == sum(len(t.fallback_ids) for t in result.ticks) > 0
    quiet = replay(written_bag, ServiceConfig(model_path=str(small_checkpoint), publish_fallback=False))
    assert quiet.fallbacks == 0 and quiet.predictions == result.predictions


def test_baselines_follow_a_lagging_tracker(tmp_path: Path, small_checkpoint: Path) -> None:
    """A camera tracker whose detections arrive 0.8 s late next to a prompt LiDAR: the node predicts its tracks from
    their own (earlier) t0; CV on the same predictions is carried on to the tick's t0, as an independent CV from the
    detections received by each tick is."""
    rng = np.random.default_rng(5)
    lag = 2 * STEP
    start = rng.uniform(0, 6, (8, 2))
    vel = rng.normal(0, 0.4, (8, 2)) + np.array([0.6, 0.0])
    ids = np.arange(8) + 10
    lidar, camera = ids[:4], ids[4:]
    records: list[tuple[str, int, object]] = []
    received: list[tuple[int, TrackStep]] = []  # (log time, detections)
    for k in range(40):
        stamp = T_START + k * STEP
        pos = start + k * vel * 0.4
        for group, delay in ((lidar, 0), (camera, lag)):
            cols = group - 10
            msg = track_markers_message(group, pos[cols], "map", stamp, "lidar" if delay == 0 else "camera")
            records.append(("/tracks", stamp + delay, msg))
            received.append((stamp + delay, TrackStep(stamp, group, pos[cols])))
            gt = track_markers_message(group, pos[cols], "map", stamp, "lidar" if delay == 0 else "camera")
            records.append(("/tracks_gt", stamp, gt))
        records.append(("/clock", stamp, clock_message(stamp)))
    records.sort(key=lambda r: r[1])
    write_messages(tmp_path / "lagging", records)
    result = replay(tmp_path / "lagging", ServiceConfig(model_path=str(small_checkpoint)))
    figures = result.figures()
    shifted = [t for t in result.ticks if (t.t0_shift_steps[t.predicted] > 0).any()]
    assert shifted and figures["n"] > 0 and figures["cv"]["n"] == figures["n"]
    truth = {(s.stamp_ns, int(i)): p for _, s in received for i, p in zip(s.ids, s.positions)}
    delay_ns = round(ServiceConfig().tick_delay_s * 1e9)
    ade, shifted_scored = [], 0
    for tick in result.ticks:
        arrived = [s for t, s in received if t <= tick.stamp_ns + tick.latency_ns + delay_ns]  # what the node had
        hist_ids, hist = independent_history(arrived, tick.stamp_ns)
        shift = dict(zip(tick.scene_ids[tick.predicted].tolist(), tick.t0_shift_steps[tick.predicted].tolist()))
        for i in tick.ids.tolist():
            future = [truth.get((tick.stamp_ns + (j + 1) * STEP, i)) for j in range(12)]
            if any(f is None for f in future):
                continue
            path = independent_cv(hist[:, int(np.searchsorted(hist_ids, i))])
            ade.append(np.linalg.norm(path - np.array(future), axis=-1).mean())
            shifted_scored += shift[i] > 0
    assert shifted_scored > 0 and len(ade) == figures["n"]
    assert figures["cv"]["ade"] == pytest.approx(np.mean(ade), abs=1e-9)
