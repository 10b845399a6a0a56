"""ETH/UCY recordings: reading, the 0.4 s grid, windows, conditions, splits, maps.

Files are in the Social-GAN text format ``<frame_id> <ped_id> <x> <y>``; one
grid step is 10 frame ids (see ``../shared/data/README.md``). Conditions
``f``, ``p`` and ``p-c`` follow ``docs/conditions.md``.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stgnit_ros.config import MIN_OBSERVED, T_OBS, T_PRED
from stgnit_ros.core.history import complete_condition, observed_mask, prediction_condition
from stgnit_ros.core.obstacles import OccupancyMap

FRAMES_PER_STEP = 10

#: Test scene -> recordings (file stems) it consists of.
SCENES: dict[str, list[str]] = {
    "eth": ["biwi_eth"],
    "hotel": ["biwi_hotel"],
    "univ": ["students001", "students003"],
    "zara1": ["crowds_zara01"],
    "zara2": ["crowds_zara02"],
}
RECORDINGS = [
    "biwi_eth",
    "biwi_hotel",
    "crowds_zara01",
    "crowds_zara02",
    "crowds_zara03",
    "students001",
    "students003",
    "uni_examples",
]
#: Recording -> EWAP map folder (only eth and hotel have obstacle maps).
MAP_OF_RECORDING = {"biwi_eth": "eth", "biwi_hotel": "hotel"}
CONDITIONS = ("f", "p", "p-c")


def default_data_root() -> Path:
    """``../shared/data`` relative to the project root (the repository checkout)."""
    return Path(__file__).resolve().parents[2].parent / "shared" / "data"


@dataclass
class Recording:
    """One recording on the regular grid.

    Attributes:
        name: file stem used by the ``p-c`` rule (e.g. ``biwi_eth``).
        positions: ``[S, P, 2]`` world positions per step and pedestrian, NaN = unobserved.
        ped_ids: ``[P]`` pedestrian ids.
        frame0: frame id of step 0.
        removed: ``[S, P]`` bool, observations the ``p-c`` rule removes from histories.
        grid: the obstacle map, or None.
    """

    name: str
    positions: np.ndarray
    ped_ids: np.ndarray
    frame0: int
    removed: np.ndarray
    grid: OccupancyMap | None = None


def pc_removed(name: str, frame_id: int, ped_id: int) -> bool:
    """The protocol's deterministic ``p-c`` removal rule for one row."""
    digest = hashlib.sha256(f"{name}:{int(frame_id)}:{int(ped_id)}".encode()).hexdigest()
    return int(digest[:8], 16) % 100 < 10


def read_recording(path: Path | str, name: str | None = None, grid: OccupancyMap | None = None) -> Recording:
    """Read one Social-GAN format file onto the 0.4 s grid."""
    path = Path(path)
    name = name or path.stem
    rows = np.loadtxt(path, ndmin=2)
    if rows.shape[1] < 4:
        raise ValueError(f"{path}: expected 4 columns, got {rows.shape[1]}")
    frames = rows[:, 0].astype(np.int64)
    peds = rows[:, 1].astype(np.int64)
    frame0 = int(frames.min())
    offset = frames - frame0
    if np.any(offset % FRAMES_PER_STEP):
        raise ValueError(f"{path}: frame ids are not on a {FRAMES_PER_STEP}-frame grid")
    steps = offset // FRAMES_PER_STEP
    ped_ids, col = np.unique(peds, return_inverse=True)
    n_steps = int(steps.max()) + 1
    positions = np.full((n_steps, len(ped_ids), 2), np.nan)
    positions[steps, col] = rows[:, 2:4]
    removed = np.zeros((n_steps, len(ped_ids)), dtype=bool)
    flags = np.fromiter((pc_removed(name, f, p) for f, p in zip(frames, peds)), dtype=bool, count=len(frames))
    removed[steps, col] = flags
    return Recording(name, positions, ped_ids, frame0, removed, grid)


@dataclass
class Window:
    """One sample: ``T_obs`` history + ``T_pred`` future steps of the nodes present.

    Attributes:
        history: ``[T_obs, N, 2]`` as the model sees it (NaN gaps).
        future: ``[T_pred, N, 2]`` ground truth (NaN where unobserved).
        predict: ``[N]`` bool, met the condition's history rule.
        scored: ``[N]`` bool, predicted and with a complete future.
        ped_ids: ``[N]``; start: first step; grid: map or None.
    """

    history: np.ndarray
    future: np.ndarray
    predict: np.ndarray
    scored: np.ndarray
    ped_ids: np.ndarray
    start: int
    recording: str
    grid: OccupancyMap | None = None


def windows(
    rec: Recording,
    condition: str,
    t_obs: int = T_OBS,
    t_pred: int = T_PRED,
    require_scored: bool = True,
    min_observed: int = MIN_OBSERVED,
) -> list[Window]:
    """All stride-1 windows of a recording under a condition (``f``, ``p``, ``p-c``).

    ``f``: only pedestrians observed at every history step take part (as
    predicted nodes and as neighbours). ``p``: every pedestrian seen at least once
    in the history is a node; those observed at t0 and at ``min_observed``+ steps
    are predicted. ``p-c``: as ``p`` after the protocol's removal of 10 % of the
    recording's observations from histories (never from futures).
    """
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}; expected one of {CONDITIONS}")
    seq = t_obs + t_pred
    degraded = rec.positions
    if condition == "p-c":
        degraded = rec.positions.copy()
        degraded[rec.removed] = np.nan
    out = []
    for s in range(rec.positions.shape[0] - seq + 1):
        hist_all = degraded[s : s + t_obs]
        present = observed_mask(hist_all).any(axis=0)
        if condition == "f":
            present &= complete_condition(hist_all)
        if not present.any():
            continue
        hist = hist_all[:, present]
        fut = rec.positions[s + t_obs : s + seq, present]
        pred = complete_condition(hist) if condition == "f" else prediction_condition(hist, min_observed)
        scored = pred & observed_mask(fut).all(axis=0)
        if require_scored and not scored.any():
            continue
        out.append(Window(hist, fut, pred, scored, rec.ped_ids[present], s, rec.name, rec.grid))
    return out


def load_map(data_root: Path | str, map_name: str, positions: np.ndarray, resolution: float = 0.1, margin: float = 2.0) -> OccupancyMap:
    """Rasterise an EWAP obstacle map (``map.png`` + ``H.txt``) into an :class:`OccupancyMap`.

    Obstacle pixels (> 128) are projected to the world with
    ``[X, Y, W] = H @ [row, col, 1]``; the grid covers the recording's bounding box
    (``positions`` ``[..., 2]``) plus ``margin`` metres, cells with an obstacle pixel
    are occupied.
    """
    from PIL import Image

    folder = Path(data_root) / "eth_ucy" / "maps" / map_name
    img = np.asarray(Image.open(folder / "map.png").convert("L"))
    homography = np.loadtxt(folder / "H.txt")
    rows, cols = np.nonzero(img > 128)
    pix = np.stack([rows, cols, np.ones_like(rows)], axis=0).astype(np.float64)
    world = homography @ pix
    world = (world[:2] / world[2]).T
    pts = positions.reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(axis=1)]
    lo = pts.min(axis=0) - margin
    hi = pts.max(axis=0) + margin
    shape = np.ceil((hi - lo) / resolution).astype(int)
    occupied = np.zeros((shape[1], shape[0]), dtype=bool)
    idx = np.floor((world - lo) / resolution).astype(int)
    ok = (idx >= 0).all(axis=1) & (idx[:, 0] < shape[0]) & (idx[:, 1] < shape[1])
    occupied[idx[ok, 1], idx[ok, 0]] = True
    return OccupancyMap(occupied, resolution, lo, frame_id="world")


def _with_map(rec: Recording, data_root: Path, base: str) -> Recording:
    map_name = MAP_OF_RECORDING.get(base)
    if map_name is not None:
        rec.grid = load_map(data_root, map_name, rec.positions)
    return rec


def load_test_recordings(data_root: Path | str, scene: str) -> list[Recording]:
    """The whole recordings (``all_data/``) of a test scene, with maps where they exist."""
    data_root = Path(data_root)
    return [_with_map(read_recording(data_root / "eth_ucy" / "all_data" / f"{name}.txt", name), data_root, name) for name in SCENES[scene]]


def load_split(data_root: Path | str, test_scene: str | None, part: str) -> list[Recording]:
    """Training (``part='train'``) or validation (``'val'``) recordings.

    Leave-one-scene-out: every recording except the test scene's; ``test_scene``
    None uses all recordings (the node's default model).
    """
    if part not in ("train", "val"):
        raise ValueError(f"part must be 'train' or 'val', got {part!r}")
    data_root = Path(data_root)
    excluded = set(SCENES[test_scene]) if test_scene else set()
    recs = []
    for name in RECORDINGS:
        if name in excluded:
            continue
        path = data_root / "eth_ucy" / part / f"{name}_{part}.txt"
        recs.append(_with_map(read_recording(path, f"{name}_{part}"), data_root, name))
    return recs
