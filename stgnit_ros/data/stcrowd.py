"""STCrowd sequences: annotation JSON -> trajectories, LiDAR ``.bin`` frames -> occupancy grid.

Built against the documented layout (``../shared/stcrowd_format.md``)::

    <root>/split.json          {"train": [...], "val": [...]}
    <root>/anno/<N>.json       one continuous sequence: group_id, total_number, frames[...]
    <root>/pcd/<N>/<name>.bin  float32 x, y, z, intensity per point, LiDAR frame

Frame index = 0.4 s time step. Each annotated item is a 3D box (centre
``position``, size ``boundingbox``, yaw ``rotation``); a pedestrian's track is
the ``(x, y)`` of the items with its ``id``. Boxes lower than
``min_box_height`` (1.2 m) are sitting people and are left out of the
trajectories by default (they still mask their LiDAR points). An id missing
from frames inside its track is unobserved there (kept as one track, the gaps
are reported).

The occupancy grid stacks the sequence's frames (the rig is static): the
ground is the lowest dense height level, points in a height band above it are
kept, points inside any annotated box are removed, and a cell is occupied when
it is hit in at least ``min_hit_share`` of the frames that have a ``.bin``.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.data.eth_ucy import Recording

#: Boxes lower than this (metres) are sitting people.
SITTING_HEIGHT = 1.2
#: Bytes of one LiDAR point (4 float32).
POINT_BYTES = 16


class StcrowdFormatError(ValueError):
    """A malformed STCrowd file; the message names the file and the field."""


@dataclass
class StcrowdSequence:
    """One annotated sequence.

    Attributes:
        sequence: the sequence number N (``anno/N.json``).
        path: the annotation file.
        frame_names: ``[S]`` each frame's ``frame_name``.
        positions: ``[S, P, 2]`` box centres (x, y) of the kept items, NaN where an id has none.
        ped_ids: ``[P]`` track ids.
        boxes: per frame ``[B, 7]`` (x, y, z, dx, dy, dz, yaw) of every item, sitting people included.
        empty_frames: indices of frames without items.
        sitting_items: number of items left out as sitting people.
        sitting_ids: ids that were left out at least once as sitting.
        gaps: id -> number of gaps inside its track (ids that reappear after gaps).
    """

    sequence: int
    path: Path
    frame_names: list[str]
    positions: np.ndarray
    ped_ids: np.ndarray
    boxes: list[np.ndarray]
    empty_frames: list[int] = field(default_factory=list)
    sitting_items: int = 0
    sitting_ids: list[int] = field(default_factory=list)
    gaps: dict[int, int] = field(default_factory=dict)

    def recording(self, grid: OccupancyMap | None = None) -> Recording:
        """As a :class:`Recording` (no ``p-c`` removal) on the 0.4 s grid."""
        removed = np.zeros(self.positions.shape[:2], dtype=bool)
        return Recording(f"stcrowd_{self.sequence}", self.positions, self.ped_ids, 0, removed, grid)

    def report(self) -> dict[str, Any]:
        """Counts of the real-data warts met while reading."""
        return {
            "frames": len(self.frame_names),
            "pedestrians": int(len(self.ped_ids)),
            "observations": int(np.isfinite(self.positions[..., 0]).sum()),
            "empty_frames": len(self.empty_frames),
            "sitting_items_left_out": self.sitting_items,
            "sitting_ids": len(self.sitting_ids),
            "ids_reappearing_after_gaps": len(self.gaps),
            "track_gaps": int(sum(self.gaps.values())),
        }


def _fail(path: Path, where: str, message: str) -> StcrowdFormatError:
    return StcrowdFormatError(f"{path}: {where}: {message}")


def _get(obj: Any, key: str, path: Path, where: str) -> Any:
    if not isinstance(obj, dict):
        raise _fail(path, where, f"expected an object, got {type(obj).__name__}")
    if key not in obj:
        raise _fail(path, f"{where}.{key}", "missing field")
    return obj[key]


def _number(obj: Any, key: str, path: Path, where: str) -> float:
    value = _get(obj, key, path, where)
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        raise _fail(path, f"{where}.{key}", f"expected a finite number, got {value!r}")
    return float(value)


def _vec3(obj: Any, key: str, path: Path, where: str) -> tuple[float, float, float]:
    vec = _get(obj, key, path, where)
    return tuple(_number(vec, axis, path, f"{where}.{key}") for axis in ("x", "y", "z"))  # type: ignore[return-value]


def _track_id(item: dict, path: Path, where: str) -> int:
    value = _get(item, "id", path, where)
    if isinstance(value, bool):
        raise _fail(path, f"{where}.id", f"expected an integer id, got {value!r}")
    if isinstance(value, float) and value.is_integer():
        return int(value)
    if isinstance(value, int):
        return value
    if isinstance(value, str) and value.strip().lstrip("-").isdigit():
        return int(value)
    raise _fail(path, f"{where}.id", f"expected an integer id, got {value!r}")


def _rotation(item: dict, path: Path, where: str) -> float:
    value = item.get("rotation", 0.0)
    if isinstance(value, dict):  # some exports store {x, y, z} Euler angles; yaw is z
        return _number(value, "z", path, f"{where}.rotation")
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        raise _fail(path, f"{where}.rotation", f"expected a number, got {value!r}")
    return float(value)


def read_annotation(path: Path | str, min_box_height: float = SITTING_HEIGHT, keep_sitting: bool = False) -> StcrowdSequence:
    """Read ``anno/<N>.json`` into trajectories.

    Args:
        path: the annotation file (its stem is the sequence number unless ``group_id`` says otherwise).
        min_box_height: boxes lower than this are sitting people.
        keep_sitting: keep sitting people in the trajectories.

    Raises:
        StcrowdFormatError: invalid JSON or a missing / mistyped field (the message names file and field).
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise StcrowdFormatError(f"{path}: not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})") from exc
    frames = _get(data, "frames", path, "<root>")
    if not isinstance(frames, list):
        raise _fail(path, "frames", f"expected a list, got {type(frames).__name__}")
    group = data.get("group_id", path.stem)
    try:
        sequence = int(group)
    except (TypeError, ValueError):
        raise _fail(path, "group_id", f"expected a sequence number, got {group!r}") from None
    total = data.get("total_number")
    if total is not None and total != len(frames):
        warnings.warn(f"{path}: total_number is {total} but there are {len(frames)} frames; using the frames", stacklevel=2)

    names: list[str] = []
    boxes: list[np.ndarray] = []
    rows: list[tuple[int, int, float, float]] = []  # step, id, x, y
    empty: list[int] = []
    sitting_items = 0
    sitting_ids: set[int] = set()
    for k, frame in enumerate(frames):
        where = f"frames[{k}]"
        name = _get(frame, "frame_name", path, where)
        if not isinstance(name, str):
            raise _fail(path, f"{where}.frame_name", f"expected a string, got {name!r}")
        names.append(name)
        items = frame.get("items", [])
        if items is None:
            items = []
        if not isinstance(items, list):
            raise _fail(path, f"{where}.items", f"expected a list, got {type(items).__name__}")
        if not items:
            empty.append(k)
        seen: set[int] = set()
        frame_boxes = []
        for j, item in enumerate(items):
            iw = f"{where}.items[{j}]"
            tid = _track_id(item, path, iw)
            if tid in seen:
                raise _fail(path, f"{iw}.id", f"id {tid} appears twice in the frame")
            seen.add(tid)
            x, y, z = _vec3(item, "position", path, iw)
            dx, dy, dz = _vec3(item, "boundingbox", path, iw)
            if min(dx, dy, dz) < 0:
                raise _fail(path, f"{iw}.boundingbox", f"negative box size ({dx}, {dy}, {dz})")
            frame_boxes.append((x, y, z, dx, dy, dz, _rotation(item, path, iw)))
            if dz < min_box_height and not keep_sitting:
                sitting_items += 1
                sitting_ids.add(tid)
                continue
            rows.append((k, tid, x, y))
        boxes.append(np.array(frame_boxes, dtype=np.float64).reshape(-1, 7))

    n_steps = len(frames)
    if rows:
        arr = np.array(rows, dtype=np.float64)
        steps = arr[:, 0].astype(np.int64)
        ped_ids, col = np.unique(arr[:, 1].astype(np.int64), return_inverse=True)
        positions = np.full((n_steps, len(ped_ids), 2), np.nan)
        positions[steps, col] = arr[:, 2:4]
    else:
        ped_ids = np.zeros(0, dtype=np.int64)
        positions = np.full((n_steps, 0, 2), np.nan)
    gaps = _track_gaps(np.isfinite(positions[..., 0]), ped_ids)
    return StcrowdSequence(sequence, path, names, positions, ped_ids, boxes, empty, sitting_items, sorted(sitting_ids), gaps)


def _track_gaps(observed: np.ndarray, ped_ids: np.ndarray) -> dict[int, int]:
    """id -> number of runs of unobserved steps between its first and last observation (``observed`` ``[S, P]``)."""
    starts = (observed[1:] & ~observed[:-1]).sum(axis=0)  # re-appearances after an unobserved step
    first_at_zero = observed[0] if len(observed) else np.zeros(observed.shape[1], dtype=bool)
    n_runs = starts + first_at_zero
    return {int(pid): int(n - 1) for pid, n in zip(ped_ids, n_runs) if n > 1}


def read_split(root: Path | str) -> dict[str, list[int]]:
    """``split.json``: part -> sequence numbers."""
    path = Path(root) / "split.json"
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise StcrowdFormatError(f"{path}: not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})") from exc
    if not isinstance(data, dict):
        raise _fail(path, "<root>", "expected an object of part -> list of sequence numbers")
    out = {}
    for part, seqs in data.items():
        if not isinstance(seqs, list) or not all(isinstance(s, int) and not isinstance(s, bool) for s in seqs):
            raise _fail(path, part, f"expected a list of sequence numbers, got {seqs!r}")
        out[part] = list(seqs)
    return out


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
