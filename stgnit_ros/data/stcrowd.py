"""STCrowd sequences: the annotation JSON -> trajectories.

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

The LiDAR frames and the occupancy grid built from them are read by
:mod:`stgnit_ros.data.stcrowd_grid`, which also reads a whole sequence
(:func:`~stgnit_ros.data.stcrowd_grid.load_sequence`).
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
