"""Score a replay's published predictions against the bag's ``/tracks_gt``, beside simple baselines.

As ``docs/conditions.md`` defines it (live tracks): a prediction is scored only if all 12 future
steps of its track are in ``/tracks_gt`` (same format as ``/tracks``);
minADE_K / minFDE_K with K = min(3, num_modes). The same scored predictions
(same tracks, same ticks, the histories the node gave the model) are also
predicted by constant velocity (CV, one path) and CVM-3 (CV and two paths
turned by +-``cvm3_angle_deg``; its first K paths), and by the least-squares
line through the last observed steps (LSCV, LSCV-3), so the summary shows what
the model buys on this bag.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from stgnit_ros.bags.read import Bag
from stgnit_ros.bags.topics import TRACKS_GT_TOPIC
from stgnit_ros.config import T_PRED
from stgnit_ros.core.baselines import cvm, cvm_fan, lscv, lscv_fan
from stgnit_ros.core.metrics import ErrorTally, min_ade_fde
from stgnit_ros.core.service import TickResult, step_ns
from stgnit_ros.ros.messages import track_update_from_markers

#: minADE_K / minFDE_K are reported for this K (or fewer if fewer modes are published).
SCORE_K = 3
#: CVM-3 fan angle (degrees): the angle fitted on the ETH/UCY training splits of eth, hotel, zara1 and zara2
#: (``docs/results/eth_ucy.md``; univ's split gives 10). ``--cvm3-angle-deg`` changes it.
CVM3_ANGLE_DEG = 16.0
#: The baselines scored beside the model, in summary order.
BASELINES = ("cv", "cvm3", "lscv", "lscv3")


class GroundTruth:
    """``/tracks_gt`` per track key: detection stamps (sorted) and positions."""

    def __init__(self, bag: Bag, topic: str = TRACKS_GT_TOPIC) -> None:
        per_key: dict[tuple[str, int], list[tuple[int, float, float]]] = {}
        for m in bag.on(topic):
            update = track_update_from_markers(m.message)
            stamps = np.where(update.stamps_ns == 0, m.log_time_ns, update.stamps_ns)
            for key, stamp, (x, y) in zip(update.keys, stamps.tolist(), update.positions.tolist()):
                per_key.setdefault(key, []).append((stamp, x, y))
        self.tracks: dict[tuple[str, int], tuple[np.ndarray, np.ndarray]] = {}
        for key, rows in per_key.items():
            arr = np.array(sorted(rows, key=lambda r: r[0]))  # stable: the later of equal stamps wins below
            self.tracks[key] = (arr[:, 0].astype(np.int64), arr[:, 1:])

    def future(self, keys: list[tuple[str, int]], t0_end_ns: int) -> np.ndarray:
        """``[T_PRED, P, 2]``: per future step ending at ``t0_end_ns + (j + 1) * 0.4 s``, the latest truth in it (NaN if none)."""
        ends = t0_end_ns + np.arange(1, T_PRED + 1, dtype=np.int64) * step_ns()
        out = np.full((T_PRED, len(keys), 2), np.nan)
        for p, key in enumerate(keys):
            if key not in self.tracks:
                continue
            stamps, positions = self.tracks[key]
            idx = np.searchsorted(stamps, ends, side="right") - 1
            ok = (idx >= 0) & (stamps[np.maximum(idx, 0)] > ends - step_ns())
            out[ok, p] = positions[idx[ok]]
        return out


def score(ticks: list[TickResult], truth: GroundTruth, k: int, cvm3_angle_deg: float = CVM3_ANGLE_DEG) -> dict[str, ErrorTally]:
    """minADE_k / minFDE_k of every model prediction whose 12 future steps are all in the ground truth.

    Returns ``{"model", "top1", "cv", "cvm3"}`` tallies over the same predictions: ``top1`` is the model's first
    (single guess, or most likely) path alone; the baselines predict from the history the node gave the model
    (``TickResult.history`` of the predicted tracks); CV has one path, CVM-3 is scored on its first ``k`` paths.
    """
    tallies = {name: ErrorTally() for name in ("model", "top1", *BASELINES)}
    angle = float(np.deg2rad(cvm3_angle_deg))
    for t in ticks:
        if len(t.ids) == 0:
            continue
        future = truth.future(t.keys, t.stamp_ns)
        complete = np.isfinite(future).all(axis=(0, 2))
        if not complete.any():
            continue
        truth_c, incomplete = future[:, complete], t.incomplete[complete]
        history = t.history[:, t.predicted][:, complete]  # [T_OBS, C, 2], the model's input for these tracks
        shift = np.asarray(t.t0_shift_steps, dtype=np.int64)[t.predicted][complete] if len(t.t0_shift_steps) else None
        baselines = (("cv", lambda h, n: cvm(h, n)), ("cvm3", lambda h, n: cvm_fan(h, angle, n)),
                     ("lscv", lambda h, n: lscv(h, n)), ("lscv3", lambda h, n: lscv_fan(h, angle, n)))
        for name, paths in (("model", t.paths[:, :, complete]), *((n, _from_tick_t0(f, history, shift)) for n, f in baselines)):
            ade, fde = min_ade_fde(paths, truth_c, k=k)
            tallies[name].add(ade, fde, incomplete)
        tallies["top1"].add(*min_ade_fde(t.paths[:, :, complete], truth_c, k=1), incomplete)
    return tallies


def _from_tick_t0(predict: Any, history: np.ndarray, shift: np.ndarray | None) -> np.ndarray:
    """``predict(history [T_OBS, C, 2], t_pred) -> [K, t_pred, C, 2]`` as from the tick's t0.

    A track of a lagging tracker has a history that ends ``shift`` steps before the tick's t0
    (``TickResult.t0_shift_steps``), as the model saw it; its baseline paths are predicted that many steps
    further and the steps already past are dropped, as the node does with the model's paths.
    """
    if shift is None or not shift.any():
        return predict(history, T_PRED)
    long = predict(history, T_PRED + int(shift.max()))  # [K, T_PRED + max shift, C, 2]
    steps = shift[None, :] + np.arange(T_PRED)[:, None]  # [T_PRED, C]
    return np.take_along_axis(long, steps[None, :, :, None], axis=1)
