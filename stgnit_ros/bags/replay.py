"""Run a bag through the predictor node's own callbacks, in bag time (``stgnit-replay``, ``tools/replay.py``).

No DDS and no wall clock: messages are handed to
:class:`~stgnit_ros.ros.callbacks.PredictorCallbacks` in log-time order and the
timer is simulated at ``rate_hz`` in bag time, so a replay is deterministic and
runs as fast as the CPU allows. The first tick is placed ``tick_delay_s`` after
the first ``/tracks`` message, so the steps end at the tracker's stamps when it
runs at 2.5 Hz. A tick runs after every message logged at or before its time.

What the node published is kept (and written to ``out``, an ``.mcap`` file or a
bag directory). When the bag has ``/tracks_gt``, the published predictions are
scored (``bags/scoring.py``); ``bags/report.py`` prints and draws the result.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stgnit_ros.bags.read import Bag, BagError, read_bag
from stgnit_ros.bags.scoring import BASELINES, CVM3_ANGLE_DEG, SCORE_K, GroundTruth, score
from stgnit_ros.bags.tf import feed_tf
from stgnit_ros.bags.topics import (
    MAP_TOPIC,
    MARKER_ARRAY,
    OCCUPANCY_GRID,
    POSE_ARRAY,
    TF_MESSAGE,
    TF_STATIC_TOPIC,
    TF_TOPIC,
    TRACKS_GT_TOPIC,
    TRACKS_TOPIC,
)
from stgnit_ros.bags.write import write_messages
from stgnit_ros.core.metrics import ErrorTally
from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.core.service import LogFn, PredictionService, ServiceConfig, TickResult
from stgnit_ros.core.tf_buffer import TfBuffer
from stgnit_ros.ros.callbacks import DIAGNOSTICS_PERIOD_S, NODE_NAME, PredictorCallbacks
from stgnit_ros.ros.frames import PendingInputs, Tf2Lookup
from stgnit_ros.ros.inputs import POSES_TOPIC, track_update_from_pose_array

PATHS_TOPIC = "/predicted_paths"
POINTS_TOPIC = "/predicted_points"
DIAGNOSTICS_TOPIC = "/diagnostics"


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
