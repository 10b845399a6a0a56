"""``stgnit-bench``: how long the predictor node's timer tick takes, and what edge radii cost and give.

Latency (the default command)::

    stgnit-bench                                  # 200 ticks per row, every row; prints the table
    stgnit-bench --ticks 20 --n 50,200 --threads 1  # a quick look

One row = one (model, pedestrians, map, backend threads): a synthetic crowd of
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
stage). The network runs on the node's default backend (``onnxruntime``; ``--backend
torch`` for the checkpoint in torch); from 500 pedestrians the crowd is a concourse of
separate groups (a scene each), with the map only.

Edge radius (accuracy and latency)::

    stgnit-bench radius --scene univ --max-windows 300 --radii 0,10,10/2,6/2,4/2

evaluates one trained checkpoint on an ETH/UCY test scene (the evaluation's
windows and minADE_3 / minFDE_3) with the edge radius overridden at inference
(0 = fully connected), and times a tick at 50 and 200 pedestrians for each.

Flood (junk traffic must not evict real people nor unbound the tick)::

    stgnit-bench flood --seconds 20 --junk 2000 --junk-hz 30 --caps 100,200,400 --max-tracks 500,5000

six walkers from a 2.5 Hz tracker (namespace ``people``) and a second source of
``--junk`` markers per message at ``--junk-hz`` with fresh ids (namespace
``junk``, random positions around the walkers), both as MarkerArrays through
the node's callbacks; per (max_tracks, max_predicted_tracks): tick p50 / p99,
deadline misses (ticks longer than a period), the junk message's ingest p50,
the share of outputs with all six walkers predicted once their history filled,
and the counters.

The library behind it: :mod:`stgnit_ros.bench` (``latency.run_latency``, ``radius.run_radius``,
``flood.run_flood``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stgnit_ros.bench.latency import CONCOURSE_N, MODELS, run_latency

# radius and flood (and the data readers) are imported by their subcommands only: the latency rows' process is the
# node's (no torch with the default backend), so its peak RSS is the node's.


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


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "radius":
        from stgnit_ros.bench.radius import run_radius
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
        a = p.parse_args(argv[1:])
        return run_radius(a.data_root, a.scene, a.max_windows, a.conditions, a.radii, a.weights, a.model_path, a.threads,
                          a.min_tracks, a.latency_n, a.latency_ticks, a.density, a.out)
    if argv and argv[0] == "rss":
        from stgnit_ros.bench.memory import run_rss

        p = argparse.ArgumentParser(prog="stgnit-bench rss", description="peak RSS of the node with n tracks and a map")
        p.add_argument("--n", type=int, default=200)
        p.add_argument("--no-map", action="store_true")
        p.add_argument("--ticks", type=int, default=60)
        p.add_argument("--backend", choices=["onnxruntime", "torch"], default="onnxruntime")
        p.add_argument("--threads", type=int, default=1)
        p.add_argument("--out", type=Path, help="write the figures as JSON")
        a = p.parse_args(argv[1:])
        run_rss(a.n, not a.no_map, a.ticks, a.backend, a.threads, a.out)
        return 0
    if argv and argv[0] == "flood":
        from stgnit_ros.bench.flood import run_flood

        p = argparse.ArgumentParser(prog="stgnit-bench flood", description="junk traffic next to real walkers (see stgnit-bench -h)")
        p.add_argument("--seconds", type=float, default=20.0)
        p.add_argument("--junk", type=int, default=2000, help="junk markers per message (fresh ids)")
        p.add_argument("--junk-hz", type=float, default=30.0)
        p.add_argument("--caps", type=_ints, default=[100, 200, 400], help="max_predicted_tracks values")
        p.add_argument("--max-tracks", type=_ints, default=[500, 5000])
        p.add_argument("--threads", type=int, default=1)
        p.add_argument("--model-path", type=Path, help="checkpoint (default: the node's default model)")
        p.add_argument("--out", type=Path, help="write the rows as JSON")
        p.add_argument("--fresh-namespaces", action="store_true", help="each junk message in a new namespace, ids from 0")
        a = p.parse_args(argv[1:])
        run_flood(a.seconds, a.junk, a.junk_hz, a.caps, a.max_tracks, a.threads, a.model_path, a.out, a.fresh_namespaces)
        return 0
    p = argparse.ArgumentParser(prog="stgnit-bench", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ticks", type=int, default=200, help="timed ticks per row (after warm-up)")
    p.add_argument("--n", type=_ints, default=[10, 25, 50, 100, 200, 500, 1000],
                   help=f"tracked pedestrians per row (from {CONCOURSE_N} on: a concourse of separate groups, with the map only)")
    p.add_argument("--big-ticks", type=int, default=50, help=f"timed ticks of the rows of {CONCOURSE_N} pedestrians and more")
    p.add_argument("--threads", type=_ints, default=[1, 2], help="CPU threads of the network backend")
    p.add_argument("--backend", choices=["onnxruntime", "torch"], default="onnxruntime", help="the network's runtime (the node's default)")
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
    run_latency(args.out, args.details, args.n, args.threads, args.models, args.ticks, args.model_path,
                args.edge_radius[0] if args.edge_radius else None, args.min_tracks, args.density, args.backend, args.big_ticks)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
