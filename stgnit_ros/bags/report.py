"""A replay's result for people: the summary lines of ``stgnit-replay`` and the PNG of its busiest tick."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from stgnit_ros.bags.replay import ReplayResult
from stgnit_ros.bags.scoring import GroundTruth
from stgnit_ros.core.metrics import ErrorTally
from stgnit_ros.core.service import TickResult


def ratio(value: float, baseline: float) -> str:
    """``value / baseline`` as ``"0.93 x"``, or why there is none (a baseline error of 0 or no figure)."""
    if not (np.isfinite(value) and np.isfinite(baseline)):
        return "n/a"
    if abs(baseline) < 1e-9:  # below a nanometre: exact, and a ratio to it says nothing
        return "n/a (baseline error 0)" if abs(value) >= 1e-9 else "1.00 x (both 0)"
    return f"{value / baseline:.2f} x"


def summary(result: ReplayResult, bag_name: str) -> str:
    """A few lines for the terminal."""
    with_obstacles = sum(1 for t in result.ticks if len(t.obstacles))
    map_text = "no map" if result.grid is None else f"map {result.grid.occupied.shape[1]}x{result.grid.occupied.shape[0]} cells"
    lines = []
    if result.truncated:
        lines.append(f"WARNING: {bag_name} is truncated ({result.truncated}); replayed its readable part only")
    lines += [
        f"read {result.extent}" + (f"; transforms: {result.transforms}" if any(result.transforms.values()) else ""),
        f"replayed {bag_name}: {len(result.ticks)} ticks, {result.predictions} predictions "
        f"({result.predictions_incomplete} with incomplete histories) and {result.fallbacks} fallback paths; {map_text}, "
        f"obstacle nodes used at {with_obstacles} ticks",
    ]
    if result.ground_truth is not None:
        t = result.tally
        lines.append(
            f"minADE_{result.k} = {t.ade:.3f} m, minFDE_{result.k} = {t.fde:.3f} m over {t.n} predictions with complete ground truth "
            f"({t.n_incomplete} of them with incomplete histories)"
        )
        cv, fan = result.baselines.get("cv", ErrorTally()), result.baselines.get("cvm3", ErrorTally())
        if t.n:
            lines.append(
                f"same {t.n} predictions: constant velocity ADE = {cv.ade:.3f} m, FDE = {cv.fde:.3f} m; "
                f"CVM-3 (+-{result.cvm3_angle_deg:g} deg) minADE_{result.k} = {fan.ade:.3f} m, minFDE_{result.k} = {fan.fde:.3f} m; "
                f"model / CVM-3 = {ratio(t.ade, fan.ade)} ADE, {ratio(t.fde, fan.fde)} FDE"
            )
            top = result.baselines.get("top1", ErrorTally())
            if any(r.guess_first for r in result.ticks):
                ranking = "first (its single guess)"
            elif any(r.ranked for r in result.ticks):
                ranking = "most likely"
            else:
                ranking = "first (the modes are unranked)"
            lines.append(f"the model's {ranking} path alone: ADE_1 = {top.ade:.3f} m, FDE_1 = {top.fde:.3f} m "
                         f"({ratio(top.ade, cv.ade)} constant velocity's ADE)")
            ls, ls3 = result.baselines.get("lscv", ErrorTally()), result.baselines.get("lscv3", ErrorTally())
            lines.append(f"least-squares line through the last 4 observed steps (LSCV): ADE = {ls.ade:.3f} m, FDE = {ls.fde:.3f} m; "
                         f"LSCV-3 minADE_{result.k} = {ls3.ade:.3f} m; model / LSCV-3 = {ratio(t.ade, ls3.ade)} ADE, "
                         f"first path / LSCV = {ratio(top.ade, ls.ade)} ADE")
    else:
        lines.append("no /tracks_gt in the bag: not scored")
    if result.dropped:
        lines.append(f"dropped input: {result.dropped}")
    if result.tf_misses:
        lines.append(f"transform lookups that missed (detections not used): {result.tf_misses}")
    return "\n".join(lines)


def draw_png(result: ReplayResult, path: Path | str, title: str = "") -> None:
    """The scene at the tick with the most predictions: histories (gaps dashed), predictions, truth, obstacles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tick = max(result.ticks, key=lambda t: (len(t.ids), -t.stamp_ns), default=None)
    fig, ax = plt.subplots(figsize=(8, 8), dpi=110)
    if result.grid is not None:
        g = result.grid
        h, w = g.occupied.shape
        extent = (g.origin[0], g.origin[0] + w * g.resolution, g.origin[1], g.origin[1] + h * g.resolution)
        ax.imshow(np.where(g.occupied, 0.25, 1.0), cmap="gray", vmin=0, vmax=1, origin="lower", extent=extent, interpolation="nearest")
    if tick is not None:
        _draw_tick(ax, tick, result.ground_truth)
        when = (tick.stamp_ns - result.start_ns) / 1e9
        ax.set_title(title or f"{when:.1f} s into the bag: {len(tick.ids)} predicted of {len(tick.scene_ids)} tracks")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _draw_tick(ax: Any, tick: TickResult, truth: GroundTruth | None) -> None:
    hist = tick.history
    labelled: set[str] = set()

    def label(name: str) -> str | None:
        if name in labelled:
            return None
        labelled.add(name)
        return name

    for s in range(hist.shape[1]):
        obs = np.flatnonzero(np.isfinite(hist[:, s]).all(axis=1))
        pts = hist[obs, s]
        colour = "tab:blue" if tick.predicted[s] else "tab:gray"
        for a, b, gap in zip(pts[:-1], pts[1:], np.diff(obs) > 1):
            ax.plot([a[0], b[0]], [a[1], b[1]], ls="--" if gap else "-", color=colour, lw=1.2,
                    label=label("history gap" if gap else "history"))
        ax.plot(pts[:, 0], pts[:, 1], "o", ms=3, color=colour, label=label("observed" if tick.predicted[s] else "waiting (condition)"))
    for k in range(tick.paths.shape[0]):
        for p in range(tick.paths.shape[2]):
            xy = np.concatenate([hist[-1:, tick.predicted][:, p], tick.paths[k, :, p]])
            ax.plot(xy[:, 0], xy[:, 1], color="tab:orange", alpha=0.6**k, lw=1.5, label=label(f"prediction mode {k}"))
    for f in range(tick.fallback_paths.shape[1]):
        xy = tick.fallback_paths[:, f]
        ax.plot(xy[:, 0], xy[:, 1], "--", color="tab:gray", lw=1.2, label=label("fallback (not the model)"))
        ax.plot(xy[-1:, 0], xy[-1:, 1], "x", ms=5, color="tab:gray")  # a stationary one is this cross only
    if truth is not None and len(tick.ids):
        fut = truth.future(tick.keys, tick.stamp_ns)
        for p in range(fut.shape[1]):
            ax.plot(fut[:, p, 0], fut[:, p, 1], ":", color="tab:green", lw=1.2, label=label("ground truth"))
    if len(tick.obstacles):
        ax.plot(tick.obstacles[:, 0], tick.obstacles[:, 1], "s", ms=4, mfc="none", color="tab:red", label="obstacle nodes")
