"""TrackBuffers.history: detections put on the grid's instants, for trackers at any rate."""

from __future__ import annotations

import numpy as np
import pytest

from stgnit_ros.config import T_OBS
from stgnit_ros.core.tracks import TrackBuffers

STEP = 400_000_000
T_START = 1_000 * 10**9


def feed(rate_hz: float, jitter_s: float, t_end_s: float, speeds: np.ndarray, seed: int = 0, phase_s: float = 0.0,
         until_ns: int | None = None) -> TrackBuffers:
    """Straight walkers ``p_i(t) = (speed_i t, 0.5 i)`` detected at ``rate_hz`` with uniform stamp jitter; the
    positions are the true ones at the (jittered) stamps. Detections after ``until_ns`` are not yet received."""
    rng = np.random.default_rng(seed)
    buf = TrackBuffers(len(speeds))
    slots = buf.create([("people", i) for i in range(len(speeds))])
    times = np.arange(phase_s, t_end_s, 1.0 / rate_hz)
    for t in times:
        stamp_s = t + rng.uniform(-jitter_s, jitter_s, len(speeds))
        stamps = T_START + np.round(stamp_s * 1e9).astype(np.int64)
        keep = stamps <= (until_ns if until_ns is not None else np.iinfo(np.int64).max)
        pos = np.stack([speeds * stamp_s, 0.5 * np.arange(len(speeds))], axis=1)
        buf.observe(slots[keep], stamps[keep], pos[keep])
    return buf


def truth(t0_end_ns: int, speeds: np.ndarray) -> np.ndarray:
    """``[T_OBS, N, 2]`` the walkers at the grid instants."""
    t = (t0_end_ns - T_START - (T_OBS - 1 - np.arange(T_OBS)) * STEP) / 1e9
    return np.stack([speeds[None, :] * t[:, None], np.broadcast_to(0.5 * np.arange(len(speeds)), (T_OBS, len(speeds)))], axis=-1)


@pytest.mark.parametrize(("rate_hz", "lag_s"), [(7.0, 0.0), (7.0, 0.1), (13.0, 0.0), (13.0, 0.1), (30.0, 0.0), (30.0, 0.1),
                                             (2.5, 0.1)])
def test_any_rate_with_jitter_gives_the_10_hz_history(rate_hz: float, lag_s: float) -> None:
    """A straight walker at 7, 13 and 30 Hz (and 2.5 Hz off the grid) with +-20 ms stamp jitter: the same history
    as at 10 Hz, to 1 cm, at ticks where detections after t0 have arrived (lag 0.1 s, the default tick delay) or
    not (lag 0: the t0 position is extrapolated).

    Catches the 'latest detection in the step' rule (up to 0.14 s early at 7 Hz: 0.19 m at 1.3 m/s) and an
    interpolation that leaves t0 a gap when nothing after it has arrived."""
    speeds = np.array([1.3, 0.8, -1.1])
    for t0 in (T_START + 6_000_000_000, T_START + 7_200_000_000, T_START + 9_600_000_000):
        until = t0 + round(lag_s * 1e9)
        ref = feed(10.0, 0.02, 12.0, speeds, seed=1, until_ns=until).history(np.arange(3), t0, STEP)
        got = feed(rate_hz, 0.02, 12.0, speeds, seed=2, phase_s=0.013, until_ns=until).history(np.arange(3), t0, STEP)
        assert np.isfinite(got).all() and np.isfinite(ref).all()
        np.testing.assert_allclose(got, ref, atol=0.01)
        np.testing.assert_allclose(got, truth(t0, speeds), atol=1e-6)  # straight lines: exact, in fact


def test_a_tracker_on_the_grid_gets_the_latest_rule_exactly() -> None:
    """2.5 Hz stamped on the grid, with missed detections: interpolation gives exactly the 'latest' histories,
    gaps where a step has no detection (catches interpolating across an occlusion, which changes the model's
    input on the bundled bags)."""
    rng = np.random.default_rng(4)
    buf = TrackBuffers(5)
    slots = buf.create([("p", i) for i in range(5)])
    for k in range(40):
        seen = rng.random(5) > 0.3
        buf.observe(slots[seen], np.full(seen.sum(), T_START + k * STEP), rng.normal(0, 3, (seen.sum(), 2)))
    for k in (8, 17, 39, 45):
        t0 = T_START + k * STEP
        a, b = buf.history(slots, t0, STEP), buf.history(slots, t0, STEP, sampling="latest")
        np.testing.assert_array_equal(a, b)
    assert np.isnan(buf.history(slots, T_START + 20 * STEP, STEP)).any()


def test_a_long_gap_stays_a_gap_and_tracks_do_not_mix() -> None:
    """A 10 Hz walker unseen for 1.4 s: the instants inside the gap are NaN, those within the tolerance of a
    detection are not; many tracks at once give each track's own history (catches a search that runs into the
    neighbouring track's detections)."""
    speeds = np.array([1.0, -0.5, 0.3, 2.0])
    buf = TrackBuffers(4)
    slots = buf.create([("p", i) for i in range(4)])
    for t in np.arange(0, 8, 0.1):
        stamp = T_START + round(t * 1e9)
        who = np.arange(4)
        if 2.95 < t < 4.25:
            who = who[who != 1]  # track 1 seen at 2.9 s, then at 4.3 s
        buf.observe(slots[who], np.full(len(who), stamp), np.stack([speeds[who] * t, 0.5 * who], axis=1))
    t0 = T_START + 6_000_000_000  # instants 3.2, 3.6, 4.0, ... 6.0 s
    hist = buf.history(slots, t0, STEP)
    assert np.isnan(hist[:3, 1]).all() and np.isfinite(hist[3:, 1]).all()  # 3.2 / 3.6 / 4.0 s are more than 0.2 s from a detection
    for i in range(4):
        alone = buf.history(slots[i : i + 1], t0, STEP)[:, 0]
        np.testing.assert_array_equal(alone, hist[:, i])
    np.testing.assert_allclose(hist[:, [0, 2, 3]], truth(t0, speeds)[:, [0, 2, 3]], atol=1e-9)


def test_latest_rule_is_kept_as_an_option() -> None:
    """sampling='latest' takes the latest detection in each step as it is (independently written here); an
    unknown rule is refused (catches the option silently meaning interpolation)."""
    speeds = np.array([1.3])
    buf = feed(7.0, 0.0, 10.0, speeds, phase_s=0.013)
    t0 = T_START + 8_000_000_000
    got = buf.history(np.arange(1), t0, STEP, sampling="latest")[:, 0, 0]
    times = np.arange(0.013, 10.0, 1 / 7.0)
    expect = []
    for j in range(T_OBS):
        end = (t0 - T_START) / 1e9 - (T_OBS - 1 - j) * 0.4
        inside = times[(times <= end + 1e-12) & (times > end - 0.4 + 1e-12)]
        expect.append(1.3 * inside.max())
    np.testing.assert_allclose(got, expect, atol=1e-6)
    with pytest.raises(ValueError, match="not one of"):
        buf.history(np.arange(1), t0, STEP, sampling="nearest")
