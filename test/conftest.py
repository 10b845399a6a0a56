"""Shared fixtures: the real data root (skips when absent) and small synthetic scenes."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch

torch.set_num_threads(1)

REPO = Path(__file__).resolve().parents[1]


def shared_data_root() -> Path:
    return Path(os.environ.get("STGNIT_DATA_ROOT", REPO.parent / "shared" / "data"))


@pytest.fixture
def data_root() -> Path:
    root = shared_data_root()
    if not (root / "eth_ucy" / "all_data").exists():
        pytest.skip(f"ETH/UCY data not found under {root} (set STGNIT_DATA_ROOT or provide ../shared/data)")
    return root


def walking_scene(n: int, seed: int = 0, gap_prob: float = 0.0, t_obs: int = 8, t_pred: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Synthetic straight-ish walkers: ``([t_obs, n, 2] history with NaN gaps, [t_pred, n, 2] future)``."""
    rng = np.random.default_rng(seed)
    start = rng.uniform(-5, 5, (n, 2))
    vel = rng.normal(0, 0.5, (n, 2))
    steps = np.arange(t_obs + t_pred)[:, None, None]
    track = start[None] + steps * vel[None] + rng.normal(0, 0.02, (t_obs + t_pred, n, 2))
    hist = track[:t_obs].copy()
    drop = rng.random((t_obs, n)) < gap_prob
    drop[-1] = False
    hist[drop] = np.nan
    return hist, track[t_obs:]
