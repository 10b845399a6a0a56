"""A time-indexed transform buffer (what tf2's ``Buffer`` does, in plain Python, no tf2 needed).

Frames form a tree: each child frame has one parent, and the edge parent <- child
holds either one static transform or a time series of dynamic ones (3D translation
and unit quaternion, ``p_parent = R(q) p_child + t``, as a
``geometry_msgs/TransformStamped`` gives it). :meth:`TfBuffer.lookup` walks
``source`` and ``target`` up to their common ancestor and composes the edges,
each evaluated at the stamp:

- between two transforms of an edge: translation interpolated linearly, rotation
  by slerp (tf2's rule);
- before the first or after the last transform of an edge: the nearest one, if it
  is at most ``tolerance_ns`` away (tf usually lags a tracker by a few tens of
  milliseconds); no extrapolation beyond that: the lookup misses;
- static edges hold at every stamp; ``stamp_ns = 0`` asks for the latest common
  time of the chain's dynamic edges (tf2's ``Time(0)``).

The composed 3D transform is returned as a :class:`~stgnit_ros.core.transforms.Transform2D`
on the ground plane (yaw only, z dropped), as the node's frame code uses it.

A lookup that cannot be answered is a :class:`TfLookup` with ``transform = None`` and
a ``reason`` (one of :data:`MISS_REASONS`); calling the buffer as a
:data:`~stgnit_ros.core.transforms.FrameLookup` returns None then and counts the reason
in :attr:`TfBuffer.misses`, so every miss is counted by whoever asked.
"""

from __future__ import annotations

import bisect
import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from stgnit_ros.core.transforms import Transform2D

#: A stamp off the first or last transform of an edge by at most this much (s) uses that transform (tf lags detections).
TF_TOLERANCE_S = 0.1
#: Dynamic transforms are kept this long (s) behind the newest of their edge (tf2's default cache).
TF_CACHE_S = 10.0
#: Why a lookup missed (the keys of :attr:`TfBuffer.misses`).
MISS_REASONS = {
    "unknown_frame": "a frame no transform names",
    "not_connected": "the two frames are in different trees",
    "before_first": "the stamp is older than the first transform of an edge (beyond the tolerance)",
    "after_last": "the stamp is newer than the last transform of an edge (beyond the tolerance; no extrapolation)",
}
#: Longest parent chain followed (a malformed tree with a loop ends there, unconnected).
_MAX_DEPTH = 1000

Pose3 = tuple[tuple[float, float, float], tuple[float, float, float, float]]  # (translation xyz, quaternion xyzw)


@dataclass(frozen=True)
class TfLookup:
    """The answer to one lookup: ``transform`` (source -> target at the stamp) or None with ``reason``."""

    transform: Transform2D | None
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.transform is not None


@dataclass
class _Edge:
    """The transforms parent <- child: one static pose, or dynamic poses sorted by stamp."""

    parent: str
    static: Pose3 | None = None
    stamps: list[int] = field(default_factory=list)
    poses: list[Pose3] = field(default_factory=list)


def _normalise(q: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    n = math.sqrt(sum(c * c for c in q))
    if not math.isfinite(n) or n == 0.0:
        raise ValueError(f"quaternion {q} is zero or not finite")
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def _qmul(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float, float, float]:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def _rotate(q: tuple[float, ...], v: tuple[float, ...]) -> tuple[float, float, float]:
    x, y, z, _ = _qmul(_qmul(q, (v[0], v[1], v[2], 0.0)), (-q[0], -q[1], -q[2], q[3]))
    return (x, y, z)


def _compose(a: Pose3, b: Pose3) -> Pose3:
    """``a`` after ``b``: ``p -> R_a (R_b p + t_b) + t_a``."""
    rt = _rotate(a[1], b[0])
    return ((a[0][0] + rt[0], a[0][1] + rt[1], a[0][2] + rt[2]), _normalise(_qmul(a[1], b[1])))


def _invert(a: Pose3) -> Pose3:
    qi = (-a[1][0], -a[1][1], -a[1][2], a[1][3])
    t = _rotate(qi, a[0])
    return ((-t[0], -t[1], -t[2]), qi)


def _slerp(a: tuple[float, ...], b: tuple[float, ...], s: float) -> tuple[float, float, float, float]:
    dot = sum(x * y for x, y in zip(a, b))
    if dot < 0.0:  # the shorter way round
        b, dot = tuple(-c for c in b), -dot
    if dot > 0.9995:  # nearly equal: linear, then normalised
        return _normalise(tuple(x + s * (y - x) for x, y in zip(a, b)))  # type: ignore[arg-type]
    theta = math.acos(min(dot, 1.0))
    wa, wb = math.sin((1.0 - s) * theta) / math.sin(theta), math.sin(s * theta) / math.sin(theta)
    return _normalise(tuple(wa * x + wb * y for x, y in zip(a, b)))  # type: ignore[arg-type]


def _frame(name: str) -> str:
    return name[1:] if name.startswith("/") else name  # tf2 ignores a leading slash


class TfBuffer:
    """Static and dynamic transforms by time; :meth:`lookup` answers ``target <- source`` at a stamp.

    Callable as a :data:`~stgnit_ros.core.transforms.FrameLookup`:
    ``buffer(target_frame, source_frame, stamp_ns) -> Transform2D | None`` (misses counted in :attr:`misses`).

    Args:
        tolerance_s: a stamp at most this far before the first or after the last transform of an edge uses it.
        cache_s: dynamic transforms older than this behind their edge's newest are forgotten.
    """

    def __init__(self, tolerance_s: float = TF_TOLERANCE_S, cache_s: float = TF_CACHE_S) -> None:
        self.tolerance_ns = round(tolerance_s * 1e9)
        self.cache_ns = round(cache_s * 1e9)
        self._edges: dict[str, _Edge] = {}  # by child frame
        self.misses: Counter = Counter()
        #: Transforms refused by :meth:`set_transform` (non-finite or zero quaternion, empty or equal frame names).
        self.rejected = 0

    def frames(self) -> set[str]:
        """Every frame named by a transform."""
        return set(self._edges) | {e.parent for e in self._edges.values()}

    def set_transform(self, parent: str, child: str, stamp_ns: int, translation: tuple[float, float, float] | np.ndarray,
                      rotation: tuple[float, float, float, float] | np.ndarray, static: bool = False) -> bool:
        """Add one transform ``parent <- child`` (``translation`` xyz, ``rotation`` quaternion xyzw).

        A child given a new parent forgets the old edge (tf2 keeps one parent per frame). A dynamic transform at an
        existing stamp replaces it. Returns False (and counts :attr:`rejected`) for an unusable transform.
        """
        parent, child = _frame(parent), _frame(child)
        try:
            t = tuple(float(v) for v in translation)
            if not parent or not child or parent == child or len(t) != 3 or not all(math.isfinite(v) for v in t):
                raise ValueError("bad frames or translation")
            q = _normalise(tuple(float(v) for v in rotation))  # type: ignore[arg-type]
        except (ValueError, TypeError):
            self.rejected += 1
            return False
        pose: Pose3 = (t, q)  # type: ignore[assignment]
        edge = self._edges.get(child)
        if edge is None or edge.parent != parent or (edge.static is not None) != static:
            edge = self._edges[child] = _Edge(parent)
        if static:
            edge.static = pose
            return True
        stamp = int(stamp_ns)
        i = bisect.bisect_left(edge.stamps, stamp)
        if i < len(edge.stamps) and edge.stamps[i] == stamp:
            edge.poses[i] = pose
        else:
            edge.stamps.insert(i, stamp)
            edge.poses.insert(i, pose)
        horizon = edge.stamps[-1] - self.cache_ns
        if edge.stamps[0] < horizon - self.cache_ns // 2:  # pruned in batches, so appends stay cheap
            cut = bisect.bisect_left(edge.stamps, horizon)
            del edge.stamps[:cut], edge.poses[:cut]
        return True

    def _chain(self, frame: str) -> list[str]:
        """``frame`` and its ancestors up to its root."""
        chain = [frame]
        while chain[-1] in self._edges and len(chain) <= _MAX_DEPTH:
            chain.append(self._edges[chain[-1]].parent)
        return chain

    def _edge_at(self, edge: _Edge, stamp: int) -> tuple[Pose3 | None, str]:
        if edge.static is not None:
            return edge.static, ""
        stamps = edge.stamps
        i = bisect.bisect_left(stamps, stamp)
        if i < len(stamps) and stamps[i] == stamp:
            return edge.poses[i], ""
        if i == 0:
            return (edge.poses[0], "") if stamps[0] - stamp <= self.tolerance_ns else (None, "before_first")
        if i == len(stamps):
            return (edge.poses[-1], "") if stamp - stamps[-1] <= self.tolerance_ns else (None, "after_last")
        (ta, qa), (tb, qb) = edge.poses[i - 1], edge.poses[i]
        s = (stamp - stamps[i - 1]) / (stamps[i] - stamps[i - 1])
        return (tuple(a + s * (b - a) for a, b in zip(ta, tb)), _slerp(qa, qb, s)), ""  # type: ignore[return-value]

    def _to_ancestor(self, chain: list[str], stamp: int) -> tuple[Pose3 | None, str]:
        """The pose of ``chain[0]`` in ``chain[-1]`` (the edges composed), or ``(None, reason)``."""
        pose: Pose3 = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
        for child in chain[:-1]:
            edge_pose, reason = self._edge_at(self._edges[child], stamp)
            if edge_pose is None:
                return None, reason
            pose = _compose(edge_pose, pose)
        return pose, ""

    def lookup(self, target_frame: str, source_frame: str, stamp_ns: int) -> TfLookup:
        """The transform from ``source_frame`` to ``target_frame`` at ``stamp_ns`` (0 = the latest common time)."""
        target, source = _frame(target_frame), _frame(source_frame)
        if target == source:
            return TfLookup(Transform2D.identity(target))
        known = self.frames()
        if target not in known or source not in known:
            return TfLookup(None, "unknown_frame")
        up_source, up_target = self._chain(source), self._chain(target)
        in_target = {f: k for k, f in enumerate(up_target)}
        common = next((k for k, f in enumerate(up_source) if f in in_target), None)
        if common is None:
            return TfLookup(None, "not_connected")
        src_chain, tgt_chain = up_source[: common + 1], up_target[: in_target[up_source[common]] + 1]
        stamp = int(stamp_ns)
        if stamp == 0:
            newest = [self._edges[c].stamps[-1] for c in src_chain[:-1] + tgt_chain[:-1] if self._edges[c].static is None]
            stamp = min(newest) if newest else 0
        a, reason = self._to_ancestor(src_chain, stamp)
        b, reason_b = self._to_ancestor(tgt_chain, stamp) if a is not None else (None, reason)
        if a is None or b is None:
            return TfLookup(None, reason or reason_b)
        (tx, ty, tz), (qx, qy, qz, qw) = _compose(_invert(b), a)
        return TfLookup(Transform2D.from_translation_quaternion(target, source, tx, ty, tz, qx, qy, qz, qw))

    def __call__(self, target_frame: str, source_frame: str, stamp_ns: int) -> Transform2D | None:
        """A :data:`~stgnit_ros.core.transforms.FrameLookup`: the transform, or None with the reason counted in :attr:`misses`."""
        found = self.lookup(target_frame, source_frame, stamp_ns)
        if found.transform is None:
            self.misses[found.reason] += 1
        return found.transform
