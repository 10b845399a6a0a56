"""The latency rows of ``stgnit-bench`` (the default command; what a row is and how it is timed: the CLI's help,
:mod:`stgnit_ros.tools.bench`): a synthetic crowd fed through the node's own callbacks, each timer tick timed
end to end.

The network runs on the node's default backend (``onnxruntime``; ``--backend torch``
for the checkpoint in torch): with it the process never imports torch, so the peak
RSS is the node's. From ``CONCOURSE_N`` pedestrians on the crowd is a station
concourse: groups of ``CONCOURSE_GROUP`` walkers, each in its own square, 60 m apart
(more than ``scene_split_m``), so each group is a scene of its own; these rows run
with the map only, raise ``max_tracks`` / ``max_predicted_tracks`` to the crowd and
time ``big_ticks`` ticks.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from stgnit_ros.bench.crowd import Crowd, cells_near, crowd_map
from stgnit_ros.bench.cvm import CVMPredictor
from stgnit_ros.bench.machine import machine_header, peak_rss_mb, reset_peak_rss
from stgnit_ros.config import STEP_S, ModelConfig, StgnitConfig
from stgnit_ros.core.heap import freeze_startup_heap
from stgnit_ros.core.predictor import save_checkpoint
from stgnit_ros.core.service import PredictionService, ServiceConfig

MODELS = ("stgnit", "stgnit_first_pass", "cvm")
STAGES = ("buffers", "graph", "dbscan", "pass1", "obstacles", "pass2", "messages")
TRACKER_HZ = 10.0
#: Ticks run before timing starts: the histories fill (8 steps) and caches warm up.
WARMUP_TICKS = 10
#: From this many pedestrians on the crowd is a concourse of separate groups (map only).
CONCOURSE_N = 500
#: Walkers per group of the concourse.
CONCOURSE_GROUP = 250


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
    backend: str = "onnxruntime"
    scenes: float = 1.0
    #: The tick's CPU time in this thread (``time.thread_time``; with 1 thread all of it): what other processes on a
    #: busy machine inflate far less than the wall time.
    cpu_p50_ms: float = 0.0
    cpu_p99_ms: float = 0.0

    def result(self) -> dict[str, Any]:
        """The ``bench-results.json`` row."""
        return {"model": self.model, "n": self.n, "map": self.map, "threads": self.threads, "backend": self.backend,
                "p50_ms": round(self.p50_ms, 3), "p99_ms": round(self.p99_ms, 3), "peak_rss_mb": round(self.peak_rss_mb, 1),
                "cpu_p50_ms": round(self.cpu_p50_ms, 3), "cpu_p99_ms": round(self.cpu_p99_ms, 3)}


def make_service(model: str, model_path: Path, threads: int, radius: tuple[float, float] | None, min_tracks: int = 0,
                 backend: str = "onnxruntime", n: int = 0) -> PredictionService:
    """A service as the node builds it, for one benchmark model.

    ``radius``: edge radii (pedestrians, obstacles) applied from ``min_tracks`` tracks on; None = the node's defaults.
    ``n``: the crowd; above the node's caps (``max_tracks``, ``max_predicted_tracks``) they are raised to it.
    """
    base = ServiceConfig()
    config = ServiceConfig(model_path=str(model_path), inference_threads=threads, use_obstacles=model == "stgnit", backend=backend,
                           max_tracks=max(base.max_tracks, 2 * n), max_predicted_tracks=max(base.max_predicted_tracks, n))
    if radius is not None:
        config = replace(config, edge_radius=radius[0], obstacle_edge_radius=radius[1], edge_radius_min_tracks=min_tracks)
    if model == "cvm":
        service = PredictionService(replace(config, num_modes=1), CVMPredictor(), log=lambda level, text: None)  # type: ignore[arg-type]
        freeze_startup_heap()  # as from_config does
        return service
    return PredictionService.from_config(config, log=lambda level, text: None)


def run_row(model: str, n: int, with_map: bool, threads: int, ticks: int, model_path: Path, radius: tuple[float, float] | None,
            density: float, seed: int = 0, min_tracks: int = 0, backend: str = "onnxruntime") -> Row:
    """Time ``ticks`` timer ticks of one configuration (see the module docstring)."""
    from stgnit_ros.ros.callbacks import PredictorCallbacks
    from stgnit_ros.ros.messages import occupancy_grid_message, track_markers_message

    reset_peak_rss()
    service = make_service(model, model_path, threads, radius, min_tracks, backend, n)
    callbacks = PredictorCallbacks(service)
    crowd = Crowd(n, density, seed, group_size=CONCOURSE_GROUP if n >= CONCOURSE_N else None)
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
    latencies, cpu, model_ms, ingest_ms, obstacles, scenes = [], [], [], [], [], []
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
        t0, c0 = time.perf_counter(), time.thread_time()
        out = callbacks.on_tick(next_tick)
        dt, dc = time.perf_counter() - t0, time.thread_time() - c0
        next_tick += period
        if out is None:
            raise RuntimeError(f"tick failed: {dict(service.dropped)}")
        if k < WARMUP_TICKS:
            continue
        latencies.append(dt * 1e3)
        cpu.append(dc * 1e3)
        tm = callbacks.tick_timings
        for s in STAGES:
            stages[s].append(tm.get(s, 0.0) * 1e3)
        model_ms.append((tm.get("pass1", 0.0) + tm.get("pass2", 0.0)) * 1e3)
        obstacles.append(len(out[0].obstacles))
        scenes.append(out[0].scene_groups)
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
        backend="cvm" if model == "cvm" else service.predictor.backend, scenes=float(np.mean(scenes)),
        cpu_p50_ms=float(np.percentile(cpu, 50)), cpu_p99_ms=float(np.percentile(cpu, 99)),
    )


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


def _cell(r: Row | None) -> str:
    """``p50 / p99`` of a row."""
    return "-" if r is None else f"{r.p50_ms:.1f} / {r.p99_ms:.1f}"


def _ratio(r: Row | None, ref: Row | None, cpu: bool = False) -> str:
    """``p50 / p99`` of ``r`` as multiples of ``ref``'s (constant velocity in the same run); ``cpu``: of the CPU times."""
    if r is None or ref is None:
        return "-"
    if cpu:
        a50, a99, b50, b99 = r.cpu_p50_ms, r.cpu_p99_ms, ref.cpu_p50_ms, ref.cpu_p99_ms
    else:
        a50, a99, b50, b99 = r.p50_ms, r.p99_ms, ref.p50_ms, ref.p99_ms
    if b50 <= 0 or b99 <= 0:
        return "-"
    return f"{a50 / b50:.1f}x / {a99 / b99:.1f}x"


def format_table(rows: list[Row]) -> str:
    """The Markdown table: one line per (threads, map, n), the three models side by side, STGN-IT as multiples of CVM."""
    by = {(r.model, r.n, r.map, r.threads): r for r in rows}
    head = ("| threads | map | n | scenes | STGN-IT p50 / p99 ms | x CVM (p50 / p99) | CPU ms p50 / p99 | CPU x CVM | model-only p50 "
            "| first pass p50 / p99 | CVM p50 / p99 | peak RSS MB | obstacle nodes "
            "| shares: buffers / graph / DBSCAN / pass 1 / obstacles / pass 2 / messages |")
    lines = [head, "|" + "|".join(["---"] * (head.count("|") - 1)) + "|"]
    for thr, mp, n in sorted({(r.threads, r.map, r.n) for r in rows}):
        s, f, c = by.get(("stgnit", n, mp, thr)), by.get(("stgnit_first_pass", n, mp, thr)), by.get(("cvm", n, mp, thr))
        main = s or f or c
        shares = " / ".join(f"{100 * s.shares[k]:.0f}" for k in STAGES) + " %" if s else "-"
        lines.append(
            f"| {thr} | {'yes' if mp else 'no'} | {n} | {main.scenes:.0f} | {_cell(s)} | {_ratio(s, c)} "
            f"| {f'{s.cpu_p50_ms:.1f} / {s.cpu_p99_ms:.1f}' if s else '-'} | {_ratio(s, c, cpu=True)} "
            f"| {f'{s.model_p50_ms:.1f}' if s else '-'} | {_cell(f)} | {_cell(c)} | {main.peak_rss_mb:.0f} "
            f"| {f'{s.obstacle_nodes:.0f}' if s else '-'} | {shares} |"
        )
    return "\n".join(lines)


#: ``(pedestrians, p99 limit ms, p99 limit as a multiple of constant velocity's p99 in the same run)``, with the map.
GOALS = ((50, 15.0, 4.0), (200, 40.0, 5.0), (1000, 250.0, None))


def goals(rows: list[Row]) -> list[str]:
    """The speed goals (docs/speed.md), met or not, per thread count; and the growth from 200 to 1000 pedestrians."""
    out = []
    pick = {(r.model, r.n, r.threads): r for r in rows if r.map}
    for thr in sorted({r.threads for r in rows}):
        for n, limit, times in GOALS:
            s, c = pick.get(("stgnit", n, thr)), pick.get(("cvm", n, thr))
            if s is None:
                continue
            ok = s.p99_ms <= limit
            text = f"p99 {s.p99_ms:.1f} ms (goal <= {limit:g} ms"
            if times is not None and c is not None:
                ok = ok and s.p99_ms <= times * c.p99_ms
                text += f", <= {times:g}x CVM's {c.p99_ms:.1f} ms: {s.p99_ms / c.p99_ms:.1f}x"
            out.append(f"goal at {n} pedestrians with the map, {thr} thread(s): {text}): {'met' if ok else 'NOT met'}")
        a, b = pick.get(("stgnit", 200, thr)), pick.get(("stgnit", 1000, thr))
        if a is not None and b is not None:
            grow = b.p50_ms / a.p50_ms
            out.append(f"growth 200 -> 1000 pedestrians, {thr} thread(s): p50 x{grow:.2f} for x5 the pedestrians "
                       f"({'at most linear: met' if grow <= 5.0 else 'faster than linear: NOT met'})")
    return out


def resolve_model(path: Path | None, note: list[str]) -> Path:
    """The checkpoint to time: ``path``, else the node's default, else a random-init one of the default architecture."""
    if path is not None:
        return path
    default = ServiceConfig().resolved_model_path()
    if default.is_file():
        return default
    import tempfile

    import torch

    from stgnit_ros.core.model import STGNIT
    from stgnit_ros.learn.export import export_checkpoint

    tmp = Path(tempfile.mkdtemp(prefix="stgnit_bench_")) / "random.pt"
    torch.manual_seed(0)
    save_checkpoint(tmp, STGNIT(ModelConfig()), StgnitConfig(), {"note": "random init for the benchmark"})
    export_checkpoint(tmp, verify=False)
    note.append(f"{default} not found: timing a random-init model of the same architecture (latency does not depend on the weights)")
    return tmp


def radius_name(radius: tuple[float, float]) -> str:
    """``(10, 2)`` -> ``"10 m / obstacles 2 m"``; ``(0, 0)`` -> ``"none (fully connected)"``."""
    edge, obstacle = radius
    name = f"{edge:g} m" if edge else "none (fully connected)"
    return name if obstacle == edge else f"{name} / obstacles {obstacle:g} m"


def run_latency(out: Path, details: Path, ns: list[int], threads: list[int], models: list[str], ticks: int = 200,
                model_path: Path | None = None, radius: tuple[float, float] | None = None, min_tracks: int | None = None,
                density: float = 0.25, backend: str = "onnxruntime", big_ticks: int = 50) -> list[Row]:
    """The latency command: one :class:`Row` per (threads, map, n, model), printed as it comes, then the table, the
    growth fits and the goals; writes ``out`` (the rows) and ``details`` (rows, stage shares, header).

    ``radius``, ``min_tracks``: edge radii (pedestrians, obstacles) and from how many tracks on (None: the node's
    defaults); ``model_path`` None: the node's default model (or a random-init one of its architecture);
    ``backend``: the network's runtime; ``big_ticks``: timed ticks of the concourse rows (``CONCOURSE_N`` and more).
    """
    notes: list[str] = []
    model_path = resolve_model(model_path, notes)
    default = ServiceConfig()
    radius = radius if radius is not None else (default.edge_radius, default.obstacle_edge_radius)
    min_tracks = default.edge_radius_min_tracks if min_tracks is None else min_tracks
    header = machine_header() + [
        f"model: {model_path}; edge radius {radius_name(radius)} from {min_tracks} tracks on; "
        f"backend {backend}; crowd density {density:g} per m^2, 10 % whole-step occlusion gaps, 10 Hz tracker; {ticks} timed ticks "
        f"per row ({big_ticks} from {CONCOURSE_N} pedestrians on: a concourse of groups of {CONCOURSE_GROUP}, map only)",
        *notes,
    ]
    print("\n".join(header), flush=True)
    rows: list[Row] = []
    for thread_count in threads:
        for with_map in (False, True):
            for n in ns:
                if n >= CONCOURSE_N and not with_map:
                    continue
                for model in models:
                    row = run_row(model, n, with_map, thread_count, big_ticks if n >= CONCOURSE_N else ticks, model_path, radius,
                                  density, min_tracks=min_tracks, backend=backend)
                    rows.append(row)
                    near = f", {row.cells_near_paths} occupied cells near the paths" if row.cells_near_paths else ""
                    print(f"  {model:17s} n={n:4d} map={'yes' if with_map else 'no ':3s} threads={thread_count}: p50 {row.p50_ms:7.1f} ms, "
                          f"p99 {row.p99_ms:7.1f} ms, peak RSS {row.peak_rss_mb:.0f} MB{near}", flush=True)
    load = os.getloadavg()
    end = f"load average (1, 5, 15 min): {load[0]:.2f}, {load[1]:.2f}, {load[2]:.2f} (this benchmark's own 2-thread rows count in it)"
    print(f"at the end: {end}")
    print()
    print(format_table(rows))
    print()
    for thr in threads:
        for mp in (False, True):
            sel = [r for r in rows if r.model == "stgnit" and r.map == mp and r.threads == thr]
            if sel:
                fit = growth_fit(np.array([r.n for r in sel], float), np.array([r.p50_ms for r in sel]))
                print(f"cost growth, STGN-IT, map {'yes' if mp else 'no'}, {thr} thread(s): {fit}")
    for line in goals(rows):
        print(line)
    out.write_text(json.dumps([r.result() for r in rows], indent=1) + "\n")
    report = {"header": header + [f"at the end: {end}"], "rows": [r.__dict__ for r in rows]}
    details.parent.mkdir(parents=True, exist_ok=True)
    details.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {out} and {details}")
    return rows
