"""The ``predicted_points`` output (``sensor_msgs/PointCloud2``, a Nav2 costmap observation source as is): the
points of the model's paths and the fallbacks, shaped by the ``cloud_*`` settings, and decoding a cloud back.
"""

from __future__ import annotations

import array
from typing import Any

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

from stgnit_ros.config import STEP_S
from stgnit_ros.core.service import ServiceConfig, TickResult
from stgnit_ros.ros.messages import ns_to_stamp
from stgnit_ros.ros.predicted_tracks import SOURCE_FALLBACK_STATIONARY, SOURCE_MODEL, fallbacks, mode_probabilities

#: ``cloud_modes`` values: every published mode, mode 0 only, modes at or above ``cloud_min_probability``.
CLOUD_MODES = ServiceConfig.CLOUD_MODES
#: Points of the ring drawn around a point when it is inflated (``cloud_inflation_m`` > 0, stationary fallbacks).
RING_POINTS = 8
#: The ``ServiceConfig`` fields that shape ``predicted_points``.
_CLOUD_FIELDS = ("cloud_horizon_s", "cloud_modes", "cloud_min_probability", "cloud_inflation_m", "cloud_z_m")

#: ``predicted_points`` layout (28-byte little-endian points): x, y, z, t (float32, s ahead of the stamp),
#: probability (float32), track_id (uint32), mode (uint8), source (uint8: 0 model, 1 fallback cv, 2 fallback stationary).
POINT_DTYPE = np.dtype(
    {"names": ["x", "y", "z", "t", "probability", "track_id", "mode", "source"],
     "formats": ["<f4", "<f4", "<f4", "<f4", "<f4", "<u4", "u1", "u1"],
     "offsets": [0, 4, 8, 12, 16, 20, 24, 25], "itemsize": 28}
)
_POINT_FIELDS = [("x", PointField.FLOAT32), ("y", PointField.FLOAT32), ("z", PointField.FLOAT32), ("t", PointField.FLOAT32),
                 ("probability", PointField.FLOAT32), ("track_id", PointField.UINT32), ("mode", PointField.UINT8),
                 ("source", PointField.UINT8)]
_POINT_FIELD_TYPES = {PointField.FLOAT32: "<f4", PointField.UINT32: "<u4", PointField.UINT8: "u1", PointField.INT8: "i1",
                      PointField.INT16: "<i2", PointField.UINT16: "<u2", PointField.INT32: "<i4", PointField.FLOAT64: "<f8"}


def cloud_settings(config: ServiceConfig | None = None) -> dict[str, Any]:
    """The ``cloud_*`` fields of ``config`` (None = the defaults), checked."""
    config = config if config is not None else ServiceConfig()
    values = {name: getattr(config, name) for name in _CLOUD_FIELDS}
    if values["cloud_modes"] not in CLOUD_MODES:
        raise ValueError(f"cloud_modes = {values['cloud_modes']!r} is not one of {', '.join(CLOUD_MODES)}")
    return values


def predicted_points(result: TickResult, config: ServiceConfig | None = None) -> np.ndarray:
    """Structured points (:data:`POINT_DTYPE`) of the model's paths and the fallbacks, shaped by ``config``'s ``cloud_*``.

    - ``cloud_horizon_s``: future steps with ``t <= cloud_horizon_s`` (at least the first);
    - ``cloud_modes``: ``all`` published modes, ``top1`` (mode 0: the single guess, or the most likely), or ``above``: modes with
      probability >= ``cloud_min_probability``, and always each track's mode 0 (nobody leaves the cloud);
    - ``cloud_z_m``: every point's height (inside the costmap's height band);
    - ``cloud_inflation_m`` > 0: each point also gets a ring of ``RING_POINTS`` points at that radius; stationary
      fallbacks get one at ``max(cloud_inflation_m, fallback_radius)`` in any case.

    Fallbacks have one path: mode 0, probability 1, ``source`` 1 (constant velocity) or 2 (stationary).
    Order: model points (mode, then track, then time), fallback points (track, time), then the rings.
    """
    shape = cloud_settings(config)
    n_modes, t_pred, n_tracks, _ = result.paths.shape
    steps = int(np.clip(np.floor(shape["cloud_horizon_s"] / STEP_S + 1e-6), 1, t_pred))
    t = (np.arange(1, steps + 1) * STEP_S).astype(np.float32)
    prob = mode_probabilities(result)  # [K, P]
    rank = np.arange(n_modes)[:, None]
    keep = {"all": np.ones((n_modes, n_tracks), dtype=bool), "top1": np.broadcast_to(rank == 0, (n_modes, n_tracks)),
            "above": (prob >= shape["cloud_min_probability"]) | (rank == 0)}[shape["cloud_modes"]]
    kk, pp = np.nonzero(keep)  # mode-major, then track
    model = np.zeros((len(kk), steps), dtype=POINT_DTYPE)
    xy = result.paths[kk, :steps, pp]  # [M, S, 2]
    model["x"], model["y"], model["t"] = xy[..., 0], xy[..., 1], t[None]
    model["probability"] = prob[kk, pp][:, None]
    model["track_id"] = np.asarray(result.output_ids, dtype=np.int64).astype(np.uint32)[pp][:, None]
    model["mode"] = kk.astype(np.uint8)[:, None]
    model["source"] = SOURCE_MODEL
    fb_ids, fb_paths, fb_source, fb_radius = fallbacks(result)
    fb = np.zeros((len(fb_ids), steps), dtype=POINT_DTYPE)
    fb_xy = fb_paths[:steps].transpose(1, 0, 2)  # [F, S, 2]
    fb["x"], fb["y"], fb["t"], fb["probability"] = fb_xy[..., 0], fb_xy[..., 1], t[None], 1.0
    fb["track_id"] = np.asarray(result.fallback_output_ids, dtype=np.int64).astype(np.uint32).reshape(-1)[:, None]
    fb["source"] = fb_source[:, None]
    inflation = shape["cloud_inflation_m"]
    radius = np.concatenate([
        np.full(model.size, inflation),
        np.repeat(np.where(fb_source == SOURCE_FALLBACK_STATIONARY, np.maximum(inflation, fb_radius), inflation), steps),
    ])
    ringed = np.flatnonzero(radius > 0)
    out = np.zeros(model.size + fb.size + len(ringed) * RING_POINTS, dtype=POINT_DTYPE)  # zeroed padding: reproducible bytes
    centres = out[: model.size + fb.size]
    centres[: model.size], centres[model.size :] = model.reshape(-1), fb.reshape(-1)
    if len(ringed):
        angles = np.arange(RING_POINTS) * (2 * np.pi / RING_POINTS)
        ring = out[len(centres) :].reshape(len(ringed), RING_POINTS)
        ring[:] = centres[ringed][:, None]
        ring["x"] = centres["x"][ringed, None] + radius[ringed, None] * np.cos(angles)[None]
        ring["y"] = centres["y"][ringed, None] + radius[ringed, None] * np.sin(angles)[None]
    out["z"] = shape["cloud_z_m"]
    return out


def predicted_points_message(result: TickResult, config: ServiceConfig | None = None) -> PointCloud2:
    """``sensor_msgs/PointCloud2`` of :func:`predicted_points` (a Nav2 observation source as is).

    ``header.frame_id`` = ``result.frame_id`` (the global frame, also for an empty cloud), ``header.stamp`` =
    the prediction stamp; height 1, dense, little endian, ``row_step = point_step * width``.
    """
    return points_message(predicted_points(result, config), result.frame_id, result.stamp_ns)


def empty_cloud_message(frame_id: str, stamp_ns: int) -> PointCloud2:
    """An empty ``predicted_points`` (the layout of :data:`POINT_DTYPE`, no points): published when the node stops
    predicting, so a costmap source's last cloud holds nobody."""
    return points_message(np.zeros(0, dtype=POINT_DTYPE), frame_id, stamp_ns)


def points_message(pts: np.ndarray, frame_id: str, stamp_ns: int) -> PointCloud2:
    """``sensor_msgs/PointCloud2`` of the structured points ``pts`` (:data:`POINT_DTYPE`)."""
    fields = [PointField(name=name, offset=POINT_DTYPE.fields[name][1], datatype=dt, count=1) for name, dt in _POINT_FIELDS]
    return PointCloud2(
        header=Header(frame_id=frame_id, stamp=ns_to_stamp(stamp_ns)),
        height=1,
        width=len(pts),
        fields=fields,
        is_bigendian=False,
        point_step=POINT_DTYPE.itemsize,
        row_step=POINT_DTYPE.itemsize * len(pts),
        data=array.array("B", pts.tobytes()),
        is_dense=True,
    )


def cloud_points(msg: Any) -> np.ndarray:
    """Decode a little-endian ``PointCloud2`` into a structured array (one field per PointField)."""
    dtype = np.dtype(
        {"names": [f.name for f in msg.fields], "formats": [_POINT_FIELD_TYPES[f.datatype] for f in msg.fields],
         "offsets": [f.offset for f in msg.fields], "itemsize": msg.point_step}
    )
    return np.frombuffer(bytes(msg.data), dtype=dtype, count=msg.width * msg.height)


