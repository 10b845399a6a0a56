import numpy as np

from stgnit_ros.core.history import complete_condition, last_observed, prediction_condition, zero_filled_velocities

nan = np.nan


def _hist(columns: list[list[float]]) -> np.ndarray:
    """[8, N, 2] from per-track x lists (y = 0), NaN = unobserved."""
    x = np.array(columns, dtype=float).T
    return np.stack([x, np.where(np.isnan(x), nan, 0.0)], axis=-1)


def test_condition_needs_t0_and_three_steps():
    h = _hist(
        [
            [0, 1, 2, 3, 4, 5, 6, 7],  # complete
            [nan, nan, nan, nan, nan, 5, 6, 7],  # 3 steps incl. t0: predicted after 1.2 s
            [nan, nan, nan, nan, nan, nan, 6, 7],  # only 2 steps
            [0, 1, 2, 3, 4, 5, 6, nan],  # not observed at t0
            [0, nan, 2, nan, nan, nan, nan, 7],  # 3 steps with gaps
        ]
    )
    assert prediction_condition(h).tolist() == [True, True, False, False, True]
    assert complete_condition(h).tolist() == [True, False, False, False, False]


def test_velocity_zeroing_rule():
    h = _hist([[0, 1, nan, 3, 4, 5, 6, 7]])
    pos, vel, obs = zero_filled_velocities(h)
    assert obs[:, 0].tolist() == [True, True, False, True, True, True, True, True]
    # Unobserved step: position 0; its velocity and the next step's velocity 0; first step has none.
    assert pos[2, 0].tolist() == [0.0, 0.0]
    assert vel[:, 0, 0].tolist() == [0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]


def test_last_observed_is_gap_aware():
    h = _hist([[nan, nan, nan, nan, 1, nan, nan, 4], [nan] * 7 + [2.0]])
    last, vel = last_observed(h)
    assert np.allclose(last[0], [4, 0]) and np.allclose(vel[0], [1, 0])  # (4-1)/3 steps
    assert np.allclose(last[1], [2, 0]) and np.allclose(vel[1], [0, 0])
