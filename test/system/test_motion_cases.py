"""Motion cases a robot meets, each written to its own bag and replayed through ``stgnit-replay`` with the shipped
default model: a walker far from a standing group, runners, tracker jitter, a person standing still, a turn.

Only the person of interest has ground truth (``/tracks_gt``), so the replay's figures are that person's alone.
Each bound is a goal of the network; the cases the shipped weights do not meet are strict xfails with today's
figure (replayed) in the reason (a model that meets one turns its xfail into a failure, to be promoted to a plain test).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stgnit_ros.bags.replay import replay
from stgnit_ros.bags.topics import TrackStep
from stgnit_ros.bags.write import write_bag
from stgnit_ros.core.service import ServiceConfig

STEP_NS = 400_000_000
T_START = 1_000_000_000
N_STEPS = 30
GROUP = np.array([[0.0, 0.0], [0.6, 0.0], [0.3, 0.5]])


def _steps(positions: np.ndarray, ids: np.ndarray) -> list[TrackStep]:
    """``positions [S, N, 2]`` -> one TrackStep per step."""
    return [TrackStep(T_START + k * STEP_NS, ids, positions[k]) for k in range(len(positions))]


def _line(start: np.ndarray, velocity_mps: np.ndarray, n: int = N_STEPS) -> np.ndarray:
    return start + np.arange(n)[:, None] * 0.4 * np.asarray(velocity_mps)


def _replay(tmp_path: Path, name: str, seen: np.ndarray, truth: np.ndarray, focus: int) -> dict:
    """Write the bag (``seen [S, N, 2]`` what the tracker reports, ``truth [S, N, 2]`` the true positions; only track
    ``focus`` gets ground truth) and replay it with the shipped default model; the ``--json`` figures."""
    ids = np.arange(seen.shape[1]) + 1
    path = tmp_path / name
    write_bag(path, "map", _steps(seen, ids), _steps(truth[:, focus : focus + 1], ids[focus : focus + 1]), None,
              {"source": "test_motion_cases", "case": name})
    figures = replay(path, ServiceConfig()).figures()
    assert figures["n"] >= 5  # the person of interest was predicted and scored at several ticks
    return figures


def _far_walker(d: float) -> tuple[np.ndarray, int]:
    walker = _line(np.array([-6.0, d]), [1.2, 0.0])
    return np.concatenate([np.repeat(GROUP[None], N_STEPS, axis=0), walker[:, None]], axis=1), 3


@pytest.mark.parametrize("distance", [3.0, 10.0, 20.0])
def test_walker_far_from_a_standing_group(tmp_path: Path, distance: float) -> None:
    """Three people stand together and a fourth walks straight past at 1.2 m/s: the walker's minADE_3 <= 0.15 m at
    any distance from the group (constant velocity is exact). Catches inputs in absolute scene coordinates, where a
    person far from the centroid is outside what the network has seen."""
    tracks, focus = _far_walker(distance)
    figures = _replay(tmp_path, f"far_{distance:.0f}", tracks, tracks, focus)
    assert figures["cv"]["ade"] < 1e-6
    assert figures["ade"] <= 0.15


@pytest.mark.parametrize("speed", [2.5, 4.0])
def test_runner_is_not_slowed_down(tmp_path: Path, speed: float) -> None:
    """A lone runner on a straight line at 2.5 or 4 m/s: ADE_1 <= 0.25 m (constant velocity is exact). Catches the
    speed-capped agent frame (``model.agent_speed_cap``) lost: the network alone slowed runners down (0.38 / 0.86 m)."""
    track = _line(np.array([2.0, -1.0]), speed * np.array([np.cos(0.5), np.sin(0.5)]))[:, None]
    figures = _replay(tmp_path, f"runner_{speed}", track, track, 0)
    assert figures["ade1"] <= 0.25


def test_jittered_walker_is_smoothed(tmp_path: Path) -> None:
    """A straight walker at 1.2 m/s reported with 5 cm Gaussian jitter: the first path's ADE_1 <= 1.5 x that of a
    least-squares line through its last 4 observed steps (LSCV, on the same predictions). Catches the smoothed
    histories (``smooth_history``) lost: without them 0.56 m, 2.5 x LSCV's 0.22 m."""
    truth = _line(np.array([-3.0, 1.0]), 1.2 * np.array([np.cos(-0.3), np.sin(-0.3)]), 60)[:, None]
    seen = truth + np.random.default_rng(0).normal(0, 0.05, truth.shape)
    figures = _replay(tmp_path, "jitter_walker", seen, truth, 0)
    assert figures["ade1"] <= 1.5 * figures["lscv"]["ade"]


@pytest.mark.xfail(strict=True, reason="shipped weights: ADE_1 0.18 m (0.58 m without smooth_history)")
def test_standing_person_with_jitter_stays(tmp_path: Path) -> None:
    """A person standing still, reported with 5 cm jitter: ADE_1 <= 0.15 m (not predicted to drift away)."""
    truth = np.repeat(np.array([[[1.5, -2.0]]]), 60, axis=0)
    seen = truth + np.random.default_rng(1).normal(0, 0.05, truth.shape)
    figures = _replay(tmp_path, "standing_jitter", seen, truth, 0)
    assert figures["ade1"] <= 0.15


@pytest.mark.xfail(strict=True, reason="shipped weights: ADE_1 1.35 m, 0.99 x constant velocity's")
def test_turn_is_continued(tmp_path: Path) -> None:
    """A walker on a 5 m circle at 1.2 m/s: ADE_1 <= 0.5 x constant velocity's (the history shows the curvature)."""
    ang = 1.2 * 0.4 / 5.0 * np.arange(60)
    truth = (5.0 * np.stack([np.cos(ang), np.sin(ang)], axis=-1))[:, None]
    figures = _replay(tmp_path, "circle", truth, truth, 0)
    assert figures["ade1"] <= 0.5 * figures["cv"]["ade"]
