"""The ``predicted_paths`` output (``visualization_msgs/MarkerArray``, for RViz): the model's paths and the
fallbacks of one tick, and reading them back (tests, tools).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from stgnit_ros.core.service import TickResult
from stgnit_ros.ros.messages import (
    ADD,
    CYLINDER,
    DELETE,
    LINE_STRIP,
    colour,
    ground_points,
    marker_copy,
    no_collection,
    ns_to_duration,
    ns_to_stamp,
)
from stgnit_ros.ros.predicted_tracks import SOURCE_FALLBACK_STATIONARY, fallbacks, mode_probabilities

#: Namespace of the model's paths of mode ``k`` of the tracks of source (tracker) namespace ``ns`` (published order:
#: 0 = the single guess, or the most likely); the marker id is the source id, so (ns, id) is the input identity.
PATH_NAMESPACE = "stgnit/{ns}/mode{k}"
PATH_WIDTH_M = 0.06
#: Marker colour of a model path from its mode probability: ``LOW_COLOUR`` at 0 to ``HIGH_COLOUR`` at 1;
#: alpha ``ALPHA_MIN + (1 - ALPHA_MIN) * p`` (unranked models give every mode 1/K: all alike).
LOW_COLOUR = (1.0, 0.85, 0.2)
HIGH_COLOUR = (0.9, 0.15, 0.05)
ALPHA_MIN = 0.3
#: Namespace of the fallback paths of source namespace ``ns`` (tracks held but not predicted by the model).
FALLBACK_NAMESPACE = "stgnit/{ns}/fallback"
FALLBACK_COLOUR = (0.55, 0.55, 0.65, 0.8)
#: Height of the CYLINDER drawn for a stationary fallback (a disc of ``fallback_radius``).
FALLBACK_DISC_HEIGHT_M = 0.05


def probability_colour(prob: np.ndarray) -> np.ndarray:
    """``[..., 4]`` RGBA of model paths of mode probability ``prob [...]`` (see ``LOW_COLOUR``)."""
    p = np.clip(np.asarray(prob, dtype=np.float64), 0.0, 1.0)[..., None]
    rgb = (1 - p) * np.asarray(LOW_COLOUR) + p * np.asarray(HIGH_COLOUR)
    return np.concatenate([rgb, ALPHA_MIN + (1 - ALPHA_MIN) * p], axis=-1)


def path_namespace(source_ns: str, mode: int) -> str:
    """Marker namespace of the model's mode ``mode`` paths of the tracks of tracker namespace ``source_ns``."""
    return PATH_NAMESPACE.format(ns=source_ns, k=mode)


def fallback_namespace(source_ns: str) -> str:
    """Marker namespace of the fallback paths of the tracks of tracker namespace ``source_ns``."""
    return FALLBACK_NAMESPACE.format(ns=source_ns)


def parse_output_namespace(ns: str) -> tuple[str, int] | None:
    """``(source namespace, mode)`` of a ``predicted_paths`` marker namespace (mode -1 = fallback); None if not ours."""
    if not ns.startswith("stgnit/"):
        return None
    source, _, last = ns[len("stgnit/"):].rpartition("/")
    if last == "fallback":
        return source, -1
    if last.startswith("mode") and last[4:].isdigit():
        return source, int(last[4:])
    return None


def predicted_paths_message(result: TickResult, lifetime_ns: int) -> MarkerArray:
    """The model's paths and the fallbacks of one tick, as RViz markers.

    Identity: each marker is named by its track's source (tracker) identity: ns ``stgnit/<source ns>/mode<k>``
    or ``stgnit/<source ns>/fallback``, id = the source id, so two trackers that both number from 1 do not
    replace each other's markers (the cloud and the typed output carry the output ``track_id``).

    Model: one LINE_STRIP per track and mode (12 points: point ``j`` is the position at ``header.stamp + (j + 1) *
    0.4 s``), coloured by the mode probability (:func:`probability_colour`). Fallbacks: a LINE_STRIP for constant
    velocity, a flat CYLINDER of diameter ``2 * fallback_radius`` at the last position for a stationary one.
    Tracks withdrawn since the previous tick get DELETE markers in every namespace of their source; a fallback
    track gets DELETEs in its mode namespaces (a track the model stops predicting keeps no stale model path; the
    other way round, its fallback marker goes with ``lifetime_ns``). ``lifetime_ns`` removes everything if the
    node stops.

    For speed (a tick builds K x P markers) the markers of one mode are shallow copies of one template: they
    share their header, pose, scale and lifetime objects (read-only use, as in publishing, is unaffected).
    """
    with no_collection():
        return _predicted_paths_message(result, lifetime_ns)


def _predicted_paths_message(result: TickResult, lifetime_ns: int) -> MarkerArray:
    """:func:`predicted_paths_message`'s body (built with the garbage collector paused)."""
    header = Header(frame_id=result.frame_id, stamp=ns_to_stamp(result.stamp_ns))
    lifetime = ns_to_duration(lifetime_ns)
    markers = []
    n_modes = result.paths.shape[0]
    ids = [int(i) for i in result.ids.tolist()]
    sources = [str(n) for n in np.asarray(result.namespaces, dtype=object).tolist()]
    withdrawn = list(zip([str(n) for n in np.asarray(result.withdrawn_namespaces, dtype=object).tolist()],
                         [int(i) for i in result.withdrawn_ids.tolist()]))
    fb_ids, fb_paths, fb_source, fb_radius = fallbacks(result)
    fb_keys = list(zip([str(n) for n in np.asarray(result.fallback_namespaces, dtype=object).reshape(-1).tolist()],
                       [int(i) for i in fb_ids.tolist()]))
    xy = result.paths.transpose(0, 2, 1, 3).tolist()  # [K][P][T][2] Python floats
    colours = probability_colour(mode_probabilities(result)).tolist()  # [K][P][4]
    names: dict[tuple[str, int], str] = {}

    def name(source_ns: str, mode: int) -> str:
        key = (source_ns, mode)
        if key not in names:
            names[key] = fallback_namespace(source_ns) if mode < 0 else path_namespace(source_ns, mode)
        return names[key]

    def deletes(mode: int, keys: list[tuple[str, int]]) -> None:
        gone = Marker(header=header, ns="", id=0, action=DELETE)
        for source_ns, track_id in keys:
            m = marker_copy(gone)
            m.ns = name(source_ns, mode)
            m.id = track_id
            markers.append(m)

    for k in range(n_modes):
        template = Marker(header=header, ns="", id=0, type=LINE_STRIP, action=ADD, lifetime=lifetime)
        template.pose.orientation.w = 1.0
        template.scale.x = PATH_WIDTH_M
        for track_id, source_ns, path, (r, g, b, a) in zip(ids, sources, xy[k], colours[k]):
            m = marker_copy(template)
            m.ns = name(source_ns, k)
            m.id = track_id
            m.color = colour(r, g, b, a)
            m.points = ground_points(path)
            markers.append(m)
        deletes(k, withdrawn + fb_keys)
    grey = ColorRGBA(r=FALLBACK_COLOUR[0], g=FALLBACK_COLOUR[1], b=FALLBACK_COLOUR[2], a=FALLBACK_COLOUR[3])
    line = Marker(header=header, ns="", id=0, type=LINE_STRIP, action=ADD, lifetime=lifetime, color=grey)
    line.pose.orientation.w = 1.0
    line.scale.x = PATH_WIDTH_M
    disc = Marker(header=header, ns="", id=0, type=CYLINDER, action=ADD, lifetime=lifetime, color=grey)
    fb_xy = fb_paths.transpose(1, 0, 2).tolist()  # [F][T][2]
    for (source_ns, track_id), path, source, radius in zip(fb_keys, fb_xy, fb_source.tolist(), fb_radius.tolist()):
        if source == SOURCE_FALLBACK_STATIONARY:
            m = marker_copy(disc)
            m.pose = Pose(position=Point(x=path[0][0], y=path[0][1], z=FALLBACK_DISC_HEIGHT_M / 2), orientation=Quaternion(w=1.0))
            m.scale = Vector3(x=2 * radius, y=2 * radius, z=FALLBACK_DISC_HEIGHT_M)
        else:
            m = marker_copy(line)
            m.points = ground_points(path)
        m.ns = name(source_ns, -1)
        m.id = track_id
        markers.append(m)
    deletes(-1, withdrawn)
    return MarkerArray(markers=markers)



def path_markers_to_arrays(msg: Any, source_ns: str | None = None) -> dict[tuple[int, int], np.ndarray]:
    """Read ``predicted_paths`` back: ``{(mode, source id): [T_PRED, 2]}`` of its model ADD markers (of the source
    namespace ``source_ns``; None = every namespace, where two trackers' equal ids would collide)."""
    out = {}
    for m in msg.markers:
        parsed = parse_output_namespace(str(m.ns)) if m.action == ADD else None
        if parsed is not None and parsed[1] >= 0 and (source_ns is None or parsed[0] == source_ns):
            out[(parsed[1], int(m.id))] = np.array([[p.x, p.y] for p in m.points], dtype=np.float64)
    return out


def path_markers_by_source(msg: Any) -> dict[tuple[str, int, int], np.ndarray]:
    """``{(source namespace, source id, mode): [T_PRED, 2]}`` of the model ADD markers of ``predicted_paths``."""
    out = {}
    for m in msg.markers:
        parsed = parse_output_namespace(str(m.ns)) if m.action == ADD else None
        if parsed is not None and parsed[1] >= 0:
            out[(parsed[0], int(m.id), parsed[1])] = np.array([[p.x, p.y] for p in m.points], dtype=np.float64)
    return out

