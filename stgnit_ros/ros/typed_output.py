"""The typed output ``predicted_people`` (``stgnit_msgs/PredictedPeople``), where the interface package is built.

``stgnit_msgs`` (the repository's ``stgnit_msgs/``) is a separate ament package: ``make setup`` builds it in the
venv, a ROS workspace builds it with ``colcon build``. The node runs without it: :func:`load_types` then says
why, the node warns once, does not publish ``predicted_people`` and counts each tick without it
(``skipped: predicted_people_unavailable`` in ``/diagnostics``).

Message (one per tick, ``header`` = the tick's stamp and ``global_frame``): one ``PredictedPerson`` per published
track (model-predicted first, then the fallbacks) with its output ``track_id`` (as in ``predicted_points``), its
source ``source_namespace`` / ``source_id`` (the tracker's marker ``ns`` / ``id``), ``source`` (0 model, 1 fallback
constant velocity, 2 fallback stationary), ``radius`` (a stationary fallback's) and its ``paths``: the published
modes in order (mode 0 first), each with the 12 poses at ``header.stamp + (j + 1) * time_step`` (0.4 s), the
heading of each step as orientation (identity where it does not move), and the mode's ``probability``.
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path
from typing import Any

import numpy as np
from geometry_msgs.msg import Point, Pose, Quaternion
from std_msgs.msg import Header

from stgnit_ros.config import STEP_S
from stgnit_ros.core.service import TickResult
from stgnit_ros.ros.messages import no_collection, ns_to_duration, ns_to_stamp
from stgnit_ros.ros.predicted_tracks import SOURCE_MODEL, fallbacks, mode_probabilities

#: Topic of the typed output (relative, beside ``predicted_paths``).
TOPIC = "predicted_people"
#: Counted (``skipped``) at each tick that has no typed output because ``stgnit_msgs`` cannot be imported.
UNAVAILABLE = "predicted_people_unavailable"
#: Below this step length (m) a pose keeps the previous heading (identity for the first).
_STILL_M = 1e-6

_FAST = {"_position", "_orientation", "_check_fields"} <= set(Pose.__slots__) and {"_x", "_w"} <= set(Quaternion.__slots__)
_CHECK = Pose()._check_fields if _FAST else False


def _preload_libraries(package_dir: Path) -> None:
    """Load the package's type support libraries by path, so rosidl's dlopen by name finds them already loaded.

    A venv build (``make msgs``) puts only site-packages on ``sys.path`` (no ``LD_LIBRARY_PATH``): rosidl opens
    ``lib<pkg>__rosidl_typesupport_*.so`` by name, which a library already loaded answers. In a sourced ROS
    workspace they are on ``LD_LIBRARY_PATH`` and this loads the same files earlier.
    """
    lib = package_dir.resolve().parents[2]  # <prefix>/lib/python3.X/site-packages/stgnit_msgs -> <prefix>/lib
    for path in sorted(lib.glob("libstgnit_msgs__*.so")):
        ctypes.CDLL(str(path), mode=os.RTLD_GLOBAL)


def load_types() -> tuple[dict[str, type] | None, str]:
    """``({"PredictedPeople": cls, "PredictedPerson": cls, "PredictedPath": cls}, "")``, or ``(None, why not)``."""
    try:
        import stgnit_msgs
        from stgnit_msgs.msg import PredictedPath, PredictedPeople, PredictedPerson
    except ImportError as exc:
        return None, (f"stgnit_msgs is not built or not on the path ({exc}): no typed output on '{TOPIC}' (build it: "
                      "make msgs in the venv, or colcon build of stgnit_msgs/ in a workspace); predicted_paths and "
                      "predicted_points are published as usual")
    try:
        _preload_libraries(Path(stgnit_msgs.__file__).parent)
        from rclpy.type_support import check_for_type_support

        check_for_type_support(PredictedPeople)
    except Exception as exc:  # noqa: BLE001 - any failure means: no typed output, said why
        return None, f"stgnit_msgs imports but its type support does not load ({exc!r}): no typed output on '{TOPIC}'"
    return {"PredictedPeople": PredictedPeople, "PredictedPerson": PredictedPerson, "PredictedPath": PredictedPath}, ""


def _poses(xy: np.ndarray) -> list[list[Pose]]:
    """``[N][T]`` Poses of the paths ``xy [N, T, 2]`` at z = 0, each oriented along its step (see the module)."""
    n, t, _ = xy.shape
    step = np.diff(xy, axis=1, prepend=xy[:, :1])  # [N, T, 2]; the first step repeats the second's heading
    if t > 1:
        step[:, 0] = step[:, 1]
    length = np.hypot(step[..., 0], step[..., 1])
    yaw = np.arctan2(step[..., 1], step[..., 0])
    moving = length > _STILL_M
    idx = np.where(moving, np.arange(t)[None], -1)
    idx = np.maximum.accumulate(idx, axis=1)  # the last moving step's heading; -1 = none yet
    yaw = np.where(idx >= 0, np.take_along_axis(yaw, np.maximum(idx, 0), axis=1), 0.0)
    qz, qw = np.sin(yaw / 2).reshape(-1).tolist(), np.cos(yaw / 2).reshape(-1).tolist()
    pts = xy.reshape(-1, 2).tolist()
    if not _FAST:
        flat = [Pose(position=Point(x=x, y=y), orientation=Quaternion(z=z, w=w)) for (x, y), z, w in zip(pts, qz, qw)]
        return [flat[i * t : (i + 1) * t] for i in range(n)]
    new_point, new_quaternion, new_pose, check = Point.__new__, Quaternion.__new__, Pose.__new__, _CHECK
    flat = []
    append = flat.append
    for (x, y), z, w in zip(pts, qz, qw):
        p, q, pose = new_point(Point), new_quaternion(Quaternion), new_pose(Pose)
        p._x, p._y, p._z, p._check_fields = x, y, 0.0, check
        q._x, q._y, q._z, q._w, q._check_fields = 0.0, 0.0, z, w, check
        pose._position, pose._orientation, pose._check_fields = p, q, check
        append(pose)
    return [flat[i * t : (i + 1) * t] for i in range(n)]


def _builders(types: dict[str, type]) -> tuple[Any, Any]:
    """``(path(poses, step, probability), person(track_id, namespace, source_id, source, radius, paths))``: the typed
    output's messages, built from their slots where the generated classes have them (as their constructors make them)."""
    path_t, person_t = types["PredictedPath"], types["PredictedPerson"]
    person_slots = {"_track_id", "_source_namespace", "_source_id", "_source", "_radius", "_paths", "_check_fields"}
    path_slots = {"_path", "_time_step", "_probability", "_check_fields"}
    fast = _FAST and path_slots <= set(path_t.__slots__) and person_slots <= set(person_t.__slots__)
    if not fast:
        def plain_path(poses: list, step: Any, probability: float) -> Any:
            return path_t(path=poses, time_step=step, probability=probability)

        def plain_person(track_id: int, ns: str, source_id: int, source: int, radius: float, paths: list) -> Any:
            return person_t(track_id=track_id, source_namespace=ns, source_id=source_id, source=source, radius=radius, paths=paths)

        return plain_path, plain_person
    check = path_t()._check_fields

    def path(poses: list, step: Any, probability: float) -> Any:
        m = path_t.__new__(path_t)
        m._path, m._time_step, m._probability, m._check_fields = poses, step, probability, check
        return m

    def person(track_id: int, ns: str, source_id: int, source: int, radius: float, paths: list) -> Any:
        m = person_t.__new__(person_t)
        m._track_id, m._source_namespace, m._source_id, m._source, m._radius = track_id, ns, source_id, source, radius
        m._paths, m._check_fields = paths, check
        return m

    return path, person


def predicted_people_message(result: TickResult, types: dict[str, type]) -> Any:
    """``stgnit_msgs/PredictedPeople`` of one tick (``types`` from :func:`load_types`; layout in the module docstring)."""
    with no_collection():
        return _predicted_people_message(result, types)


def _predicted_people_message(result: TickResult, types: dict[str, type]) -> Any:
    """:func:`predicted_people_message`'s body (built with the garbage collector paused)."""
    people_t = types["PredictedPeople"]
    path_t, person_t = _builders(types)
    step = ns_to_duration(round(STEP_S * 1e9))
    n_modes, _, n_tracks, _ = result.paths.shape
    prob = mode_probabilities(result).astype(np.float64).tolist()  # [K][P]
    model = _poses(result.paths.transpose(0, 2, 1, 3).reshape(n_modes * n_tracks, -1, 2)) if n_modes * n_tracks else []
    people = []
    out_ids = np.asarray(result.output_ids, dtype=np.int64).tolist()
    for p, (track_id, ns, source_id) in enumerate(zip(out_ids, result.namespaces.tolist(), result.ids.tolist())):
        paths = [path_t(model[k * n_tracks + p], step, prob[k][p]) for k in range(n_modes)]
        people.append(person_t(int(track_id), str(ns), int(source_id), SOURCE_MODEL, 0.0, paths))
    fb_ids, fb_paths, fb_source, fb_radius = fallbacks(result)
    fb_poses = _poses(fb_paths.transpose(1, 0, 2)) if len(fb_ids) else []
    fb_out = np.asarray(result.fallback_output_ids, dtype=np.int64).tolist()
    for f, (track_id, ns, source_id) in enumerate(zip(fb_out, np.asarray(result.fallback_namespaces).tolist(), fb_ids.tolist())):
        people.append(person_t(int(track_id), str(ns), int(source_id), int(fb_source[f]), float(fb_radius[f]),
                               [path_t(fb_poses[f], step, 1.0)]))
    return people_t(header=Header(frame_id=result.frame_id, stamp=ns_to_stamp(result.stamp_ns)), people=people)
