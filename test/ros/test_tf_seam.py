"""The node's transform path without tf2_ros: ``Tf2Lookup`` over a transform source a test fills (the core
``TfBuffer`` with no tolerance), the hold for a late transform, and the drop of what never gets one, in CI.

Runs with or without tf2_ros importable: the source is injected (``PredictorNode(transform_source=...)``), as a ROS
install's ``tf2_ros.Buffer`` would be behind :class:`~stgnit_ros.ros.frames.Tf2RosSource`.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

from stgnit_ros.core.tf_buffer import TfBuffer
from stgnit_ros.ros.frames import TF_WAIT_S, PendingInputs, Tf2Lookup, tf2_available
from stgnit_ros.ros.messages import track_markers_message
from stgnit_ros.ros.node import PredictorNode
from test.ros.test_node import Harness, model_override, spin_until

S = 1_000_000_000


def yaw_q(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def odom_in_map(buf: TfBuffer, stamp_ns: int, x: float, yaw: float = 0.0) -> None:
    buf.set_transform("map", "odom", stamp_ns, (x, 0.0, 0.0), yaw_q(yaw))


# --- the lookup itself (no DDS) ------------------------------------------------------------------------------------


def test_lookup_is_at_the_detections_stamp() -> None:
    """Between two transforms the lookup interpolates at the stamp (catches a lookup of the latest transform instead:
    x would be 10, not 5)."""
    buf = TfBuffer(tolerance_s=0.0)
    odom_in_map(buf, 1 * S, 0.0)
    odom_in_map(buf, 2 * S, 10.0)
    lookup = Tf2Lookup(buf)
    tf = lookup("map", "odom", 1_500_000_000)
    assert tf is not None and abs(tf.x - 5.0) < 1e-9
    assert lookup("map", "odom", 0).x == 10.0  # stamp 0: the latest
    assert not lookup.misses


def test_no_extrapolation_a_newer_stamp_misses_and_is_late() -> None:
    """A detection 50 ms newer than the newest transform: no transform (the old code used the latest one within
    0.1 s, 0.5 m off at 5 m and 1 rad/s), counted ``after_last``, and ``late`` says it may still come."""
    buf = TfBuffer(tolerance_s=0.0)
    odom_in_map(buf, 1 * S, 0.0, yaw=0.0)
    odom_in_map(buf, 2 * S, 0.0, yaw=1.0)
    lookup = Tf2Lookup(buf)
    stamp = 2 * S + 50_000_000
    assert lookup("map", "odom", stamp) is None
    assert lookup.misses == {"after_last": 1}
    assert lookup.late("map", "odom", stamp)
    odom_in_map(buf, 2 * S + 100_000_000, 0.0, yaw=1.1)  # tf catches up
    tf = lookup("map", "odom", stamp)
    assert tf is not None and abs(tf.yaw - 1.05) < 1e-9 and not lookup.late("map", "odom", stamp)


def test_unknown_frames_and_old_stamps_are_not_waited_for() -> None:
    """Only a stamp newer than the newest transform is worth waiting for: an unknown frame or a stamp before the first
    transform misses at once (catches a hold that would delay every bad frame by the wait)."""
    buf = TfBuffer(tolerance_s=0.0)
    odom_in_map(buf, 1 * S, 0.0)
    odom_in_map(buf, 2 * S, 1.0)
    lookup = Tf2Lookup(buf)
    assert lookup("map", "camera", 2 * S) is None and not lookup.late("map", "camera", 2 * S)
    assert lookup("map", "odom", S // 2) is None and not lookup.late("map", "odom", S // 2)
    assert lookup.misses == {"unknown_frame": 1, "before_first": 1}


def test_pending_inputs_hold_in_order_until_the_transform_or_the_wait_ends() -> None:
    """First in, first out: a late item holds the ones behind it (so stamps stay in order), is released when its
    transform arrives (``waited``) or when its wait ends (``expired``); overflow releases the oldest. Catches a queue
    that reorders, that drops what expired (nobody disappears silently), or that never lets go."""
    late = {"a"}
    pending = PendingInputs(wait_s=0.05, max_held=3)
    pending.push("a", 0)
    pending.push("b", 1_000_000)
    assert pending.release(2_000_000, lambda item: item in late) == [] and len(pending) == 2
    late.clear()  # a's transform arrived
    assert pending.release(3_000_000, lambda item: item in late) == ["a", "b"]
    assert (pending.waited, pending.expired) == (1, 0)
    late.add("c")
    pending.push("c", 10_000_000)
    assert pending.release(59_000_000, lambda item: item in late) == []
    assert pending.release(60_000_000, lambda item: item in late) == ["c"]  # 50 ms later: released, still without
    assert pending.expired == 1
    late.update({"d", "e", "f", "g"})
    for k, item in enumerate("defg"):
        pending.push(item, 100_000_000 + k)
    assert pending.release(100_000_010, lambda item: item in late) == ["d"]  # four held, three allowed
    assert pending.drain() == ["e", "f", "g"] and len(pending) == 0


# --- in the node, over DDS -------------------------------------------------------------------------------------------

pytestmark = pytest.mark.usefixtures("rclpy_context")


def publish_in_odom(harness: Harness, stamp_ns: int, ids: list[int], xy: np.ndarray) -> None:
    harness.tracks_reliable.publish(track_markers_message(np.array(ids), xy, "odom", stamp_ns))


def test_node_waits_for_a_late_transform_and_uses_it_at_the_stamp(small_checkpoint: Path) -> None:
    """Tracks in ``odom`` stamped just after the newest ``map <- odom`` transform are held, not extrapolated; the
    transform then arrives and the detection is stored with the transform at its own stamp. Catches: extrapolating
    the latest transform (the stored x would be 10 + 1, not 15 + 1), dropping instead of waiting, blocking the executor
    (the transform is added from the spin loop, so a blocking wait would never see it)."""
    buf = TfBuffer(tolerance_s=0.0)
    predictor = PredictorNode(transform_source=buf, parameter_overrides=model_override(small_checkpoint))
    harness = Harness(predictor)
    try:
        assert spin_until(harness.executor, lambda: harness.tracks_reliable.get_subscription_count() == 1, 10.0)
        now = predictor.get_clock().now().nanoseconds
        odom_in_map(buf, now - S, 0.0)
        odom_in_map(buf, now, 10.0)  # odom moves 10 m/s along x in map
        stamp = now + 200_000_000
        publish_in_odom(harness, stamp, [7], np.array([[1.0, 0.0]]))
        assert spin_until(harness.executor, lambda: len(predictor.inputs.pending) == 1, 5.0)
        assert predictor.service.buffers.find([("people", 7)])[0] < 0  # held, not stored
        odom_in_map(buf, now + 400_000_000, 14.0)  # tf catches up: at the detection's stamp odom is at x = 12
        assert spin_until(harness.executor, lambda: len(predictor.inputs.pending) == 0, 2.0)
        assert predictor.inputs.pending.waited == 1 and predictor.inputs.pending.expired == 0
        slot = int(predictor.service.buffers.find([("people", 7)])[0])
        assert slot >= 0 and "no_transform" not in predictor.service.dropped
        np.testing.assert_allclose(predictor.service.buffers.last_position[slot], [13.0, 0.0], atol=1e-6)
    finally:
        harness.close()


def test_node_drops_and_counts_what_never_gets_a_transform(small_checkpoint: Path) -> None:
    """No transform at the stamp within ``TF_WAIT_S``: the message is released (not held for ever, not lost silently)
    and the service drops and counts it (``no_transform``), as a ROS install's tf2 reports a missing transform.
    Catches a hold without an end and a drop without a count; shown in /diagnostics' ``transforms``."""
    buf = TfBuffer(tolerance_s=0.0)
    predictor = PredictorNode(transform_source=buf, parameter_overrides=model_override(small_checkpoint))
    harness = Harness(predictor)
    try:
        assert spin_until(harness.executor, lambda: harness.tracks_reliable.get_subscription_count() == 1, 10.0)
        now = predictor.get_clock().now().nanoseconds
        odom_in_map(buf, now - S, 0.0)
        publish_in_odom(harness, now, [3, 4], np.array([[1.0, 0.0], [2.0, 0.0]]))
        start = time.monotonic()
        assert spin_until(harness.executor, lambda: predictor.service.dropped.get("no_transform", 0) == 2, 5.0)
        assert time.monotonic() - start >= TF_WAIT_S * 0.9  # it did wait first
        assert predictor.inputs.pending.expired == 1 and len(predictor.inputs.pending) == 0
        assert predictor.frame_lookup.misses["after_last"] >= 1  # one lookup per (frame, stamp) of the message
        n = len(harness.diagnostics)
        assert spin_until(harness.executor, lambda: len(harness.diagnostics) > n, 3.0)
        values = {kv.key: kv.value for kv in harness.diagnostics[-1].status[0].values}
        assert values["frames"] == "TfBuffer" and "1 did not" in values["transforms"]
    finally:
        harness.close()


@pytest.mark.skipif(not tf2_available(), reason="tf2_ros is not importable here (no PyPI wheel): the tf2_ros.Buffer "
                    "behind the same seam exists only on a ROS install")
def test_the_tf2_buffer_is_created_with_the_node(small_checkpoint: Path) -> None:
    """On a ROS install: the lookup reads a ``tf2_ros.Buffer`` made with the node, so it runs on the node's clock
    (sim time) and tf2 clears it when that clock jumps back (a looping bag). Catches ``tf2_ros.Buffer()`` without a
    node (wall clock: never cleared)."""
    predictor = PredictorNode(parameter_overrides=model_override(small_checkpoint))
    try:
        buffer = predictor.frame_lookup.source.buffer
        assert buffer.node is predictor and buffer.clock is predictor.get_clock()
    finally:
        predictor.destroy_node()
