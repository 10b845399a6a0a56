"""Frames: histories live in ``global_frame``; each observation's own frame is checked.

An observation in ``global_frame`` is stored as is; otherwise it is transformed
at its stamp with the frame lookup (``PredictionService.set_frame_lookup``, tf2
in the node, the bag's ``/tf`` in the replay) or, with none or no transform
known, counted (``frame_not_global`` / ``no_transform``) and warned naming both
frames. A map in another frame is used through the lookup at each tick's stamp
(``core/maps.py``). Outputs are always in ``global_frame``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from stgnit_ros.core.transforms import FrameLookup, Transform2D

#: ``reject(reason, count, detail, now_ns)``: count and warn about unusable input (``Counters.reject``).
RejectFn = Callable[[str, int, str, int], None]


def transform_to_global(lookup: FrameLookup | None, target: str, frame: str, stamp_ns: int) -> tuple[Transform2D | None, str]:
    """The transform from ``frame`` to ``target`` (``global_frame``) at ``stamp_ns``, or ``(None, reason)``:
    ``frame_not_global`` without a lookup, ``no_transform`` when the lookup has none (or fails)."""
    if frame == target:
        return Transform2D.identity(target), ""
    if lookup is None:
        return None, "frame_not_global"
    try:
        tf = lookup(target, frame, int(stamp_ns))
    except Exception:  # noqa: BLE001 - a failing lookup is a missing transform
        tf = None
    return (tf, "") if tf is not None else (None, "no_transform")


def to_global_frame(positions: np.ndarray, frames: np.ndarray, stamps: np.ndarray, ok: np.ndarray, target: str,
                    lookup: FrameLookup | None, reject: RejectFn, now_ns: int) -> None:
    """Transform in place the ``ok`` observations not in ``target``; clear ``ok`` where impossible (counted).

    ``positions [N, 2]``, ``frames [N]`` (object array of str), ``stamps [N]`` int64 ns, ``ok [N]`` bool. One lookup per
    (frame, stamp), not per track.
    """
    other = ok & (frames != target)
    if not other.any():
        return
    idx = np.flatnonzero(other)
    names, frame_code = np.unique(frames[idx].astype(str), return_inverse=True)
    pairs, group = np.unique(np.stack([frame_code.reshape(-1), stamps[idx]], axis=1), axis=0, return_inverse=True)
    group = group.reshape(-1)
    for g, (code, stamp) in enumerate(pairs.tolist()):
        frame = str(names[code])
        tf, reason = transform_to_global(lookup, target, frame, stamp)
        rows = idx[group == g]
        if tf is None:
            how = "no tf2 in this process" if reason == "frame_not_global" else f"no transform at stamp {stamp / 1e9:.3f}"
            reject(reason, len(rows), f"tracks in frame '{frame}', global_frame is '{target}' ({how})", now_ns)
            ok[rows] = False
        else:
            positions[rows] = tf.apply(positions[rows])
