"""``stgnit-replay BAG``: run a bag through the predictor node's own callbacks, in bag time.

No DDS and no wall clock: messages are handed to
:class:`~stgnit_ros.ros.callbacks.PredictorCallbacks` in log-time order and the
timer is simulated at ``rate_hz`` in bag time, so a replay is deterministic and
runs as fast as the CPU allows. The first tick is placed ``tick_delay_s`` after
the first ``/tracks`` message, so the steps end at the tracker's stamps when it
runs at 2.5 Hz. A tick runs after every message logged at or before its time.

What the node published goes to ``--out`` (an ``.mcap`` file or a bag
directory). When the bag has ``/tracks_gt`` (same format as ``/tracks``), the
published predictions are scored per ``../shared/protocol.md``: a prediction is
scored only if all 12 future steps of its track are in ``/tracks_gt``;
minADE_K / minFDE_K with K = min(3, num_modes). The same scored predictions
(same tracks, same ticks, the histories the node gave the model) are also
predicted by constant velocity (CV, one path) and CVM-3 (CV and two paths
turned by +-``cvm3_angle_deg``; its first K paths), so the summary shows what
the model buys on this bag.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from stgnit_ros.bags.io import (
    MAP_TOPIC,
    MARKER_ARRAY,
    OCCUPANCY_GRID,
    POSE_ARRAY,
    TF_MESSAGE,
    TF_STATIC_TOPIC,
    TF_TOPIC,
    TRACKS_GT_TOPIC,
    TRACKS_TOPIC,
    Bag,
    BagError,
    feed_tf,
    read_bag,
    write_messages,
)
from stgnit_ros.config import T_PRED
from stgnit_ros.core.baselines import cvm, cvm_fan, lscv, lscv_fan
from stgnit_ros.core.metrics import ErrorTally, min_ade_fde
from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.core.service import LogFn, PredictionService, ServiceConfig, TickResult, step_ns
from stgnit_ros.core.tf_buffer import TfBuffer
from stgnit_ros.ros.callbacks import DIAGNOSTICS_PERIOD_S, NODE_NAME, PredictorCallbacks
from stgnit_ros.ros.frames import PendingInputs, Tf2Lookup
from stgnit_ros.ros.inputs import POSES_TOPIC, track_update_from_pose_array
from stgnit_ros.ros.messages import track_update_from_markers

PATHS_TOPIC = "/predicted_paths"
POINTS_TOPIC = "/predicted_points"
DIAGNOSTICS_TOPIC = "/diagnostics"
#: minADE_K / minFDE_K are reported for this K (or fewer if fewer modes are published).
SCORE_K = 3
#: CVM-3 fan angle (degrees): the angle fitted on the ETH/UCY training splits of eth, hotel, zara1 and zara2
#: (``docs/results/eth_ucy.md``; univ's split gives 10). ``--cvm3-angle-deg`` changes it.
CVM3_ANGLE_DEG = 16.0
#: The baselines scored beside the model, in summary order.
BASELINES = ("cv", "cvm3", "lscv", "lscv3")


@dataclass
class ReplayResult:
    """What a replay did: every tick's result, the scores, what was published."""

    ticks: list[TickResult]
    tally: ErrorTally
    k: int
    grid: OccupancyMap | None
    ground_truth: GroundTruth | None
    start_ns: int = 0
    published: list[tuple[str, int, Any]] = field(default_factory=list)
    dropped: dict[str, int] = field(default_factory=dict)
    #: ``"cv"`` and ``"cvm3"``: the baselines on exactly the predictions in ``tally``; ``"top1"``: the model's most
    #: likely path alone (ADE_1 / FDE_1) on them.
    baselines: dict[str, ErrorTally] = field(default_factory=dict)
    cvm3_angle_deg: float = CVM3_ANGLE_DEG
    #: How much of the bag was read (messages, seconds, last stamp), and why only part of it ("" = all).
    extent: str = ""
    truncated: str = ""
    #: Transforms taken from ``/tf`` (dynamic) and ``/tf_static``; lookups the buffer could not answer, by reason.
    transforms: dict[str, int] = field(default_factory=dict)
    tf_misses: dict[str, int] = field(default_factory=dict)

    @property
    def predictions(self) -> int:
        return sum(len(t.ids) for t in self.ticks)

    @property
    def predictions_incomplete(self) -> int:
        return sum(int(t.incomplete.sum()) for t in self.ticks)

    @property
    def fallbacks(self) -> int:
        """Fallback paths published (tracks the model did not predict; not scored)."""
        return sum(len(t.fallback_ids) for t in self.ticks)

    def figures(self) -> dict[str, Any]:
        """The ``--json`` figures: the model's, and ``"cv"`` / ``"cvm3"`` on the same scored predictions."""
        top1 = self.baselines.get("top1", ErrorTally())
        out: dict[str, Any] = {"ade": self.tally.ade, "fde": self.tally.fde, "n": self.tally.n, "n_incomplete": self.tally.n_incomplete,
                               "k": self.k, "ade1": top1.ade, "fde1": top1.fde}
        for name in BASELINES:
            t = self.baselines.get(name, ErrorTally())
            out[name] = {"ade": t.ade, "fde": t.fde, "n": t.n, "n_incomplete": t.n_incomplete}
        out["cvm3"]["angle_deg"] = self.cvm3_angle_deg
        return out


class GroundTruth:
    """``/tracks_gt`` per track key: detection stamps (sorted) and positions."""

    def __init__(self, bag: Bag, topic: str = TRACKS_GT_TOPIC) -> None:
        per_key: dict[tuple[str, int], list[tuple[int, float, float]]] = {}
        for m in bag.on(topic):
            update = track_update_from_markers(m.message)
            stamps = np.where(update.stamps_ns == 0, m.log_time_ns, update.stamps_ns)
            for key, stamp, (x, y) in zip(update.keys, stamps.tolist(), update.positions.tolist()):
                per_key.setdefault(key, []).append((stamp, x, y))
        self.tracks: dict[tuple[str, int], tuple[np.ndarray, np.ndarray]] = {}
        for key, rows in per_key.items():
            arr = np.array(sorted(rows, key=lambda r: r[0]))  # stable: the later of equal stamps wins below
            self.tracks[key] = (arr[:, 0].astype(np.int64), arr[:, 1:])

    def future(self, keys: list[tuple[str, int]], t0_end_ns: int) -> np.ndarray:
        """``[T_PRED, P, 2]``: per future step ending at ``t0_end_ns + (j + 1) * 0.4 s``, the latest truth in it (NaN if none)."""
        ends = t0_end_ns + np.arange(1, T_PRED + 1, dtype=np.int64) * step_ns()
        out = np.full((T_PRED, len(keys), 2), np.nan)
        for p, key in enumerate(keys):
            if key not in self.tracks:
                continue
            stamps, positions = self.tracks[key]
            idx = np.searchsorted(stamps, ends, side="right") - 1
            ok = (idx >= 0) & (stamps[np.maximum(idx, 0)] > ends - step_ns())
            out[ok, p] = positions[idx[ok]]
        return out


def score(ticks: list[TickResult], truth: GroundTruth, k: int, cvm3_angle_deg: float = CVM3_ANGLE_DEG) -> dict[str, ErrorTally]:
    """minADE_k / minFDE_k of every model prediction whose 12 future steps are all in the ground truth.

    Returns ``{"model", "top1", "cv", "cvm3"}`` tallies over the same predictions: ``top1`` is the model's first
    (single guess, or most likely) path alone; the baselines predict from the history the node gave the model
    (``TickResult.history`` of the predicted tracks); CV has one path, CVM-3 is scored on its first ``k`` paths.
    """
    tallies = {name: ErrorTally() for name in ("model", "top1", *BASELINES)}
    angle = float(np.deg2rad(cvm3_angle_deg))
    for t in ticks:
        if len(t.ids) == 0:
            continue
        future = truth.future(t.keys, t.stamp_ns)
        complete = np.isfinite(future).all(axis=(0, 2))
        if not complete.any():
            continue
        truth_c, incomplete = future[:, complete], t.incomplete[complete]
        history = t.history[:, t.predicted][:, complete]  # [T_OBS, C, 2], the model's input for these tracks
        shift = np.asarray(t.t0_shift_steps, dtype=np.int64)[t.predicted][complete] if len(t.t0_shift_steps) else None
        baselines = (("cv", lambda h, n: cvm(h, n)), ("cvm3", lambda h, n: cvm_fan(h, angle, n)),
                     ("lscv", lambda h, n: lscv(h, n)), ("lscv3", lambda h, n: lscv_fan(h, angle, n)))
        for name, paths in (("model", t.paths[:, :, complete]), *((n, _from_tick_t0(f, history, shift)) for n, f in baselines)):
            ade, fde = min_ade_fde(paths, truth_c, k=k)
            tallies[name].add(ade, fde, incomplete)
        tallies["top1"].add(*min_ade_fde(t.paths[:, :, complete], truth_c, k=1), incomplete)
    return tallies


def _from_tick_t0(predict: Any, history: np.ndarray, shift: np.ndarray | None) -> np.ndarray:
    """``predict(history [T_OBS, C, 2], t_pred) -> [K, t_pred, C, 2]`` as from the tick's t0.

    A track of a lagging tracker has a history that ends ``shift`` steps before the tick's t0
    (``TickResult.t0_shift_steps``), as the model saw it; its baseline paths are predicted that many steps
    further and the steps already past are dropped, as the node does with the model's paths.
    """
    if shift is None or not shift.any():
        return predict(history, T_PRED)
    long = predict(history, T_PRED + int(shift.max()))  # [K, T_PRED + max shift, C, 2]
    steps = shift[None, :] + np.arange(T_PRED)[:, None]  # [T_PRED, C]
    return np.take_along_axis(long, steps[None, :, :, None], axis=1)


def check_topics(bag: Bag, tracks_topic: str, map_topic: str, tf_topics: tuple[str, ...], poses_topic: str = POSES_TOPIC) -> None:
    """:class:`BagError` (one line naming the bag) unless ``tracks_topic`` (MarkerArray) or ``poses_topic``
    (PoseArray) holds readable messages and every topic read has its type."""
    listed = ", ".join(f"{t} ({ty})" for t, ty in sorted(bag.topics.items())) or "none"
    if not bag.topics:
        raise BagError(f"{bag.path}: empty bag (no topics, no messages)")
    if tracks_topic not in bag.topics and poses_topic not in bag.topics:
        raise BagError(f"{bag.path}: no {tracks_topic} messages; its topics: {listed} (--tracks-topic picks another)")
    expected = {tracks_topic: MARKER_ARRAY, poses_topic: POSE_ARRAY, map_topic: OCCUPANCY_GRID, **{t: TF_MESSAGE for t in tf_topics}}
    for topic, want in expected.items():
        if topic in bag.topics and bag.topics[topic] != want:
            raise BagError(f"{bag.path}: {topic} is {bag.topics[topic]}, expected {want}")
    if not bag.on(tracks_topic) and not bag.on(poses_topic):
        topic = tracks_topic if tracks_topic in bag.topics else poses_topic
        why = f" ({bag.undecodable[topic]} not decodable as {bag.topics[topic]})" if bag.undecodable.get(topic) else ""
        read = f"read {bag.extent()}: " if bag.truncated else ""
        raise BagError(f"{bag.path}: {read}no {topic} messages{why}; its topics: {listed}")


def replay(
    bag_path: Path | str,
    config: ServiceConfig,
    out: Path | str | None = None,
    log: LogFn | None = None,
    tracks_topic: str = TRACKS_TOPIC,
    map_topic: str = MAP_TOPIC,
    cvm3_angle_deg: float = CVM3_ANGLE_DEG,
    tf_topic: str = TF_TOPIC,
    tf_static_topic: str = TF_STATIC_TOPIC,
    poses_topic: str = "/" + POSES_TOPIC,
) -> ReplayResult:
    """Replay ``bag_path`` through the node's callbacks; write the published messages to ``out``.

    Transforms come from the bag's ``tf_topic`` and ``tf_static_topic`` into a :class:`TfBuffer`, fed in log-time
    order as the node's tf listener would be, with the node's policy (``ros/frames.py``): each detection is
    transformed into ``global_frame`` at its own stamp (interpolated, never extrapolated); a tracks message whose
    transform is not there yet waits up to ``TF_WAIT_S`` of bag time for it; a detection without a transform is
    counted (``no_transform``; ``tf_misses`` say why). A cut-off bag is replayed up to its last
    whole message: ticks strictly before it, so they saw what the whole bag's ticks saw.

    Raises:
        BagError: the bag is missing, unreadable or has nothing usable (one line naming it).
    """
    bag = read_bag(bag_path, topics={tracks_topic, poses_topic, map_topic, TRACKS_GT_TOPIC, tf_topic, tf_static_topic})
    check_topics(bag, tracks_topic, map_topic, (tf_topic, tf_static_topic), poses_topic)
    tracks = [m for m in bag.messages if m.topic in (tracks_topic, poses_topic)]
    service = PredictionService.from_config(config, log=log)
    callbacks = PredictorCallbacks(service, NODE_NAME)
    buffer = TfBuffer(tolerance_s=0.0)  # the node's policy (ros/frames.py): at the stamp, never extrapolated
    frames = Tf2Lookup(buffer)
    service.set_frame_lookup(frames)
    pending = PendingInputs()  # a tracks message waits up to TF_WAIT_S (bag time) for the transform at its stamp
    target = config.global_frame
    transforms = {"dynamic": 0, "static": 0}

    def waiting(item: tuple[Any, int]) -> bool:
        update = item[0]
        pairs = {(f, int(st)) for f, st in zip(update.frame_ids, update.stamps_ns) if f != target}
        return any(frames.late(target, f, st) for f, st in pairs)

    def pose_update(msg: Any, now_ns: int) -> Any:
        try:
            return track_update_from_pose_array(msg)
        except Exception as exc:  # noqa: BLE001 - as the node: counted, never raised
            service.reject("internal_error", 1, f"tracks_poses: {exc!r}", now_ns)
            return None

    def release(now_ns: int) -> None:
        for update, receive_ns in pending.release(now_ns, waiting):
            callbacks.on_track_update(update, receive_ns)
    period = config.period_ns
    next_tick = tracks[0].log_time_ns + round(config.tick_delay_s * 1e9)
    next_diag = tracks[0].log_time_ns
    published: list[tuple[str, int, Any]] = []
    ticks: list[TickResult] = []

    def run_timers(until_ns: int) -> None:
        nonlocal next_tick, next_diag
        while min(next_tick, next_diag) <= until_ns:
            if next_tick <= next_diag:
                release(next_tick)  # what waited for a transform long enough goes in before the tick
                out_msgs = callbacks.on_tick(next_tick)
                if out_msgs is not None:
                    ticks.append(out_msgs[0])
                    published.extend([(PATHS_TOPIC, next_tick, out_msgs[1]), (POINTS_TOPIC, next_tick, out_msgs[2])])
                next_tick += period
            else:
                published.append((DIAGNOSTICS_TOPIC, next_diag, callbacks.on_diagnostics(next_diag)))
                next_diag += round(DIAGNOSTICS_PERIOD_S * 1e9)

    for m in bag.messages:
        run_timers(m.log_time_ns - 1)  # ticks strictly before this message; a message at a tick's time comes first
        if m.topic in (tracks_topic, poses_topic):
            update = (callbacks.track_update(m.message, m.log_time_ns) if m.topic == tracks_topic
                      else pose_update(m.message, m.log_time_ns))
            if update is not None:
                pending.push((update, m.log_time_ns), m.log_time_ns)
        elif m.topic == map_topic:
            callbacks.on_map(m.message, m.log_time_ns)
        elif m.topic in (tf_topic, tf_static_topic):
            static = m.topic == tf_static_topic
            transforms["static" if static else "dynamic"] += feed_tf(buffer, m.message, static)
        release(m.log_time_ns)
    # a cut-off bag may have lost messages logged at the last time read (on any topic): its ticks end strictly before
    run_timers(bag.last_ns - 1 if bag.truncated else bag.messages[-1].log_time_ns)
    left = pending.drain()
    for update, receive_ns in left:  # still waiting at the end: ingested, the missing transforms counted
        callbacks.on_track_update(update, receive_ns)
    if buffer.rejected:
        transforms["rejected"] = buffer.rejected
    if pending.waited or pending.expired or left:
        transforms["tracks_waited"], transforms["tracks_wait_expired"] = pending.waited, pending.expired + len(left)
    if out is not None:
        write_messages(out, published, {"source": f"stgnit-replay {Path(bag_path).name}"})
    k = min(SCORE_K, config.num_modes)
    truth = GroundTruth(bag) if bag.on(TRACKS_GT_TOPIC) else None
    tallies = score(ticks, truth, k, cvm3_angle_deg) if truth is not None else {}
    return ReplayResult(ticks, tallies.get("model", ErrorTally()), k, service.map, truth, bag.messages[0].log_time_ns, published,
                        dict(service.dropped), {n: tallies[n] for n in ("top1", *BASELINES) if n in tallies}, cvm3_angle_deg,
                        bag.extent(), bag.truncated, transforms, dict(frames.misses))


def ratio(value: float, baseline: float) -> str:
    """``value / baseline`` as ``"0.93 x"``, or why there is none (a baseline error of 0 or no figure)."""
    if not (np.isfinite(value) and np.isfinite(baseline)):
        return "n/a"
    if abs(baseline) < 1e-9:  # below a nanometre: exact, and a ratio to it says nothing
        return "n/a (baseline error 0)" if abs(value) >= 1e-9 else "1.00 x (both 0)"
    return f"{value / baseline:.2f} x"


def summary(result: ReplayResult, bag_name: str) -> str:
    """A few lines for the terminal."""
    with_obstacles = sum(1 for t in result.ticks if len(t.obstacles))
    map_text = "no map" if result.grid is None else f"map {result.grid.occupied.shape[1]}x{result.grid.occupied.shape[0]} cells"
    lines = []
    if result.truncated:
        lines.append(f"WARNING: {bag_name} is truncated ({result.truncated}); replayed its readable part only")
    lines += [
        f"read {result.extent}" + (f"; transforms: {result.transforms}" if any(result.transforms.values()) else ""),
        f"replayed {bag_name}: {len(result.ticks)} ticks, {result.predictions} predictions "
        f"({result.predictions_incomplete} with incomplete histories) and {result.fallbacks} fallback paths; {map_text}, "
        f"obstacle nodes used at {with_obstacles} ticks",
    ]
    if result.ground_truth is not None:
        t = result.tally
        lines.append(
            f"minADE_{result.k} = {t.ade:.3f} m, minFDE_{result.k} = {t.fde:.3f} m over {t.n} predictions with complete ground truth "
            f"({t.n_incomplete} of them with incomplete histories)"
        )
        cv, fan = result.baselines.get("cv", ErrorTally()), result.baselines.get("cvm3", ErrorTally())
        if t.n:
            lines.append(
                f"same {t.n} predictions: constant velocity ADE = {cv.ade:.3f} m, FDE = {cv.fde:.3f} m; "
                f"CVM-3 (+-{result.cvm3_angle_deg:g} deg) minADE_{result.k} = {fan.ade:.3f} m, minFDE_{result.k} = {fan.fde:.3f} m; "
                f"model / CVM-3 = {ratio(t.ade, fan.ade)} ADE, {ratio(t.fde, fan.fde)} FDE"
            )
            top = result.baselines.get("top1", ErrorTally())
            if any(r.guess_first for r in result.ticks):
                ranking = "first (its single guess)"
            elif any(r.ranked for r in result.ticks):
                ranking = "most likely"
            else:
                ranking = "first (the modes are unranked)"
            lines.append(f"the model's {ranking} path alone: ADE_1 = {top.ade:.3f} m, FDE_1 = {top.fde:.3f} m "
                         f"({ratio(top.ade, cv.ade)} constant velocity's ADE)")
            ls, ls3 = result.baselines.get("lscv", ErrorTally()), result.baselines.get("lscv3", ErrorTally())
            lines.append(f"least-squares line through the last 4 observed steps (LSCV): ADE = {ls.ade:.3f} m, FDE = {ls.fde:.3f} m; "
                         f"LSCV-3 minADE_{result.k} = {ls3.ade:.3f} m; model / LSCV-3 = {ratio(t.ade, ls3.ade)} ADE, "
                         f"first path / LSCV = {ratio(top.ade, ls.ade)} ADE")
    else:
        lines.append("no /tracks_gt in the bag: not scored")
    if result.dropped:
        lines.append(f"dropped input: {result.dropped}")
    if result.tf_misses:
        lines.append(f"transform lookups that missed (detections not used): {result.tf_misses}")
    return "\n".join(lines)


def draw_png(result: ReplayResult, path: Path | str, title: str = "") -> None:
    """The scene at the tick with the most predictions: histories (gaps dashed), predictions, truth, obstacles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tick = max(result.ticks, key=lambda t: (len(t.ids), -t.stamp_ns), default=None)
    fig, ax = plt.subplots(figsize=(8, 8), dpi=110)
    if result.grid is not None:
        g = result.grid
        h, w = g.occupied.shape
        extent = (g.origin[0], g.origin[0] + w * g.resolution, g.origin[1], g.origin[1] + h * g.resolution)
        ax.imshow(np.where(g.occupied, 0.25, 1.0), cmap="gray", vmin=0, vmax=1, origin="lower", extent=extent, interpolation="nearest")
    if tick is not None:
        _draw_tick(ax, tick, result.ground_truth)
        when = (tick.stamp_ns - result.start_ns) / 1e9
        ax.set_title(title or f"{when:.1f} s into the bag: {len(tick.ids)} predicted of {len(tick.scene_ids)} tracks")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _draw_tick(ax: Any, tick: TickResult, truth: GroundTruth | None) -> None:
    hist = tick.history
    labelled: set[str] = set()

    def label(name: str) -> str | None:
        if name in labelled:
            return None
        labelled.add(name)
        return name

    for s in range(hist.shape[1]):
        obs = np.flatnonzero(np.isfinite(hist[:, s]).all(axis=1))
        pts = hist[obs, s]
        colour = "tab:blue" if tick.predicted[s] else "tab:gray"
        for a, b, gap in zip(pts[:-1], pts[1:], np.diff(obs) > 1):
            ax.plot([a[0], b[0]], [a[1], b[1]], ls="--" if gap else "-", color=colour, lw=1.2,
                    label=label("history gap" if gap else "history"))
        ax.plot(pts[:, 0], pts[:, 1], "o", ms=3, color=colour, label=label("observed" if tick.predicted[s] else "waiting (condition)"))
    for k in range(tick.paths.shape[0]):
        for p in range(tick.paths.shape[2]):
            xy = np.concatenate([hist[-1:, tick.predicted][:, p], tick.paths[k, :, p]])
            ax.plot(xy[:, 0], xy[:, 1], color="tab:orange", alpha=0.6**k, lw=1.5, label=label(f"prediction mode {k}"))
    for f in range(tick.fallback_paths.shape[1]):
        xy = tick.fallback_paths[:, f]
        ax.plot(xy[:, 0], xy[:, 1], "--", color="tab:gray", lw=1.2, label=label("fallback (not the model)"))
        ax.plot(xy[-1:, 0], xy[-1:, 1], "x", ms=5, color="tab:gray")  # a stationary one is this cross only
    if truth is not None and len(tick.ids):
        fut = truth.future(tick.keys, tick.stamp_ns)
        for p in range(fut.shape[1]):
            ax.plot(fut[:, p, 0], fut[:, p, 1], ":", color="tab:green", lw=1.2, label=label("ground truth"))
    if len(tick.obstacles):
        ax.plot(tick.obstacles[:, 0], tick.obstacles[:, 1], "s", ms=4, mfc="none", color="tab:red", label="obstacle nodes")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="stgnit-replay", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", type=Path, help="rosbag2 bag directory (MCAP or sqlite3), .mcap file, or ROS 1 .bag")
    parser.add_argument("--out", type=Path, help="write what the node published here (.mcap file or bag directory)")
    parser.add_argument("--json", type=Path, help="write the figures here (JSON: the model's, ade1/fde1, cv, cvm3)")
    parser.add_argument("--png", type=Path, help="draw the busiest tick: histories, gaps, predictions, obstacles")
    parser.add_argument("--params-file", type=Path, help="node parameters (config/predictor.yaml format)")
    parser.add_argument("--model-path", help="checkpoint (overrides the params file)")
    parser.add_argument("--device", help="torch device (overrides the params file)")
    parser.add_argument("--backend", choices=["onnxruntime", "torch"],
                        help="network backend (overrides the params file; default onnxruntime)")
    parser.add_argument("--tracks-topic", default=TRACKS_TOPIC)
    parser.add_argument("--map-topic", default=MAP_TOPIC)
    parser.add_argument("--poses-topic", default="/" + POSES_TOPIC,
                        help="geometry_msgs/PoseArray tracker input (pose i = track i), read beside --tracks-topic")
    parser.add_argument("--tf-topic", default=TF_TOPIC, help="tf2_msgs/TFMessage topic of the dynamic transforms")
    parser.add_argument("--tf-static-topic", default=TF_STATIC_TOPIC, help="tf2_msgs/TFMessage topic of the static transforms")
    parser.add_argument("--cvm3-angle-deg", type=float, default=CVM3_ANGLE_DEG,
                        help=f"fan angle of the CVM-3 baseline (default {CVM3_ANGLE_DEG:g}, fitted on ETH/UCY)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="[%(levelname)s] %(message)s")
    try:
        config = ServiceConfig.from_params_file(args.params_file) if args.params_file else ServiceConfig()
        overrides = {"model_path": args.model_path, "device": args.device, "backend": args.backend}
        config = replace(config, **{k: v for k, v in overrides.items() if v is not None})
        result = replay(args.bag, config, args.out, tracks_topic=args.tracks_topic, map_topic=args.map_topic,
                        cvm3_angle_deg=args.cvm3_angle_deg, tf_topic=args.tf_topic, tf_static_topic=args.tf_static_topic,
                        poses_topic=args.poses_topic)
    except (ValueError, OSError, RuntimeError, KeyError) as exc:  # BagError among them: one line, no traceback
        print(f"stgnit-replay: error: {' '.join(str(exc).split()) or type(exc).__name__}", file=sys.stderr)
        return 2
    if result.truncated:
        print(f"stgnit-replay: warning: {args.bag} is truncated ({result.truncated}); replayed {result.extent}", file=sys.stderr)
    print(summary(result, args.bag.name))
    if args.json:
        args.json.write_text(json.dumps(result.figures()) + "\n")
    if args.png:
        draw_png(result, args.png)
        print(f"wrote {args.png}")
    if args.out:
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
