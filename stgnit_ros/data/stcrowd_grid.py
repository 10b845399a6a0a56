"""The occupancy grid of an STCrowd sequence, built from its LiDAR ``.bin`` frames.

The grid stacks the sequence's frames (the rig is static): the ground is the
lowest dense height level, points in a height band above it are kept, points
inside any annotated box are removed, and a cell is occupied when it is hit in
at least ``min_hit_share`` of the frames that have a ``.bin``.
:func:`load_sequence` reads a whole sequence: its annotation
(:mod:`stgnit_ros.data.stcrowd`) and its grid.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.data.stcrowd import SITTING_HEIGHT, StcrowdFormatError, StcrowdSequence, read_annotation

#: Bytes of one LiDAR point (4 float32).
POINT_BYTES = 16


def resolve_frame(root: Path | str, sequence: int, frame_name: str) -> Path | None:
    """The ``.bin`` file of a frame, or None if it does not exist.

    ``frame_name``'s last path parts are relative to the dataset root; tried in
    order: ``root/<last 3 parts>`` (``pcd/N/name.bin``), ``root/<last 4 parts>``,
    ``root/pcd/N/<file name>``.
    """
    root = Path(root)
    parts = Path(frame_name.replace("\\", "/")).parts
    candidates = [root.joinpath(*parts[-3:]), root.joinpath(*parts[-4:]), root / "pcd" / str(sequence) / parts[-1]] if parts else []
    for cand in candidates:
        if cand.is_file():
            return cand
    return None


def read_points(path: Path | str) -> np.ndarray:
    """``[M, 4]`` float32 (x, y, z, intensity) of one LiDAR ``.bin`` frame."""
    path = Path(path)
    raw = path.read_bytes()
    if len(raw) % POINT_BYTES:
        raise StcrowdFormatError(f"{path}: size {len(raw)} bytes is not a multiple of {POINT_BYTES} (4 float32 per point)")
    return np.frombuffer(raw, dtype="<f4").reshape(-1, 4)


@dataclass
class GridConfig:
    """Occupancy grid from stacked LiDAR frames.

    Attributes:
        resolution: cell size in metres.
        band_low, band_high: kept heights above the ground level (metres).
        min_hit_share: a cell is occupied when hit in at least this share of the frames read.
        box_margin: annotated boxes are grown by this much (metres) before removing their points.
        margin: the grid covers the annotated positions' bounding box plus this margin (metres).
        ground_bin: height histogram bin (metres) for the ground level.
        dense_share: a height bin is "dense" with at least this share of the fullest bin's points.
    """

    resolution: float = 0.1
    band_low: float = 0.2
    band_high: float = 2.0
    min_hit_share: float = 0.5
    box_margin: float = 0.15
    margin: float = 3.0
    ground_bin: float = 0.1
    dense_share: float = 0.2

    def __post_init__(self) -> None:
        if not self.resolution > 0:
            raise ValueError(f"resolution must be > 0, got {self.resolution}")
        if not self.band_high > self.band_low:
            raise ValueError(f"band_high ({self.band_high}) must exceed band_low ({self.band_low})")
        if not 0 < self.min_hit_share <= 1:
            raise ValueError(f"min_hit_share must be in (0, 1], got {self.min_hit_share}")


@dataclass
class GridReport:
    """What the grid was built from."""

    frames_read: int
    frames_missing: list[int]
    ground_z: float | None
    occupied_cells: int

    def as_dict(self) -> dict[str, Any]:
        return {
            "frames_read": self.frames_read,
            "frames_missing_bin": len(self.frames_missing),
            "ground_z": None if self.ground_z is None else round(self.ground_z, 3),
            "occupied_cells": self.occupied_cells,
        }


def points_in_boxes(points: np.ndarray, boxes: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """``[M]`` bool: which points ``[M, >=3]`` lie inside any yawed box ``[B, 7]`` (x, y, z, dx, dy, dz, yaw) grown by ``margin``."""
    inside = np.zeros(len(points), dtype=bool)
    if len(points) == 0 or len(boxes) == 0:
        return inside
    d = points[:, None, :3] - boxes[None, :, :3]  # [M, B, 3]
    c, s = np.cos(boxes[:, 6]), np.sin(boxes[:, 6])
    local_x = c * d[..., 0] + s * d[..., 1]
    local_y = -s * d[..., 0] + c * d[..., 1]
    half = boxes[:, 3:6] / 2 + margin
    ok = (np.abs(local_x) <= half[:, 0]) & (np.abs(local_y) <= half[:, 1]) & (np.abs(d[..., 2]) <= half[:, 2])
    return ok.any(axis=1)


def _grid_extent(seq: StcrowdSequence, margin: float) -> tuple[np.ndarray, np.ndarray]:
    pts = [b[:, :2] for b in seq.boxes if len(b)]
    if not pts:
        raise StcrowdFormatError(f"{seq.path}: frames: no annotated items in any frame, cannot place a grid")
    allp = np.concatenate(pts)
    return allp.min(axis=0) - margin, allp.max(axis=0) + margin


def ground_level(z_histogram: np.ndarray, edges: np.ndarray, dense_share: float) -> float | None:
    """The lowest dense height level.

    The lowest histogram bin holding at least ``dense_share`` of the fullest
    bin's count, refined to the count-weighted mean of its and its two
    neighbours' centres (a level on a bin edge splits between two bins).
    """
    if z_histogram.sum() == 0:
        return None
    dense = np.nonzero(z_histogram >= dense_share * z_histogram.max())[0]
    k = int(dense[0])
    lo, hi = max(k - 1, 0), min(k + 2, len(z_histogram))
    centres = (edges[lo:hi] + edges[lo + 1 : hi + 1]) / 2
    return float((centres * z_histogram[lo:hi]).sum() / z_histogram[lo:hi].sum())


def build_grid(
    root: Path | str, seq: StcrowdSequence, config: GridConfig | None = None, frame_id: str = ""
) -> tuple[OccupancyMap, GridReport]:
    """The static-obstacle grid of a sequence from its LiDAR frames (see the module doc).

    Frames whose ``.bin`` is missing are skipped with a warning; with no frame
    at all the grid is empty (all free), also with a warning.
    """
    config = config or GridConfig()
    lo, hi = _grid_extent(seq, config.margin)
    shape = np.ceil((hi - lo) / config.resolution).astype(np.int64)  # [W, H]
    files: list[tuple[int, Path]] = []
    missing: list[int] = []
    for k, name in enumerate(seq.frame_names):
        found = resolve_frame(root, seq.sequence, name)
        if found is None:
            missing.append(k)
        else:
            files.append((k, found))
    if missing and files:
        warnings.warn(
            f"{seq.path}: {len(missing)} of {len(seq.frame_names)} frames have no .bin under {root} "
            f"(first: frames[{missing[0]}] {seq.frame_names[missing[0]]!r}); the map is built from the {len(files)} that exist",
            stacklevel=2,
        )
    occupied = np.zeros((int(shape[1]), int(shape[0])), dtype=bool)
    if not files:
        first = f" (first: frames[0] {seq.frame_names[0]!r})" if seq.frame_names else ""
        warnings.warn(f"{seq.path}: no LiDAR frames found under {root}{first}; the map has no obstacles", stacklevel=2)
        return OccupancyMap(occupied, config.resolution, lo, frame_id), GridReport(0, missing, None, 0)

    edges = np.arange(-20.0, 20.0 + config.ground_bin / 2, config.ground_bin)
    hist = np.zeros(len(edges) - 1, dtype=np.int64)
    for _, path in files:
        hist += np.histogram(read_points(path)[:, 2], bins=edges)[0]
    ground = ground_level(hist, edges, config.dense_share)
    if ground is None:
        warnings.warn(f"{seq.path}: the LiDAR frames hold no points within +-20 m height; the map has no obstacles", stacklevel=2)
        return OccupancyMap(occupied, config.resolution, lo, frame_id), GridReport(len(files), missing, None, 0)

    hits = np.zeros(occupied.size, dtype=np.int64)
    for k, path in files:
        pts = read_points(path).astype(np.float64)
        height = pts[:, 2] - ground
        pts = pts[(height >= config.band_low) & (height <= config.band_high)]
        cell = np.floor((pts[:, :2] - lo) / config.resolution).astype(np.int64)
        ok = (cell >= 0).all(axis=1) & (cell[:, 0] < shape[0]) & (cell[:, 1] < shape[1])
        pts, cell = pts[ok], cell[ok]
        keep = ~points_in_boxes(pts, seq.boxes[k], config.box_margin)
        flat = np.unique(cell[keep, 1] * shape[0] + cell[keep, 0])
        hits[flat] += 1
    occupied = (hits >= config.min_hit_share * len(files)).reshape(occupied.shape)
    grid = OccupancyMap(occupied, config.resolution, lo, frame_id)
    return grid, GridReport(len(files), missing, ground, int(occupied.sum()))


def load_sequence(
    root: Path | str,
    sequence: int,
    grid_config: GridConfig | None = None,
    min_box_height: float = SITTING_HEIGHT,
    keep_sitting: bool = False,
    frame_id: str = "",
) -> tuple[StcrowdSequence, OccupancyMap, GridReport]:
    """Read ``anno/<sequence>.json`` and build its grid from ``pcd/<sequence>/``."""
    root = Path(root)
    path = root / "anno" / f"{sequence}.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no annotation file for sequence {sequence}")
    seq = read_annotation(path, min_box_height, keep_sitting)
    grid, report = build_grid(root, seq, grid_config, frame_id)
    return seq, grid, report
