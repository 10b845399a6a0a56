"""Bags as robots record them: tracks in a moving sensor frame with /tf, cut-off files, bad inputs, other formats."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from stgnit_ros.bags.read import BagError, read_bag
from stgnit_ros.bags.replay import replay
from stgnit_ros.bags.report import summary
from stgnit_ros.bags.tf import tf_message
from stgnit_ros.bags.topics import CLOCK_TOPIC, MAP_TOPIC, TF_STATIC_TOPIC, TF_TOPIC, TRACKS_GT_TOPIC, TRACKS_TOPIC
from stgnit_ros.bags.write import write_messages
from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.core.service import ServiceConfig
from stgnit_ros.core.transforms import Transform2D
from stgnit_ros.ros.messages import clock_message, occupancy_grid_message, track_markers_message
from stgnit_ros.tools.replay import main

REPO = Path(__file__).resolve().parents[2]
S = 1_000_000_000
STEP = 400_000_000
T0 = 500 * S
#: The tracker's output reaches the bag this long after its stamp (tf is already there by then).
TRACKER_DELAY = 30_000_000


def yaw_q(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def robot_pose(t: float) -> Transform2D:
    """odom <- base_link: the robot drives a left curve of radius 6 m at 0.9 m/s."""
    w = 0.15
    return Transform2D("odom", "base_link", 6.0 * math.sin(w * t), 6.0 * (1 - math.cos(w * t)), w * t)


#: base_link <- laser: mounted 0.3 m ahead, 0.1 m left, 0.4 m up, facing backwards.
LASER = Transform2D("base_link", "laser", 0.3, 0.1, math.pi)


def walkers(n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """``ids [4]``, ``positions [n_steps, 4, 2]`` in odom: four people walking straight lines with a little noise."""
    rng = np.random.default_rng(7)
    start = rng.uniform(-3, 8, (4, 2))
    vel = rng.normal(0, 0.6, (4, 2))
    k = np.arange(n_steps)[:, None, None]
    return np.array([3, 4, 5, 6]), start + k * 0.4 * vel + rng.normal(0, 0.03, (n_steps, 4, 2))


def robot_records(n_steps: int, in_odom: bool, tf_until_step: int | None = None,
                  tf_lag_ns: int = 0) -> list[tuple[str, int, object]]:
    """The bag's records: /tracks in ``laser`` (with /tf at 20 Hz and /tf_static) or the same scene in ``odom``.

    ``tf_until_step``: /tf stops after this step (the later detections have no transform). ``tf_lag_ns``: each
    transform is logged this long after its stamp (the tracks ``TRACKER_DELAY`` after theirs).
    """
    ids, pos = walkers(n_steps)
    records: list[tuple[int, int, str, object]] = []
    if not in_odom:
        mount = (T0 - S, "base_link", "laser", (LASER.x, LASER.y, 0.4), yaw_q(LASER.yaw))
        records.append((T0 - S, 0, TF_STATIC_TOPIC, tf_message([mount])))
        last_tf = (tf_until_step if tf_until_step is not None else n_steps - 1) * STEP
        for k in range(-20, last_tf // 50_000_000 + 1):  # 20 Hz, on the tracker's stamps as well
            stamp = T0 + k * 50_000_000
            pose = robot_pose((stamp - T0) / S)
            pose_tf = (stamp, "odom", "base_link", (pose.x, pose.y, 0.0), yaw_q(pose.yaw))
            records.append((stamp + tf_lag_ns, 1, TF_TOPIC, tf_message([pose_tf])))
    for k in range(n_steps):
        stamp = T0 + k * STEP
        records.append((stamp, 0, CLOCK_TOPIC, clock_message(stamp)))
        world = pos[k]
        if in_odom:
            msg = track_markers_message(ids, world, "odom", stamp)
        else:
            odom_laser = robot_pose(k * 0.4).compose(LASER)
            msg = track_markers_message(ids, odom_laser.inverse().apply(world), "laser", stamp)
        records.append((stamp + TRACKER_DELAY, 2, TRACKS_TOPIC, msg))
        records.append((stamp + TRACKER_DELAY, 3, TRACKS_GT_TOPIC, track_markers_message(ids, world, "odom", stamp)))
    records.sort(key=lambda r: (r[0], r[1]))
    return [(topic, t, msg) for t, _, topic, msg in records]


@pytest.mark.parametrize("tf_lag_ms", [0, 45])
def test_moving_robot_tf_bag_equals_the_scene_in_odom(tmp_path: Path, small_checkpoint: Path, tf_lag_ms: int) -> None:
    """Walkers seen from a laser on a robot driving a curve (odom <- base_link in /tf, base_link <- laser static),
    replayed with global_frame odom, give the same predictions as the scene given in odom, to 1e-6, also when each
    transform is logged 15 ms after the tracks that need it (they wait, as in the node); once /tf stops, the later
    detections are counted as missing transforms, not approximated.

    Catches: /tf not read, a transform taken at the wrong stamp (the robot moves 0.36 m a step), a wrong chain order,
    the static mount ignored, extrapolation past the last transform, no wait for a late transform, misses not
    counted."""
    n_steps, stop = 40, 30
    records = robot_records(n_steps, in_odom=False, tf_until_step=stop, tf_lag_ns=tf_lag_ms * 1_000_000)
    write_messages(tmp_path / "robot", records)
    write_messages(tmp_path / "odom", robot_records(n_steps, in_odom=True))
    config = ServiceConfig(model_path=str(small_checkpoint), global_frame="odom")
    robot, odom = replay(tmp_path / "robot", config), replay(tmp_path / "odom", config)
    # ticks whose window ends before /tf stops are the same to 1e-6
    compared = 0
    last_tf_ns = T0 + stop * STEP
    for a, b in zip(robot.ticks, odom.ticks):
        assert a.stamp_ns == b.stamp_ns
        if a.stamp_ns > last_tf_ns:
            break
        assert a.keys == b.keys
        np.testing.assert_allclose(a.history, b.history, atol=1e-9, equal_nan=True)
        np.testing.assert_allclose(a.paths, b.paths, atol=1e-6)
        compared += int(len(a.ids) > 0)
    assert compared >= 20
    # after /tf stops (beyond the 0.1 s tolerance), every later detection is counted, none used
    missed_steps = n_steps - 1 - stop
    assert robot.dropped.get("no_transform") == 4 * missed_steps
    assert robot.tf_misses == {"after_last": missed_steps}
    assert "no_transform" not in odom.dropped and not odom.tf_misses
    assert robot.transforms["static"] == 1 and robot.transforms["dynamic"] == 20 + stop * 8 + 1
    assert robot.transforms.get("tracks_waited", 0) == (stop + 1 if tf_lag_ms > 30 else 0)  # 15 ms each, then in
    assert robot.transforms["tracks_wait_expired"] == missed_steps
    text = summary(robot, "robot")
    assert "after_last" in text and "transforms" in text


def test_tf_topic_is_remappable_and_unknown_frames_are_counted(tmp_path: Path, small_checkpoint: Path) -> None:
    """/tf recorded as /robot/tf: --tf-topic finds it; without it every detection in 'laser' is counted with the
    reason 'unknown_frame' (catches a hard-coded /tf topic, or silently dropped detections)."""
    records = [(TF_TOPIC.replace("/tf", "/robot/tf") if topic == TF_TOPIC else topic, t, m)
               for topic, t, m in robot_records(12, in_odom=False)]
    write_messages(tmp_path / "remapped", records)
    config = ServiceConfig(model_path=str(small_checkpoint), global_frame="odom")
    plain = replay(tmp_path / "remapped", config)
    assert plain.predictions == 0 and plain.dropped["no_transform"] == 4 * 12 and plain.tf_misses == {"unknown_frame": 12}
    remapped = replay(tmp_path / "remapped", config, tf_topic="/robot/tf")
    assert remapped.predictions > 0 and not remapped.tf_misses and "no_transform" not in remapped.dropped


# --- cut-off recordings ------------------------------------------------------------


@pytest.fixture(scope="module")
def full_columns(small_checkpoint: Path) -> object:
    return replay(REPO / "bags" / "sim_columns", ServiceConfig(model_path=str(small_checkpoint)))


@pytest.mark.parametrize("cut", [0.25, 0.5, 0.75])
def test_a_cut_off_bundled_bag_replays_its_readable_part(cut: float, full_columns: object, small_checkpoint: Path,
                                                         tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """sim_columns cut at 25, 50 and 75 % of its bytes (metadata.yaml kept, as a crashed recorder leaves it):
    the replay warns, says how much it read, exits 0, and its predictions are the full bag's up to the cut.

    Catches: the rosbags 'File end magic is invalid' traceback, a reader that loses the partial chunk (the bundled
    bags are one chunk), ticks after the cut that saw less than the full bag's did."""
    bag = tmp_path / "sim_columns"
    shutil.copytree(REPO / "bags" / "sim_columns", bag)
    mcap = bag / "sim_columns.mcap"
    raw = mcap.read_bytes()
    mcap.write_bytes(raw[: int(len(raw) * cut)])
    cut_read = read_bag(bag)
    assert cut_read.truncated and "cut off" in cut_read.truncated
    result = replay(bag, ServiceConfig(model_path=str(small_checkpoint)))
    full = full_columns
    assert 0 < len(result.ticks) < len(full.ticks)
    last = cut_read.messages[-1].log_time_ns
    assert result.ticks[-1].stamp_ns < last
    for a, b in zip(result.ticks, full.ticks):
        assert a.stamp_ns == b.stamp_ns and a.keys == b.keys and a.fallback_ids.tolist() == b.fallback_ids.tolist()
        np.testing.assert_array_equal(a.paths, b.paths)
    # the full bag's ticks up to the last message read are all there
    assert len(result.ticks) == sum(1 for t in full.ticks if t.stamp_ns < last)
    seconds = (last - cut_read.messages[0].log_time_ns) / 1e9
    assert 0 < seconds < 89.6  # part of the bag (the map at its start and the crowd make bytes uneven in time)
    assert main([str(bag), "--model-path", str(small_checkpoint)]) == 0
    captured = capsys.readouterr()
    warning = [line for line in captured.err.splitlines() if "truncated" in line]
    assert len(warning) == 1 and str(bag) in warning[0] and result.extent in warning[0] and f"{seconds:.1f} s of bag" in warning[0]
    assert "WARNING" in captured.out and f"{seconds:.1f} s of bag" in captured.out and "minADE_3" in captured.out


def test_a_bare_cut_off_mcap_and_a_directory_without_metadata(tmp_path: Path) -> None:
    """A bare .mcap cut at half is read up to its last whole message; a directory without metadata.yaml holding one
    .mcap is read as that file (catches 'Expected metadata file ... does not exist')."""
    raw = (REPO / "bags" / "sim_doorway" / "sim_doorway.mcap").read_bytes()
    whole = read_bag(REPO / "bags" / "sim_doorway")
    (tmp_path / "half.mcap").write_bytes(raw[: len(raw) // 2])
    half = read_bag(tmp_path / "half.mcap")
    assert half.truncated and 0 < len(half.messages) < len(whole.messages)
    assert [(m.topic, m.log_time_ns) for m in half.messages] == [(m.topic, m.log_time_ns) for m in whole.messages[: len(half.messages)]]
    (tmp_path / "nometa").mkdir()
    (tmp_path / "nometa" / "rec.mcap").write_bytes(raw)
    again = read_bag(tmp_path / "nometa")
    assert not again.truncated and len(again.messages) == len(whole.messages)


# --- bad inputs: one line, exit 2 ------------------------------------------------------


def bad_inputs(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    """name -> (path, a phrase its error line must hold)."""
    stamp = T0
    write_messages(tmp_path / "no_tracks", [(CLOCK_TOPIC, stamp, clock_message(stamp))])
    write_messages(tmp_path / "wrong_type", [(TRACKS_TOPIC, stamp, clock_message(stamp))])
    write_messages(tmp_path / "empty", [])
    raw = (REPO / "bags" / "sim_columns" / "sim_columns.mcap").read_bytes()
    (tmp_path / "stub.mcap").write_bytes(raw[:40])
    (tmp_path / "garbage.mcap").write_bytes(b"not a bag at all" * 10)
    (tmp_path / "zero.bag").write_bytes(b"")
    (tmp_path / "folder").mkdir()
    (tmp_path / "folder" / "notes.txt").write_text("x")
    return {
        "missing": (tmp_path / "missing", "no such file"),
        "no usable topic": (tmp_path / "no_tracks", "/clock (rosgraph_msgs/msg/Clock)"),
        "wrong message type": (tmp_path / "wrong_type", "expected visualization_msgs/msg/MarkerArray"),
        "empty bag": (tmp_path / "empty", "empty bag"),
        "nothing readable": (tmp_path / "stub.mcap", "nothing readable"),
        "not a bag": (tmp_path / "garbage.mcap", "not a bag"),
        "empty file": (tmp_path / "zero.bag", "empty file"),
        "folder": (tmp_path / "folder", "not a bag"),
    }


def test_every_bad_input_is_one_line_and_exit_2(tmp_path: Path, small_checkpoint: Path, capsys: pytest.CaptureFixture) -> None:
    """Missing file, a bag with no /tracks (its topics listed), /tracks of the wrong type, an empty bag, a file cut
    before its first message, not a bag at all: exit 2 and one stderr line naming the file (catches tracebacks,
    exit 1, messages that do not say which file)."""
    for name, (path, phrase) in bad_inputs(tmp_path).items():
        code = main([str(path), "--model-path", str(small_checkpoint)])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2, name
        assert len(err) == 1 and str(path) in err[0] and phrase in err[0], (name, err)
        assert "Traceback" not in err[0]
    with pytest.raises(BagError):
        read_bag(tmp_path / "stub.mcap")


def test_a_zero_baseline_error_prints_as_such(tmp_path: Path, small_checkpoint: Path, capsys: pytest.CaptureFixture) -> None:
    """One person on a perfectly straight line at constant speed: CV and CVM-3 are exact (error 0); the summary
    says so instead of dividing by it (catches the ZeroDivisionError in summary)."""
    ids = np.array([1])
    records = []
    for k in range(30):
        stamp = T0 + k * STEP
        p = np.array([[0.5 * k * 0.4 * 2, 1.0]])
        records += [(TRACKS_TOPIC, stamp, track_markers_message(ids, p, "map", stamp)),
                    (TRACKS_GT_TOPIC, stamp, track_markers_message(ids, p, "map", stamp))]
    write_messages(tmp_path / "straight", records)
    assert main([str(tmp_path / "straight"), "--model-path", str(small_checkpoint)]) == 0
    out = capsys.readouterr().out
    assert "constant velocity ADE = 0.000 m" in out and "n/a (baseline error 0)" in out


# --- formats -------------------------------------------------------------------------


def format_records() -> list[tuple[str, int, object]]:
    """A map, clock, and walkers in two tracker namespaces with the same ids (1-3 each)."""
    grid = np.zeros((60, 80), dtype=bool)
    grid[40:42, 10:70] = True
    occupancy = OccupancyMap(grid, 0.1, np.array([-1.0, -1.0]), "map")
    records: list[tuple[str, int, object]] = [(MAP_TOPIC, T0, occupancy_grid_message(occupancy, T0))]
    rng = np.random.default_rng(5)
    start, vel = rng.uniform(0, 5, (2, 3, 2)), rng.normal(0, 0.5, (2, 3, 2))
    for k in range(30):
        stamp = T0 + k * STEP
        records.append((CLOCK_TOPIC, stamp, clock_message(stamp)))
        for n, ns in enumerate(("front", "rear")):
            pos = start[n] + k * 0.4 * vel[n]
            seen = rng.random(3) > 0.2
            logged = stamp + n * 5_000_000  # two trackers' messages, never at the same time (order kept in every format)
            records.append((TRACKS_TOPIC, logged, track_markers_message(np.arange(1, 4)[seen], pos[seen], "map", stamp, ns)))
            records.append((TRACKS_GT_TOPIC, logged, track_markers_message(np.arange(1, 4), pos, "map", stamp, ns)))
    return records


@pytest.fixture(scope="module")
def format_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("formats")
    records = format_records()
    paths = {"mcap": root / "mcap", "sqlite3": root / "sqlite3", "ros1": root / "walkers.bag"}
    for storage, path in paths.items():
        write_messages(path, records, storage=storage)
    return paths


def test_sqlite3_and_ros1_bags_give_the_mcap_figures(format_bags: dict[str, Path], small_checkpoint: Path) -> None:
    """The same messages as a rosbag2 MCAP bag, a rosbag2 sqlite3 bag and a ROS 1 .bag: the same replay figures
    and predictions (catches a format read through a different path, ROS 1 headers or maps decoded wrongly)."""
    assert (format_bags["sqlite3"] / "sqlite3.db3").is_file() or list(format_bags["sqlite3"].glob("*.db3"))
    config = ServiceConfig(model_path=str(small_checkpoint))
    results = {name: replay(path, config) for name, path in format_bags.items()}
    base = results["mcap"]
    assert base.tally.n > 0 and base.grid is not None
    for name in ("sqlite3", "ros1"):
        r = results[name]
        assert r.figures() == base.figures(), name
        assert len(r.ticks) == len(base.ticks)
        for a, b in zip(r.ticks, base.ticks):
            assert a.keys == b.keys
            np.testing.assert_array_equal(a.paths, b.paths)
        np.testing.assert_array_equal(r.grid.occupied, base.grid.occupied)


def test_two_trackers_with_the_same_ids_are_all_scored(format_bags: dict[str, Path], small_checkpoint: Path) -> None:
    """Namespaces front and rear, ids 1-3 each: six people predicted and scored, each against its own ground truth
    (catches scoring by bare id, which would mix the two trackers' people)."""
    result = replay(format_bags["mcap"], ServiceConfig(model_path=str(small_checkpoint)))
    keys = {k for t in result.ticks for k in t.keys}
    assert keys == {(ns, i) for ns in ("front", "rear") for i in (1, 2, 3)}
    truth = result.ground_truth
    assert truth is not None and set(truth.tracks) == keys
    front, rear = truth.tracks[("front", 1)][1], truth.tracks[("rear", 1)][1]
    assert np.abs(front - rear).max() > 1.0  # the same id is two different people
    complete = 0
    for t in result.ticks:
        future = truth.future(t.keys, t.stamp_ns)
        complete += int(np.isfinite(future).all(axis=(0, 2)).sum())
        for p, key in enumerate(t.keys):  # each key's future is its own tracker's person
            stamps, pos = truth.tracks[key]
            j = np.searchsorted(stamps, t.stamp_ns + STEP)
            if np.isfinite(future[0, p]).all():
                np.testing.assert_array_equal(future[0, p], pos[j])
    assert result.tally.n == complete > 0


def test_convert_errors_are_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """stgnit-convert on a wrong --data-root, an unknown scene or recording, bad step ranges, malformed STCrowd
    JSON: exit 2 and one line naming the problem (catches SystemExit's exit 1 without the
    prefix, and tracebacks)."""
    from stgnit_ros.bags import convert

    (tmp_path / "st" / "anno").mkdir(parents=True)
    (tmp_path / "st" / "anno" / "1.json").write_text("{broken")
    (tmp_path / "afile").write_text("x")
    cases = {
        "data root": (["eth-ucy", "eth", "--data-root", str(tmp_path / "nowhere"), "--out", str(tmp_path / "a")], "is --data-root right?"),
        "scene": (["eth-ucy", "atlantis", "--data-root", str(tmp_path), "--out", str(tmp_path / "b")], "unknown scene"),
        "recording": (["eth-ucy", "eth", "--recording", "crowds_zara01", "--data-root", str(tmp_path), "--out", str(tmp_path / "c")],
                      "is not part of scene"),
        "json": (["stcrowd", str(tmp_path / "st"), "--sequence", "1", "--out", str(tmp_path / "d")], "not valid JSON"),
        "sequence": (["stcrowd", str(tmp_path / "st"), "--sequence", "4", "--out", str(tmp_path / "e")], "no annotation file"),
    }
    for name, (args, phrase) in cases.items():
        assert convert.main(args) == 2, name
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("stgnit-convert: error:") and phrase in err[0], (name, err)


# --- trackers at rates that do not divide the 0.4 s grid ------------------------------------


def rate_records(rate_hz: float, jitter_s: float, seed: int = 0, duration_s: float = 16.0) -> list[tuple[str, int, object]]:
    """Two people walking straight parallel lines, detected at ``rate_hz`` with uniform stamp jitter (positions true at
    the stamps); /tracks_gt on the 0.4 s grid."""
    rng = np.random.default_rng(seed)
    start, vel = np.array([[0.0, 0.0], [1.0, 2.0]]), np.array([[1.2, 0.1], [1.1, -0.05]])
    records: list[tuple[int, int, str, object]] = []
    for k, t in enumerate(np.arange(0.0, duration_s, 1.0 / rate_hz)):
        t = t + (rng.uniform(-jitter_s, jitter_s) if k else 0.0)  # the first on the grid: it places the ticks
        stamp = T0 + round(t * 1e9)
        records.append((stamp, 1, TRACKS_TOPIC, track_markers_message(np.array([1, 2]), start + vel * t, "map", stamp)))
    for k in range(int(duration_s / 0.4) + 1):
        stamp = T0 + k * STEP
        records.append((stamp, 2, TRACKS_GT_TOPIC, track_markers_message(np.array([1, 2]), start + vel * k * 0.4, "map", stamp)))
    records.sort(key=lambda r: (r[0], r[1]))
    return [(topic, t, m) for t, _, topic, m in records]


def test_trackers_at_7_and_13_hz_predict_as_at_10_hz(tmp_path: Path) -> None:
    """Straight walkers from a tracker at 7 and 13 Hz with +-20 ms stamp jitter, the shipped model: constant velocity
    on the node's histories is within 0.02 m of exact and the first path's error is the 10 Hz one to 0.05 m; the
    'latest in the step' rule, kept as an option, is measurably off at 7 Hz (catches histories irregular in time:
    0.33 m CV error at 7 Hz with the old rule)."""
    figures = {}
    for rate in (7.0, 10.0, 13.0):
        write_messages(tmp_path / f"r{rate:g}", rate_records(rate, 0.02, seed=int(rate)))
        figures[rate] = replay(tmp_path / f"r{rate:g}", ServiceConfig()).figures()
    ref = figures[10.0]
    assert ref["n"] > 50 and ref["cv"]["ade"] < 0.02
    for rate in (7.0, 13.0):
        assert figures[rate]["n"] == ref["n"]
        assert figures[rate]["cv"]["ade"] < 0.02, rate
        assert abs(figures[rate]["ade1"] - ref["ade1"]) < 0.05, rate
    latest = replay(tmp_path / "r7", ServiceConfig(history_sampling="latest")).figures()
    assert latest["cv"]["ade"] > 0.1


def test_a_pose_array_tracker_replays_as_its_marker_array(tmp_path: Path, small_checkpoint: Path) -> None:
    """The node's PoseArray input (pose i = track i) in a bag: the same predictions as the same people sent as
    MarkerArray markers with the PoseArray's keys, and scored against /tracks_gt under those keys (catches the replay
    ignoring the node's second tracker input)."""
    from stgnit_ros.ros.inputs import POSE_ARRAY_NAMESPACE, pose_array_message

    rng = np.random.default_rng(9)
    start, vel = rng.uniform(0, 6, (3, 2)), rng.normal(0, 0.6, (3, 2))
    poses, markers = [], []
    for k in range(24):
        stamp = T0 + k * STEP
        pos = start + k * 0.4 * vel
        seen = np.array([True, True, k < 18])  # the last slot's person leaves the array
        slots = pos[seen]
        truth = (TRACKS_GT_TOPIC, stamp, track_markers_message(np.arange(3), pos, "map", stamp, POSE_ARRAY_NAMESPACE))
        poses += [("/tracks_poses", stamp, pose_array_message(slots, "map", stamp)), truth]
        markers += [(TRACKS_TOPIC, stamp, track_markers_message(np.flatnonzero(seen), pos[seen], "map", stamp, POSE_ARRAY_NAMESPACE)),
                    truth]
    write_messages(tmp_path / "poses", poses)
    write_messages(tmp_path / "markers", markers)
    config = ServiceConfig(model_path=str(small_checkpoint))
    a, b = replay(tmp_path / "poses", config), replay(tmp_path / "markers", config)
    assert a.predictions > 0 and a.figures() == b.figures() and a.tally.n > 0
    for x, y in zip(a.ticks, b.ticks, strict=True):
        assert x.keys == y.keys
        np.testing.assert_array_equal(x.paths, y.paths)
