"""``stgnit-bench flood``: junk traffic next to real walkers.

Flood (junk traffic must not evict real people nor unbound the tick)::

    stgnit-bench flood --seconds 20 --junk 2000 --junk-hz 30 --caps 100,200,400 --max-tracks 500,5000

six walkers from a 2.5 Hz tracker (namespace ``people``) and a second source of
``--junk`` markers per message at ``--junk-hz`` with fresh ids (namespace
``junk``, random positions around the walkers; ``--fresh-namespaces``: each
message in a namespace never seen before, ids from 0, so they overlap the
walkers'), both as MarkerArrays through
the node's callbacks; per (max_tracks, max_predicted_tracks): tick p50 / p99,
deadline misses (ticks longer than a period), the junk message's ingest p50,
the share of outputs with all six walkers predicted once their history filled,
and the counters.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from stgnit_ros.bench.latency import resolve_model
from stgnit_ros.bench.machine import machine_header
from stgnit_ros.core.service import PredictionService, ServiceConfig


def flood_row(model_path: Path, max_tracks: int, cap: int, junk: int, junk_hz: float, seconds: float, threads: int,
              seed: int = 0, fresh_namespaces: bool = False) -> dict[str, Any]:
    """One flood configuration (see the module docstring)."""
    from stgnit_ros.ros.callbacks import PredictorCallbacks
    from stgnit_ros.ros.messages import track_markers_message

    torch.set_num_threads(threads)
    config = ServiceConfig(model_path=str(model_path), inference_threads=threads, max_tracks=max_tracks, max_predicted_tracks=cap)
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
    messages = 0
    ticks, ingest, full = [], [], []
    first_full = None
    for t, kind in sorted(events, key=lambda e: (e[0], e[1] != "tick")):
        if kind == "junk":
            pos = rng.uniform(-30.0, 30.0, (junk, 2))
            messages += 1
            for k, (m, (x, y)) in enumerate(zip(junk_msg.markers, pos.tolist())):
                m.id, m.pose.position.x, m.pose.position.y = (k if fresh_namespaces else next_id), x, y
                if fresh_namespaces:
                    m.ns = f"junk{messages}"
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
        "fresh_namespaces": fresh_namespaces,
        "tick_p50_ms": float(np.percentile(lat, 50)), "tick_p99_ms": float(np.percentile(lat, 99)),
        "ticks_over_period": int((lat > period / 1e6).sum()), "ticks": len(lat),
        "junk_ingest_p50_ms": float(np.percentile(ingest, 50)),
        "walkers_all_predicted": f"{sum(after)} of {len(after)} outputs after the first with all six (tick {first_full})",
        "dropped": dict(service.dropped), "skipped": {k: v for k, v in service.skipped.items() if v},
        "tracks_held_at_end": len(service.buffers),
    }


def run_flood(seconds: float = 20.0, junk: int = 2000, junk_hz: float = 30.0, caps: tuple[int, ...] = (100, 200, 400),
              max_tracks: tuple[int, ...] = (500, 5000), threads: int = 1, model_path: Path | None = None,
              out: Path | None = None, fresh_namespaces: bool = False) -> list[dict[str, Any]]:
    """One :func:`flood_row` per (``max_tracks``, ``caps``) value, printed as a Markdown table; ``out``: the rows as JSON."""
    notes: list[str] = []
    model_path = resolve_model(model_path, notes)
    print("\n".join(machine_header() + [f"model: {model_path}", *notes]), flush=True)
    rows = []
    print("| max_tracks | max_predicted_tracks | tick p50 / p99 ms | ticks > period | junk ingest p50 ms | walkers | counters |")
    print("|---|---|---|---|---|---|---|")
    for held in max_tracks:
        for cap in caps:
            r = flood_row(model_path, held, cap, junk, junk_hz, seconds, threads, fresh_namespaces=fresh_namespaces)
            rows.append(r)
            counters = ", ".join(f"{k} {v}" for k, v in sorted(r["dropped"].items()))
            print(f"| {held} | {cap} | {r['tick_p50_ms']:.1f} / {r['tick_p99_ms']:.1f} | {r['ticks_over_period']} of {r['ticks']} "
                  f"| {r['junk_ingest_p50_ms']:.1f} | {r['walkers_all_predicted']} | {counters} |", flush=True)
    if out:
        out.write_text(json.dumps({"header": machine_header(), "rows": rows}, indent=1) + "\n")
        print(f"wrote {out}")
    return rows
