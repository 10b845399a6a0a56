"""The transform buffer: chains, interpolation, tolerance, counted misses (no tf2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stgnit_ros.core.tf_buffer import TF_TOLERANCE_S, TfBuffer
from stgnit_ros.core.transforms import Transform2D

S = 1_000_000_000


def yaw_q(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def robot_buffer() -> TfBuffer:
    """odom <- base_link turning at 0.5 rad/s while moving, sampled at 10 Hz; base_link <- laser static."""
    buf = TfBuffer()
    for k in range(50):
        t = k * 0.1
        buf.set_transform("odom", "base_link", 100 * S + round(t * S), (t, 0.2 * t * t, 0.0), yaw_q(0.5 * t))
    buf.set_transform("base_link", "laser", 0, (0.3, -0.1, 0.4), yaw_q(math.pi), static=True)
    return buf


def test_chain_composes_the_edges_at_a_sample() -> None:
    """A chain odom <- base_link <- laser equals the two planar transforms composed by hand (catches a wrong
    composition order or inverse, and a static edge not applied)."""
    buf = robot_buffer()
    t = 2.0
    got = buf("odom", "laser", 100 * S + 2 * S)
    expect = Transform2D("odom", "base_link", t, 0.2 * t * t, 0.5 * t).compose(Transform2D("base_link", "laser", 0.3, -0.1, math.pi))
    pts = np.array([[1.0, 2.0], [-3.0, 0.5]])
    np.testing.assert_allclose(got.apply(pts), expect.apply(pts), atol=1e-12)
    back = buf("laser", "odom", 100 * S + 2 * S)  # the other way round: the inverse
    np.testing.assert_allclose(back.apply(got.apply(pts)), pts, atol=1e-12)
    np.testing.assert_allclose(buf("/odom", "/laser", 100 * S + 2 * S).apply(pts), got.apply(pts))  # leading slash


def test_between_samples_interpolates_translation_and_slerps_rotation() -> None:
    """Half-way between two samples: the mean translation and the mean yaw (catches nearest-sample lookups)."""
    buf = robot_buffer()
    got = buf("odom", "base_link", 100 * S + round(1.25 * S))
    a, b = 1.2, 1.3
    assert got.x == pytest.approx(1.25, abs=1e-12)
    assert got.y == pytest.approx(0.1 * (a * a + b * b), abs=1e-12)
    assert got.yaw == pytest.approx(0.5 * 1.25, abs=1e-12)


def test_no_extrapolation_beyond_the_tolerance_and_misses_are_counted() -> None:
    """Just past the last sample (within TF_TOLERANCE_S): the last sample; beyond it, and before the first, unknown
    frames and separate trees: None, each reason counted (catches silent extrapolation or uncounted misses)."""
    buf = robot_buffer()
    last = 100 * S + round(4.9 * S)
    held = buf("odom", "base_link", last + round(0.5 * TF_TOLERANCE_S * S))
    assert held.x == pytest.approx(4.9)
    assert buf("odom", "base_link", last + round(2 * TF_TOLERANCE_S * S)) is None
    assert buf("odom", "laser", 100 * S - round(2 * TF_TOLERANCE_S * S)) is None
    assert buf("odom", "camera", 100 * S) is None
    buf.set_transform("map", "other", 0, (0, 0, 0), (0, 0, 0, 1), static=True)
    assert buf("odom", "other", 100 * S) is None
    assert buf.misses == {"after_last": 1, "before_first": 1, "unknown_frame": 1, "not_connected": 1}
    assert buf.lookup("odom", "laser", last + S).reason == "after_last"


def test_latest_and_replacement_and_rejects() -> None:
    """Stamp 0 is the newest common time; a sample at an existing stamp replaces it; a zero quaternion or a frame
    that is its own parent is refused and counted (catches a stale latest or a NaN transform stored)."""
    buf = robot_buffer()
    latest = buf("odom", "base_link", 0)
    assert latest.x == pytest.approx(4.9)
    buf.set_transform("odom", "base_link", 100 * S, (7.0, 0.0, 0.0), yaw_q(0.0))
    assert buf("odom", "base_link", 100 * S).x == pytest.approx(7.0)
    assert not buf.set_transform("odom", "base_link", 101 * S, (0, 0, 0), (0, 0, 0, 0))
    assert not buf.set_transform("odom", "odom", 101 * S, (0, 0, 0), (0, 0, 0, 1))
    assert not buf.set_transform("odom", "base_link", 101 * S, (math.nan, 0, 0), (0, 0, 0, 1))
    assert buf.rejected == 3


def test_a_tilted_sensor_keeps_the_ground_plane_yaw() -> None:
    """A sensor pitched down 30 degrees and yawed 90: the ground-plane transform keeps the yaw and the x, y offset,
    as the node's tf2 path (Transform2D.from_translation_quaternion) does (catches roll/pitch leaking into yaw)."""
    buf = TfBuffer()
    pitch, yaw = math.radians(30), math.pi / 2
    qp = (0.0, math.sin(pitch / 2), 0.0, math.cos(pitch / 2))
    qy = yaw_q(yaw)
    q = (qy[3] * qp[0] - qy[2] * qp[1], qy[3] * qp[1] + qy[2] * qp[0], qy[2] * qp[3], qy[3] * qp[3])  # yaw after pitch
    buf.set_transform("base_link", "camera", 0, (0.2, 0.1, 1.2), q, static=True)
    got = buf("base_link", "camera", 5 * S)
    assert (got.x, got.y) == pytest.approx((0.2, 0.1))
    assert got.yaw == pytest.approx(yaw)
