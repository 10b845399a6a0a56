"""``stgnit-bench``: how long the predictor node's timer tick takes, and what edge radii cost and give.

Latency (the default command)::

    stgnit-bench                                  # 200 ticks per row, every row; prints the table
    stgnit-bench --ticks 20 --n 50,200 --threads 1  # a quick look

One row = one (model, pedestrians, map, torch threads): a synthetic crowd of
``n`` walkers (density ``--density``, 10 Hz tracker with whole-step occlusion
gaps) is fed through the node's own callbacks (``PredictorCallbacks``, real
``MarkerArray`` / ``OccupancyGrid`` messages) in simulated time, and each timer
tick is timed end to end: buffers -> both passes -> both output messages built.
Models: ``stgnit`` (two passes, the node's default settings), ``stgnit_first_pass``
(``use_obstacles`` off) and ``cvm`` (the constant-velocity baseline, one mode,
behind the same service). With ``map`` a grid of pillars and walls is sent
first (the header reports how many occupied cells lie near the first-pass
paths). Peak RSS is the process's peak resident memory during the row
(``VmHWM``, reset per row). Writes ``bench-results.json`` (the rows) and
``bench-details.json`` (the rows plus model-only latency and the share of each
stage).

Edge radius (accuracy and latency)::

    stgnit-bench radius --scene univ --max-windows 300 --radii 0,10,10/2,6/2,4/2

evaluates one trained checkpoint on an ETH/UCY test scene (the evaluation's
windows and minADE_3 / minFDE_3) with the edge radius overridden at inference
(0 = fully connected), and times a tick at 50 and 200 pedestrians for each.

Flood (issue 11 item 2: junk traffic must not evict real people nor unbound the tick)::

    stgnit-bench flood --seconds 20 --junk 2000 --junk-hz 30 --caps 100,200,400 --max-tracks 500,5000

six walkers from a 2.5 Hz tracker (namespace ``people``) and a second source of
``--junk`` markers per message at ``--junk-hz`` with fresh ids (namespace
``junk``, random positions around the walkers), both as MarkerArrays through
the node's callbacks; per (max_tracks, max_predicted_tracks): tick p50 / p99,
deadline misses (ticks longer than a period), the junk message's ingest p50,
the share of outputs with all six walkers predicted once their history filled,
and the counters.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from stgnit_ros.config import STEP_S, T_PRED, ModelConfig, StgnitConfig
from stgnit_ros.core.baselines import cvm
from stgnit_ros.core.history import prediction_condition
from stgnit_ros.core.obstacles import ObstacleNodes, OccupancyMap
from stgnit_ros.core.predictor import Prediction, TwoPassPredictor, save_checkpoint
from stgnit_ros.core.service import PredictionService, ServiceConfig, freeze_startup_heap

MODELS = ("stgnit", "stgnit_first_pass", "cvm")
STAGES = ("buffers", "graph", "dbscan", "pass1", "obstacles", "pass2", "messages")
TRACKER_HZ = 10.0
MAP_RESOLUTION = 0.1
#: Ticks run before timing starts: the histories fill (8 steps) and caches warm up.
WARMUP_TICKS = 10


# --- machine ---------------------------------------------------------------------------------------------------------------------


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def machine_header() -> list[str]:
    """Lines describing the machine and how busy it is now."""
    load = os.getloadavg()
    cores = os.cpu_count() or 1
    return [
        f"machine: {cpu_model()}, {cores} logical cores; Python {platform.python_version()}, torch {torch.__version__}",
        f"load average (1, 5, 15 min): {load[0]:.2f}, {load[1]:.2f}, {load[2]:.2f} on {cores} cores"
        + ("  ** BUSY: other processes compete for the CPU, figures are pessimistic **" if load[0] > 0.5 * cores else ""),
        f"date: {time.strftime('%Y-%m-%d %H:%M:%S %Z')}",
    ]


def reset_peak_rss() -> bool:
    """Reset the kernel's peak-RSS mark of this process (Linux ``clear_refs``); False if not possible."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def peak_rss_mb() -> float:
    """Peak resident memory of this process (MiB) since the last reset."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


# --- a constant-velocity model behind the service ---------------------------------------------------------------------------------


class CVMPredictor:
    """The constant-velocity baseline with :class:`TwoPassPredictor`'s interface (one mode, no passes)."""

    num_modes = 1

    def __init__(self) -> None:
        self.config = StgnitConfig(model=ModelConfig(num_modes=1))
        self.timings: dict[str, float] = {}

    def predict(self, history: np.ndarray, obstacle_nodes: ObstacleNodes | None = None, use_obstacles: bool = True) -> Prediction:
        """``history [T_obs, N, 2]`` -> :class:`Prediction` with ``[1, T_pred, N, 2]`` paths."""
        t = time.perf_counter()
        predicted = prediction_condition(history)
        paths = cvm(history, T_PRED)
        paths[:, :, ~predicted] = np.nan
        self.timings = {"pass1": time.perf_counter() - t}
        return Prediction(paths, predicted, np.zeros((0, 2)), paths)

    def predict_many(self, histories: list[np.ndarray], obstacle_nodes: list[ObstacleNodes | None] | None = None,
                     predicts: list[np.ndarray] | None = None, use_obstacles: bool = True) -> list[Prediction]:
        """Many scenes, as :meth:`TwoPassPredictor.predict_many` (``predicts [N_i]``: default the condition)."""
        t = time.perf_counter()
        out = []
        for k, history in enumerate(histories):
            predicted = prediction_condition(history) if predicts is None else np.asarray(predicts[k], dtype=bool)
            paths = cvm(history, T_PRED)
            paths[:, :, ~predicted] = np.nan
            out.append(Prediction(paths, predicted, np.zeros((0, 2)), paths))
        self.timings = {"pass1": time.perf_counter() - t}
        return out


# --- a synthetic crowd and map ------------------------------------------------------------------------------------------------------


class Crowd:
    """``n`` walkers in a square of side ``sqrt(n / density)`` m, reflected at its edges.

    Speeds about 1.2 m/s with slow random turns; each walker is occluded for a
    whole 0.4 s step with probability ``gap_prob`` (so histories have gaps).
    """

    def __init__(self, n: int, density: float, seed: int, gap_prob: float = 0.1) -> None:
        self.rng = np.random.default_rng(seed)
        self.n = n
        self.side = math.sqrt(n / density)
        self.pos = self.rng.uniform(0.0, self.side, (n, 2))
        heading = self.rng.uniform(0.0, 2 * np.pi, n)
        speed = np.clip(self.rng.normal(1.2, 0.25, n), 0.3, 2.0)
        self.vel = np.stack([np.cos(heading), np.sin(heading)], axis=1) * speed[:, None]
        self.gap_prob = gap_prob
        self.hidden = np.zeros(n, dtype=bool)

    def step(self, dt: float) -> None:
        turn = self.rng.normal(0.0, 0.15 * math.sqrt(dt), self.n)
        c, s = np.cos(turn), np.sin(turn)
        self.vel = np.stack([c * self.vel[:, 0] - s * self.vel[:, 1], s * self.vel[:, 0] + c * self.vel[:, 1]], axis=1)
        self.pos += self.vel * dt
        low, high = self.pos < 0.0, self.pos > self.side
        self.pos = np.where(low, -self.pos, np.where(high, 2 * self.side - self.pos, self.pos))
        self.vel = np.where(low | high, -self.vel, self.vel)

    def new_step(self) -> None:
        """A new 0.4 s step begins: draw who is occluded during it."""
        self.hidden = self.rng.random(self.n) < self.gap_prob

    def visible(self) -> tuple[np.ndarray, np.ndarray]:
        """``([V] ids, [V, 2] positions)`` of the walkers seen now."""
        ids = np.flatnonzero(~self.hidden)
        return ids, self.pos[ids]


def crowd_map(side: float, seed: int, frame_id: str = "map") -> OccupancyMap:
    """Pillars (0.3 m squares, one per 4 m^2) and a wall around a ``side`` m square, at 0.1 m cells."""
    rng = np.random.default_rng(seed + 1)
    margin = 2.0
    cells = int(math.ceil((side + 2 * margin) / MAP_RESOLUTION))
    occ = np.zeros((cells, cells), dtype=bool)
    occ[:3], occ[-3:], occ[:, :3], occ[:, -3:] = True, True, True, True
    n_pillars = max(8, int(side * side / 4.0))
    rc = rng.integers(int(margin / MAP_RESOLUTION), cells - int(margin / MAP_RESOLUTION) - 3, (n_pillars, 2))
    rows = (rc[:, 0, None] + np.arange(3)[None]).repeat(3, axis=1)
    cols = np.tile(rc[:, 1, None] + np.arange(3)[None], (1, 3))
    occ[rows.reshape(-1), cols.reshape(-1)] = True
    return OccupancyMap(occ, MAP_RESOLUTION, np.array([-margin, -margin]), frame_id)


def cells_near(grid: OccupancyMap, points: np.ndarray, distance: float) -> int:
    """Occupied cells of ``grid`` within ``distance`` of any of ``points [P, 2]``."""
    from scipy.spatial import cKDTree

    pts = points[np.isfinite(points).all(axis=1)]
    centres = grid.cell_centres()
    if len(pts) == 0 or len(centres) == 0:
        return 0
    d, _ = cKDTree(pts).query(centres, distance_upper_bound=distance)
    return int((d <= distance).sum())


# --- one latency row ---------------------------------------------------------------------------------------------------------------


@dataclass
class Row:
    model: str
    n: int
    map: bool
    threads: int
    p50_ms: float
    p99_ms: float
    peak_rss_mb: float
    model_p50_ms: float
    shares: dict[str, float]
    stage_p50_ms: dict[str, float]
    ingest_p50_ms: float
    obstacle_nodes: float
    cells_near_paths: int
    edge_radius: float
    obstacle_edge_radius: float
    edge_radius_min_tracks: int
    ticks: int

    def result(self) -> dict[str, Any]:
        """The ``bench-results.json`` row."""
        return {"model": self.model, "n": self.n, "map": self.map, "threads": self.threads,
                "p50_ms": round(self.p50_ms, 3), "p99_ms": round(self.p99_ms, 3), "peak_rss_mb": round(self.peak_rss_mb, 1)}


def make_service(model: str, model_path: Path, threads: int, radius: tuple[float, float] | None, min_tracks: int = 0) -> PredictionService:
    """A service as the node builds it, for one benchmark model.

    ``radius``: edge radii (pedestrians, obstacles) applied from ``min_tracks`` tracks on; None = the node's defaults.
    """
    config = ServiceConfig(model_path=str(model_path), torch_threads=threads, use_obstacles=model == "stgnit")
    if radius is not None:
        config = replace(config, edge_radius=radius[0], obstacle_edge_radius=radius[1], edge_radius_min_tracks=min_tracks)
    if model == "cvm":
        service = PredictionService(replace(config, num_modes=1), CVMPredictor(), log=lambda level, text: None)  # type: ignore[arg-type]
        freeze_startup_heap()  # as from_config does
        return service
    return PredictionService.from_config(config, log=lambda level, text: None)


def run_row(model: str, n: int, with_map: bool, threads: int, ticks: int, model_path: Path, radius: tuple[float, float] | None,
            density: float, seed: int = 0, min_tracks: int = 0) -> Row:
    """Time ``ticks`` timer ticks of one configuration (see the module docstring)."""
    from stgnit_ros.ros.callbacks import PredictorCallbacks
    from stgnit_ros.ros.messages import occupancy_grid_message, track_markers_message

    torch.set_num_threads(threads)
    reset_peak_rss()
    service = make_service(model, model_path, threads, radius, min_tracks)
    callbacks = PredictorCallbacks(service)
    crowd = Crowd(n, density, seed)
    period = service.config.period_ns
    delay = round(service.config.tick_delay_s * 1e9)
    t_ns = 1_000_000_000_000
    grid = crowd_map(crowd.side, seed) if with_map else None
    if grid is not None:
        callbacks.on_map(occupancy_grid_message(grid, t_ns), t_ns)
    msg_dt = round(1e9 / TRACKER_HZ)
    per_tick = round(period / msg_dt)
    step_ns = round(STEP_S * 1e9)
    next_tick = t_ns + delay
    latencies, model_ms, ingest_ms, obstacles = [], [], [], []
    stages: dict[str, list[float]] = {s: [] for s in STAGES}
    near = 0
    for k in range(WARMUP_TICKS + ticks):
        for _ in range(per_tick):
            if (t_ns // step_ns) != ((t_ns + msg_dt) // step_ns):
                crowd.new_step()
            t_ns += msg_dt
            crowd.step(msg_dt * 1e-9)
            ids, pos = crowd.visible()
            msg = track_markers_message(ids, pos, "map", t_ns)
            t0 = time.perf_counter()
            callbacks.on_tracks(msg, t_ns)
            ingest_ms.append((time.perf_counter() - t0) * 1e3)
        t0 = time.perf_counter()
        out = callbacks.on_tick(next_tick)
        dt = time.perf_counter() - t0
        next_tick += period
        if out is None:
            raise RuntimeError(f"tick failed: {dict(service.dropped)}")
        if k < WARMUP_TICKS:
            continue
        latencies.append(dt * 1e3)
        tm = callbacks.tick_timings
        for s in STAGES:
            stages[s].append(tm.get(s, 0.0) * 1e3)
        model_ms.append((tm.get("pass1", 0.0) + tm.get("pass2", 0.0)) * 1e3)
        obstacles.append(len(out[0].obstacles))
        if k == WARMUP_TICKS and grid is not None and model == "stgnit":
            first = service.predictor.predict(out[0].history, None, use_obstacles=False).paths
            near = cells_near(grid, first.reshape(-1, 2), service.config.obstacle_distance)
    lat = np.asarray(latencies)
    total = float(np.sum(lat))
    shares = {s: float(np.sum(v)) / total for s, v in stages.items()}
    shares["other"] = max(0.0, 1.0 - sum(shares.values()))
    return Row(
        model=model, n=n, map=with_map, threads=threads,
        p50_ms=float(np.percentile(lat, 50)), p99_ms=float(np.percentile(lat, 99)), peak_rss_mb=peak_rss_mb(),
        model_p50_ms=float(np.percentile(model_ms, 50)), shares=shares,
        stage_p50_ms={s: float(np.percentile(v, 50)) for s, v in stages.items()},
        ingest_p50_ms=float(np.percentile(ingest_ms, 50)), obstacle_nodes=float(np.mean(obstacles)), cells_near_paths=near,
        edge_radius=service.config.edge_radius, obstacle_edge_radius=service.config.obstacle_edge_radius,
        edge_radius_min_tracks=service.config.edge_radius_min_tracks, ticks=len(lat),
    )


# --- reporting ---------------------------------------------------------------------------------------------------------------------


def growth_fit(ns: np.ndarray, ms: np.ndarray) -> str:
    """``ms ~ a + b n + c n^2`` least squares, and the log-log slope between the two largest n."""
    if len(ns) < 3:
        return "too few sizes for a fit"
    coef, *_ = np.linalg.lstsq(np.stack([np.ones_like(ns), ns, ns**2], axis=1), ms, rcond=None)
    order = np.argsort(ns)
    n1, n2 = ns[order[-2]], ns[order[-1]]
    m1, m2 = ms[order[-2]], ms[order[-1]]
    slope = math.log(m2 / m1) / math.log(n2 / n1) if m1 > 0 and m2 > 0 else float("nan")
    return f"p50 ~ {coef[0]:.2f} + {coef[1]:.4f} n + {coef[2]:.6f} n^2 ms; growth exponent {slope:.2f} between n = {n1:g} and {n2:g}"


def _cell(r: Row | None, ref: float | None) -> str:
    """``p50 / p99`` of a row, and its p50 as a multiple of ``ref``."""
    if r is None:
        return "-"
    x = f" ({r.p50_ms / ref:.2f}x)" if ref else ""
    return f"{r.p50_ms:.1f} / {r.p99_ms:.1f}{x}"


def format_table(rows: list[Row]) -> str:
    """The Markdown table: one line per (threads, map, n), the three models side by side."""
    by = {(r.model, r.n, r.map, r.threads): r for r in rows}
    head = ("| threads | map | n | STGN-IT p50 / p99 ms | model-only p50 | first pass p50 / p99 (x of STGN-IT) | CVM p50 / p99 (x) "
            "| peak RSS MB | obstacle nodes | shares: buffers / graph / DBSCAN / pass 1 / obstacles / pass 2 / messages |")
    lines = [head, "|" + "|".join(["---"] * (head.count("|") - 1)) + "|"]
    for thr, mp, n in sorted({(r.threads, r.map, r.n) for r in rows}):
        s, f, c = by.get(("stgnit", n, mp, thr)), by.get(("stgnit_first_pass", n, mp, thr)), by.get(("cvm", n, mp, thr))
        ref = s.p50_ms if s else None
        main = s or f or c
        shares = " / ".join(f"{100 * s.shares[k]:.0f}" for k in STAGES) + " %" if s else "-"
        lines.append(
            f"| {thr} | {'yes' if mp else 'no'} | {n} | {_cell(s, None)} | {f'{s.model_p50_ms:.1f}' if s else '-'} | {_cell(f, ref)} "
            f"| {_cell(c, ref)} | {main.peak_rss_mb:.0f} | {f'{s.obstacle_nodes:.0f}' if s else '-'} | {shares} |"
        )
    return "\n".join(lines)


def goals(rows: list[Row]) -> list[str]:
    out = []
    for n, goal in ((50, 50.0), (200, 250.0)):
        for thr in sorted({r.threads for r in rows}):
            r = next((r for r in rows if r.model == "stgnit" and r.n == n and r.map and r.threads == thr), None)
            if r is not None:
                verdict = "met" if r.p99_ms <= goal else "NOT met"
                out.append(f"goal p99 <= {goal:.0f} ms at {n} pedestrians with the map, {thr} thread(s): {r.p99_ms:.1f} ms, {verdict}")
    return out


def resolve_model(path: Path | None, note: list[str]) -> Path:
    """The checkpoint to time: ``path``, else the node's default, else a random-init one of the default architecture."""
    if path is not None:
        return path
    default = ServiceConfig().resolved_model_path()
    if default.is_file():
        return default
    import tempfile

    from stgnit_ros.core.model import STGNIT

    tmp = Path(tempfile.mkdtemp(prefix="stgnit_bench_")) / "random.pt"
    torch.manual_seed(0)
    save_checkpoint(tmp, STGNIT(ModelConfig()), StgnitConfig(), {"note": "random init for the benchmark"})
    note.append(f"{default} not found: timing a random-init model of the same architecture (latency does not depend on the weights)")
    return tmp


def latency_main(args: argparse.Namespace) -> int:
    notes: list[str] = []
    model_path = resolve_model(args.model_path, notes)
    default = ServiceConfig()
    radius = args.edge_radius[0] if args.edge_radius else (default.edge_radius, default.obstacle_edge_radius)
    min_tracks = default.edge_radius_min_tracks if args.min_tracks is None else args.min_tracks
    header = machine_header() + [
        f"model: {model_path}; edge radius {radius_name(radius)} from {min_tracks} tracks on; "
        f"crowd density {args.density:g} per m^2, 10 % whole-step occlusion gaps, 10 Hz tracker; {args.ticks} timed ticks per row",
        *notes,
    ]
    print("\n".join(header), flush=True)
    rows: list[Row] = []
    for threads in args.threads:
        for with_map in (False, True):
            for n in args.n:
                for model in args.models:
                    row = run_row(model, n, with_map, threads, args.ticks, model_path, radius, args.density, min_tracks=min_tracks)
                    rows.append(row)
                    near = f", {row.cells_near_paths} occupied cells near the paths" if row.cells_near_paths else ""
                    print(f"  {model:17s} n={n:3d} map={'yes' if with_map else 'no ':3s} threads={threads}: p50 {row.p50_ms:7.1f} ms, "
                          f"p99 {row.p99_ms:7.1f} ms, peak RSS {row.peak_rss_mb:.0f} MB{near}", flush=True)
    load = os.getloadavg()
    end = f"load average (1, 5, 15 min): {load[0]:.2f}, {load[1]:.2f}, {load[2]:.2f} (this benchmark's own 2-thread rows count in it)"
    print(f"at the end: {end}")
    print()
    print(format_table(rows))
    print()
    for thr in args.threads:
        for mp in (False, True):
            sel = [r for r in rows if r.model == "stgnit" and r.map == mp and r.threads == thr]
            if sel:
                fit = growth_fit(np.array([r.n for r in sel], float), np.array([r.p50_ms for r in sel]))
                print(f"cost growth, STGN-IT, map {'yes' if mp else 'no'}, {thr} thread(s): {fit}")
    for line in goals(rows):
        print(line)
    args.out.write_text(json.dumps([r.result() for r in rows], indent=1) + "\n")
    details = {"header": header + [f"at the end: {end}"], "rows": [r.__dict__ for r in rows]}
    args.details.parent.mkdir(parents=True, exist_ok=True)
    args.details.write_text(json.dumps(details, indent=1) + "\n")
    print(f"wrote {args.out} and {args.details}")
    return 0


# --- edge radius: accuracy on the evaluation ----------------------------------------------------------------------------------------


def radius_main(args: argparse.Namespace) -> int:
    from stgnit_ros.core.metrics import ErrorTally, min_ade_fde
    from stgnit_ros.data.eth_ucy import load_test_recordings, windows
    from stgnit_ros.tools.evaluate import model_path as eval_model_path
    from stgnit_ros.weights import weights_dir

    path = args.model_path or eval_model_path(args.weights or weights_dir(), "stgnit", args.scene)
    if not path.is_file():
        print(f"checkpoint {path} not found (train it, or give --model-path / --weights)", file=sys.stderr)
        return 1
    torch.set_num_threads(args.threads)
    predictor = TwoPassPredictor.load(path)
    trained = predictor.config.model.edge_radius
    print("\n".join(machine_header()))
    print(f"checkpoint {path} (trained with edge_radius {trained}); scene {args.scene}, first {args.max_windows} windows per condition; "
          f"radii applied to windows with at least {args.min_tracks} pedestrians")
    recs = load_test_recordings(args.data_root, args.scene)
    base = predictor.config
    results = []
    for cond in args.conditions:
        ws = [w for r in recs for w in windows(r, cond)][: args.max_windows]
        cache: dict[int, ObstacleNodes] = {}
        nodes = []
        for w in ws:
            if w.grid is not None and id(w.grid) not in cache:
                cache[id(w.grid)] = ObstacleNodes(w.grid, base.obstacles)
            nodes.append(cache.get(id(w.grid)) if w.grid is not None else None)
        n_nodes = np.array([w.history.shape[1] for w in ws])
        for radius in args.radii:
            edge, obstacle = radius
            node = ServiceConfig(edge_radius=edge, obstacle_edge_radius=obstacle, edge_radius_min_tracks=args.min_tracks)
            predictor.config = replace(base, model=replace(base.model, **node.graph_limits()))  # as the node (and run_row) set them
            t = time.perf_counter()
            preds = predictor.predict_many([w.history for w in ws], nodes, [w.predict for w in ws])
            secs = time.perf_counter() - t
            tally = ErrorTally()
            for w, p in zip(ws, preds):
                ade, fde = min_ade_fde(p.paths[:, :, w.scored], w.future[:, w.scored])
                tally.add(ade, fde)
            results.append({"condition": cond, "radius": radius, "ade": tally.ade, "fde": tally.fde, "n": tally.n,
                            "ms_per_window": 1e3 * secs / max(len(ws), 1), "mean_nodes": float(n_nodes.mean())})
    predictor.config = base
    lat = {}
    for radius in args.radii:
        for n in args.latency_n:
            lat[(radius, n)] = run_row("stgnit", n, True, args.threads, args.latency_ticks, path, radius, args.density,
                                       min_tracks=args.min_tracks)
    print()
    print("| condition | edge radius | minADE_3 / minFDE_3 (m) | change vs fully connected | eval ms per window |"
          + "".join(f" tick p50 / p99 ms, n={n}, map |" for n in args.latency_n))
    print("|---|---|---|---|---|" + "---|" * len(args.latency_n))
    for r in results:
        full = next(x for x in results if x["condition"] == r["condition"] and x["radius"] == (0, 0)) if (0, 0) in args.radii else None
        change = f"{100 * (r['ade'] / full['ade'] - 1):+.1f} % / {100 * (r['fde'] / full['fde'] - 1):+.1f} %" if full else "-"
        name = radius_name(r["radius"])
        ticks = "".join(f" {lat[(r['radius'], n)].p50_ms:.1f} / {lat[(r['radius'], n)].p99_ms:.1f} |" for n in args.latency_n)
        print(f"| {r['condition']} | {name} | {r['ade']:.3f} / {r['fde']:.3f} ({r['n']}) | {change} | {r['ms_per_window']:.1f} |{ticks}")
    if args.out:
        args.out.write_text(json.dumps({"checkpoint": str(path), "scene": args.scene, "header": machine_header(), "accuracy": results,
                                        "latency": [{"radius": k[0], "n": k[1], "p50_ms": v.p50_ms, "p99_ms": v.p99_ms}
                                                    for k, v in lat.items()]}, indent=1) + "\n")
        print(f"wrote {args.out}")
    return 0


# --- flood: junk traffic next to real walkers ---------------------------------------------------------------------------------------


def flood_row(model_path: Path, max_tracks: int, cap: int, junk: int, junk_hz: float, seconds: float, threads: int,
              seed: int = 0) -> dict[str, Any]:
    """One flood configuration (see the module docstring)."""
    from stgnit_ros.ros.callbacks import PredictorCallbacks
    from stgnit_ros.ros.messages import track_markers_message

    torch.set_num_threads(threads)
    config = ServiceConfig(model_path=str(model_path), torch_threads=threads, max_tracks=max_tracks, max_predicted_tracks=cap)
    service = PredictionService.from_config(config, log=lambda level, text: None)
    callbacks = PredictorCallbacks(service)
    rng = np.random.default_rng(seed)
    junk_msg = track_markers_message(np.arange(junk), np.zeros((junk, 2)), "map", 0, namespace="junk")
    period, delay = service.config.period_ns, round(service.config.tick_delay_s * 1e9)
    t0 = 1_000_000_000_000
    events = [(t0 + round(k * 1e9 / junk_hz), "junk") for k in range(int(seconds * junk_hz))]
    events += [(t0 + k * period, "walkers") for k in range(int(seconds * 1e9 / period))]
    events += [(t0 + k * period + delay, "tick") for k in range(int(seconds * 1e9 / period))]
    next_id = 100_000
    ticks, ingest, full = [], [], []
    first_full = None
    for t, kind in sorted(events, key=lambda e: (e[0], e[1] != "tick")):
        if kind == "junk":
            pos = rng.uniform(-30.0, 30.0, (junk, 2))
            for m, (x, y) in zip(junk_msg.markers, pos.tolist()):
                m.id, m.pose.position.x, m.pose.position.y = next_id, x, y
                next_id += 1
                m.header.stamp.sec, m.header.stamp.nanosec = t // 1_000_000_000, t % 1_000_000_000
            start = time.perf_counter()
            callbacks.on_tracks(junk_msg, t)
            ingest.append((time.perf_counter() - start) * 1e3)
        elif kind == "walkers":
            s = (t - t0) / 1e9
            pos = np.stack([1.0 * s + 1.5 * np.arange(6), 0.3 * s - 1.2 * np.arange(6)], axis=1)
            callbacks.on_tracks(track_markers_message(np.arange(6), pos, "map", t), t)
        else:
            start = time.perf_counter()
            out = callbacks.on_tick(t)
            dt = time.perf_counter() - start
            ticks.append(dt * 1e3)
            n_people = sum(1 for k in out[0].keys if k[0] == "people") if out is not None else 0
            if n_people == 6 and first_full is None:
                first_full = len(ticks)
            full.append(n_people == 6)
    lat = np.asarray(ticks)
    after = full[first_full:] if first_full is not None else []
    return {
        "max_tracks": max_tracks, "max_predicted_tracks": cap, "junk_per_message": junk, "junk_hz": junk_hz, "seconds": seconds,
        "tick_p50_ms": float(np.percentile(lat, 50)), "tick_p99_ms": float(np.percentile(lat, 99)),
        "ticks_over_period": int((lat > period / 1e6).sum()), "ticks": len(lat),
        "junk_ingest_p50_ms": float(np.percentile(ingest, 50)),
        "walkers_all_predicted": f"{sum(after)} of {len(after)} outputs after the first with all six (tick {first_full})",
        "dropped": dict(service.dropped), "skipped": {k: v for k, v in service.skipped.items() if v},
        "tracks_held_at_end": len(service.buffers),
    }


def flood_main(args: argparse.Namespace) -> int:
    notes: list[str] = []
    model_path = resolve_model(args.model_path, notes)
    print("\n".join(machine_header() + [f"model: {model_path}", *notes]), flush=True)
    rows = []
    print("| max_tracks | max_predicted_tracks | tick p50 / p99 ms | ticks > period | junk ingest p50 ms | walkers | counters |")
    print("|---|---|---|---|---|---|---|")
    for max_tracks in args.max_tracks:
        for cap in args.caps:
            r = flood_row(model_path, max_tracks, cap, args.junk, args.junk_hz, args.seconds, args.threads)
            rows.append(r)
            counters = ", ".join(f"{k} {v}" for k, v in sorted(r["dropped"].items()))
            print(f"| {max_tracks} | {cap} | {r['tick_p50_ms']:.1f} / {r['tick_p99_ms']:.1f} | {r['ticks_over_period']} of {r['ticks']} "
                  f"| {r['junk_ingest_p50_ms']:.1f} | {r['walkers_all_predicted']} | {counters} |", flush=True)
    if args.out:
        args.out.write_text(json.dumps({"header": machine_header(), "rows": rows}, indent=1) + "\n")
        print(f"wrote {args.out}")
    return 0


def _ints(text: str) -> list[int]:
    return [int(v) for v in text.split(",") if v]


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",") if v]


def _radii(text: str) -> list[tuple[float, float]]:
    """``"0,10,10/2"`` -> ``[(0, 0), (10, 10), (10, 2)]`` (pedestrian pairs, pedestrian-obstacle pairs; metres, 0 = none)."""
    pairs = []
    for item in text.split(","):
        if item:
            edge, _, obstacle = item.partition("/")
            pairs.append((float(edge), float(obstacle or edge)))
    return pairs


def radius_name(radius: tuple[float, float]) -> str:
    """``(10, 2)`` -> ``"10 m / obstacles 2 m"``; ``(0, 0)`` -> ``"none (fully connected)"``."""
    edge, obstacle = radius
    name = f"{edge:g} m" if edge else "none (fully connected)"
    return name if obstacle == edge else f"{name} / obstacles {obstacle:g} m"


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "radius":
        from stgnit_ros.data.eth_ucy import default_data_root

        p = argparse.ArgumentParser(prog="stgnit-bench radius", description="accuracy and latency of edge radii (see stgnit-bench -h)")
        p.add_argument("--data-root", type=Path, default=default_data_root())
        p.add_argument("--scene", default="univ")
        p.add_argument("--max-windows", type=int, default=300)
        p.add_argument("--conditions", type=lambda s: s.split(","), default=["p", "p-c"])
        p.add_argument("--radii", type=_radii, default=_radii("0,10,10/2,6/2,4/2"),
                       help="edge radii in metres, 0 = fully connected; 'r/o': r for pedestrian pairs, o for pedestrian-obstacle pairs")
        p.add_argument("--weights", type=Path, help="folder with stgnit_<scene>.pt (default: the shipped weights)")
        p.add_argument("--model-path", type=Path, help="checkpoint (overrides --weights)")
        p.add_argument("--threads", type=int, default=1)
        p.add_argument("--min-tracks", type=int, default=0, help="the radii apply to windows with at least this many pedestrians")
        p.add_argument("--latency-n", type=_ints, default=[50, 200], help="pedestrians of the timed ticks ('' = none)")
        p.add_argument("--latency-ticks", type=int, default=50)
        p.add_argument("--density", type=float, default=0.25)
        p.add_argument("--out", type=Path, help="write the figures as JSON")
        return radius_main(p.parse_args(argv[1:]))
    if argv and argv[0] == "flood":
        p = argparse.ArgumentParser(prog="stgnit-bench flood", description="junk traffic next to real walkers (see stgnit-bench -h)")
        p.add_argument("--seconds", type=float, default=20.0)
        p.add_argument("--junk", type=int, default=2000, help="junk markers per message (fresh ids)")
        p.add_argument("--junk-hz", type=float, default=30.0)
        p.add_argument("--caps", type=_ints, default=[100, 200, 400], help="max_predicted_tracks values")
        p.add_argument("--max-tracks", type=_ints, default=[500, 5000])
        p.add_argument("--threads", type=int, default=1)
        p.add_argument("--model-path", type=Path, help="checkpoint (default: the node's default model)")
        p.add_argument("--out", type=Path, help="write the rows as JSON")
        return flood_main(p.parse_args(argv[1:]))
    p = argparse.ArgumentParser(prog="stgnit-bench", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ticks", type=int, default=200, help="timed ticks per row (after warm-up)")
    p.add_argument("--n", type=_ints, default=[10, 25, 50, 100, 200], help="tracked pedestrians per row")
    p.add_argument("--threads", type=_ints, default=[1, 2], help="torch threads")
    p.add_argument("--models", type=lambda s: s.split(","), default=list(MODELS))
    p.add_argument("--model-path", type=Path, help="checkpoint (default: the node's default model)")
    p.add_argument("--edge-radius", type=_radii, help="m, 0 = fully connected, 'r/o' as in 'radius --radii' (default: the node's defaults)")
    p.add_argument("--min-tracks", type=int, help="the radii apply from this many tracks on (default: the node's default)")
    p.add_argument("--density", type=float, default=0.25, help="pedestrians per m^2")
    p.add_argument("--out", type=Path, default=Path("bench-results.json"))
    p.add_argument("--details", type=Path, default=Path("bench-details.json"))
    args = p.parse_args(argv)
    unknown = set(args.models) - set(MODELS)
    if unknown:
        p.error(f"unknown models {sorted(unknown)}; choose from {MODELS}")
    return latency_main(args)


if __name__ == "__main__":
    raise SystemExit(main())
