"""``stgnit-convert``: recordings -> rosbag2 MCAP bags for replay.

Subcommands::

    stgnit-convert stcrowd ROOT --sequence N --out BAG     # an STCrowd sequence (anno JSON + LiDAR .bin)
    stgnit-convert eth-ucy SCENE --data-root DIR --out BAG # an ETH/UCY recording (+ EWAP map where one exists)
    stgnit-convert simulate --layout L --seed S --out BAG  # a JuPedSim scene, through the STCrowd format

Every bag has ``/tracks`` (what the sensor sees, after the occlusion model),
``/tracks_gt`` (every annotated pedestrian), ``/map`` (once, transient_local)
and ``/clock``; step k is stamped ``EPOCH_NS + k * 0.4 s``. The bag's custom
metadata names the source, the occlusion settings, the seed and the report
(counts, warts met, the share of incomplete 8-step histories), which is also
printed. Occlusion options (both converters): ``--sensor``, ``--range``,
``--fov``, ``--ped-radius``, ``--rays``, ``--min-visible``, ``--drop-share``,
``--seed``; see ``docs/bags.md``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stgnit_ros.config import STEP_S
from stgnit_ros.core.history import observed_mask
from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.data.line_of_sight import Sensor, edge_sensor
from stgnit_ros.data.occlusion import OcclusionConfig, OcclusionResult, history_stats, occlude
from stgnit_ros.data.sim_layout import LAYOUTS

#: Stamp of step 0 in every converted bag (2023-11-14T22:13:20Z), so bags are deterministic.
EPOCH_NS = 1_700_000_000 * 10**9
STEP_NS = int(round(STEP_S * 1e9))
DEFAULT_FRAME = "map"


@dataclass
class Conversion:
    """A recording ready to be written.

    Attributes:
        ground_truth: ``[S, P, 2]`` every annotated pedestrian, NaN = absent.
        occlusion: the sensor model's result (``tracks`` ``[S, P, 2]``).
        ped_ids: ``[P]``.
        grid: the static map.
        report: what the converter met and produced (JSON-serialisable).
    """

    ground_truth: np.ndarray
    occlusion: OcclusionResult
    ped_ids: np.ndarray
    grid: OccupancyMap
    report: dict[str, Any] = field(default_factory=dict)


def steps_of(positions: np.ndarray, ped_ids: np.ndarray, epoch_ns: int = EPOCH_NS) -> list:
    """One :class:`~stgnit_ros.bags.topics.TrackStep` per step of ``positions`` ``[S, P, 2]`` (empty steps included)."""
    from stgnit_ros.bags.topics import TrackStep

    obs = observed_mask(positions)
    return [
        TrackStep(epoch_ns + k * STEP_NS, np.asarray(ped_ids)[obs[k]].astype(np.int64), positions[k, obs[k]]) for k in range(len(positions))
    ]


def empty_grid(positions: np.ndarray, resolution: float = 0.1, margin: float = 3.0, frame_id: str = "") -> OccupancyMap:
    """An all-free grid over the positions' ``[..., 2]`` bounding box plus ``margin`` (for scenes without a known map)."""
    pts = positions.reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) == 0:
        raise ValueError("no observed positions: cannot place a grid")
    lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    w, h = np.ceil((hi - lo) / resolution).astype(int)
    return OccupancyMap(np.zeros((h, w), dtype=bool), resolution, lo, frame_id)


def parse_sensor(text: str, positions: np.ndarray, grid: OccupancyMap | None, range_m: float, fov_deg: float) -> Sensor | None:
    """``--sensor``: ``none``, ``origin`` (0, 0 facing +x), ``auto`` (:func:`edge_sensor`) or ``X,Y,YAW_DEG``."""
    key = text.strip().lower()
    if key == "none":
        return None
    if key == "origin":
        return Sensor(0.0, 0.0, 0.0, range_m, fov_deg)
    if key == "auto":
        return edge_sensor(positions, grid, range_m, fov_deg)
    try:
        x, y, yaw = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--sensor: expected none, origin, auto or X,Y,YAW_DEG, got {text!r}") from None
    return Sensor(x, y, float(np.radians(yaw)), range_m, fov_deg)


def convert(
    positions: np.ndarray,
    ped_ids: np.ndarray,
    grid: OccupancyMap,
    occlusion: OcclusionConfig,
    source: dict[str, Any],
) -> Conversion:
    """Apply the occlusion model and build the report (see :func:`history_stats`)."""
    result = occlude(positions, occlusion, grid)
    tracks_stats = history_stats(result.tracks)
    gt_stats = history_stats(positions)
    obs = observed_mask(positions)
    report = {
        **source,
        "steps": int(positions.shape[0]),
        "pedestrians": int(positions.shape[1]),
        "grid": {
            "shape": list(grid.occupied.shape),
            "resolution": grid.resolution,
            "origin": [round(float(v), 3) for v in grid.origin],
            "occupied_cells": int(grid.occupied.sum()),
        },
        "occlusion": _occlusion_dict(occlusion),
        "counts": result.counts,
        "hidden_share": round(result.counts["hidden_total"] / max(int(obs.sum()), 1), 4),
        "histories": {
            "predicted": tracks_stats.predicted,
            "incomplete": tracks_stats.incomplete,
            "incomplete_share": round(tracks_stats.share, 4),
            "ground_truth_predicted": gt_stats.predicted,
            "ground_truth_incomplete_share": round(gt_stats.share, 4),
        },
    }
    return Conversion(positions, result, np.asarray(ped_ids, dtype=np.int64), grid, report)


def _occlusion_dict(config: OcclusionConfig) -> dict[str, Any]:
    out = asdict(config)
    if config.sensor is not None:
        out["sensor"]["yaw_deg"] = round(float(np.degrees(config.sensor.yaw)), 3)
    return out


def write_conversion(conv: Conversion, out: Path | str, frame_id: str = DEFAULT_FRAME, force: bool = False) -> None:
    """Write the bag (see the module doc); ``force`` replaces an existing bag at ``out``."""
    from stgnit_ros.bags.write import write_bag

    out = Path(out)
    if out.exists():
        if not force:
            raise FileExistsError(f"{out} exists; pass --force to replace it")
        if out.is_dir():
            if not (out / "metadata.yaml").is_file():
                raise FileExistsError(f"{out} is a folder but not a rosbag2 bag (no metadata.yaml); not removing it")
            shutil.rmtree(out)
        else:
            out.unlink()
    grid = OccupancyMap(conv.grid.occupied, conv.grid.resolution, conv.grid.origin, frame_id)
    metadata = {
        "stgnit.source": json.dumps(
            {k: v for k, v in conv.report.items() if k in ("source", "sequence", "scene", "recording", "simulation")}, sort_keys=True
        ),
        "stgnit.occlusion": json.dumps(conv.report["occlusion"], sort_keys=True),
        "stgnit.seed": str(conv.report["occlusion"]["seed"]),
        "stgnit.report": json.dumps(conv.report, sort_keys=True),
        "stgnit.epoch_ns": str(EPOCH_NS),
        **({"stgnit.simulation_seed": str(conv.report["simulation"]["seed"])} if "simulation" in conv.report else {}),
        "stgnit.step_ns": str(STEP_NS),
    }
    write_bag(out, frame_id, steps_of(conv.occlusion.tracks, conv.ped_ids), steps_of(conv.ground_truth, conv.ped_ids), grid, metadata)


def print_report(report: dict[str, Any], out: Path | str, stream: Any = None) -> None:
    """Human-readable summary of a conversion."""
    stream = stream or sys.stdout
    c, h = report["counts"], report["histories"]
    lines = [
        f"wrote {out}",
        f"source: {report.get('source')}",
        f"steps: {report['steps']} ({report['steps'] * STEP_S:.1f} s), pedestrians: {report['pedestrians']}",
        f"map: {report['grid']['shape'][1]} x {report['grid']['shape'][0]} cells at {report['grid']['resolution']} m, "
        f"{report['grid']['occupied_cells']} occupied",
        f"observations: {c['observations_gt']} in /tracks_gt, {c['observations_tracks']} in /tracks "
        f"(hidden {c['hidden_total']}: range {c['hidden_out_of_range']}, fov {c['hidden_out_of_fov']}, "
        f"pedestrians {c['hidden_by_pedestrians']}, map {c['hidden_by_map']}; dropped at random {c['dropped_random']})",
        f"incomplete 8-step histories: {100 * h['incomplete_share']:.1f} % of {h['predicted']} predicted histories in /tracks "
        f"(ground truth: {100 * h['ground_truth_incomplete_share']:.1f} % of {h['ground_truth_predicted']})",
    ]
    for key in ("stcrowd", "lidar_map", "warnings"):
        if report.get(key):
            lines.append(f"{key}: {json.dumps(report[key], sort_keys=True)}")
    print("\n".join(lines), file=stream)


def _occlusion_from_args(args: argparse.Namespace, positions: np.ndarray, grid: OccupancyMap | None) -> OcclusionConfig:
    sensor = parse_sensor(args.sensor, positions, grid, args.range, args.fov)
    return OcclusionConfig(sensor, args.ped_radius, args.rays, args.min_visible, args.drop_share, args.seed)


def _add_occlusion_args(p: argparse.ArgumentParser, default_sensor: str) -> None:
    g = p.add_argument_group("occlusion")
    g.add_argument("--sensor", default=default_sensor, help=f"none | origin | auto | X,Y,YAW_DEG (default {default_sensor})")
    g.add_argument("--range", type=float, default=20.0, help="sensor range in metres (default 20)")
    g.add_argument("--fov", type=float, default=360.0, help="field of view in degrees (default 360)")
    g.add_argument("--ped-radius", type=float, default=0.25, help="pedestrian disc radius for occlusion (default 0.25)")
    g.add_argument("--rays", type=int, default=5, help="sight rays across each pedestrian (default 5; 1 = centre only)")
    g.add_argument("--min-visible", type=float, default=0.4, help="visible when this share of the rays is clear (default 0.4)")
    g.add_argument("--drop-share", type=float, default=0.0, help="share of the remaining observations removed at random (default 0)")
    g.add_argument("--seed", type=int, default=0, help="seed of the random removal (default 0)")


def _add_output_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, required=True, help="bag to write (a rosbag2 folder; a path ending in .mcap gives one MCAP file)")
    p.add_argument("--frame-id", default=DEFAULT_FRAME, help=f"frame of the markers and the map (default {DEFAULT_FRAME})")
    p.add_argument("--force", action="store_true", help="replace an existing bag")
    p.add_argument("--report", type=Path, help="also write the report as JSON here")


def _grid_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--resolution", type=float, default=0.1, help="grid resolution in metres (default 0.1)")
    p.add_argument(
        "--min-hit-share", type=float, default=0.5, help="cell occupied when hit in this share of the LiDAR frames (default 0.5)"
    )
    p.add_argument(
        "--band", type=float, nargs=2, default=(0.2, 2.0), metavar=("LOW", "HIGH"), help="height band above the ground (default 0.2 2.0)"
    )
    p.add_argument("--keep-sitting", action="store_true", help="keep sitting people (boxes lower than --min-box-height) in the tracks")
    p.add_argument("--min-box-height", type=float, default=1.2, help="boxes lower than this are sitting people (default 1.2)")


def _stcrowd_conversion(root: Path, sequence: int, args: argparse.Namespace, source: dict[str, Any]) -> Conversion:
    from stgnit_ros.data.stcrowd_grid import GridConfig, load_sequence

    grid_cfg = GridConfig(resolution=args.resolution, band_low=args.band[0], band_high=args.band[1], min_hit_share=args.min_hit_share)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        seq, grid, grid_report = load_sequence(root, sequence, grid_cfg, args.min_box_height, args.keep_sitting, args.frame_id)
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    occ = _occlusion_from_args(args, seq.positions, grid)
    conv = convert(seq.positions, seq.ped_ids, grid, occ, source)
    conv.report["stcrowd"] = seq.report()
    conv.report["lidar_map"] = grid_report.as_dict()
    conv.report["warnings"] = [_relative_warning(str(w.message), root) for w in caught]
    return conv


def _relative_warning(text: str, root: Path) -> str:
    """Warnings without the machine-specific root (bags stay bit-identical across folders)."""
    return text.replace(str(root.resolve()), "<root>").replace(str(root), "<root>")


def _cmd_stcrowd(args: argparse.Namespace) -> Conversion:
    source = {"source": "stcrowd", "sequence": args.sequence, "root": str(args.root)}
    return _stcrowd_conversion(args.root, args.sequence, args, source)


def _cmd_eth_ucy(args: argparse.Namespace) -> Conversion:
    from stgnit_ros.data.eth_ucy import MAP_OF_RECORDING, SCENES, load_map, read_recording

    if args.scene not in SCENES:
        raise ValueError(f"unknown scene {args.scene!r}; expected one of {sorted(SCENES)}")
    name = args.recording or SCENES[args.scene][0]
    if name not in SCENES[args.scene]:
        raise ValueError(f"recording {name!r} is not part of scene {args.scene} ({SCENES[args.scene]})")
    path = args.data_root / "eth_ucy" / "all_data" / f"{name}.txt"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: not found (is --data-root right?)")
    if args.start < 0 or (args.steps is not None and args.steps < 1):
        raise ValueError(f"--start must be >= 0 and --steps >= 1, got {args.start} and {args.steps}")
    rec = read_recording(path, name)
    positions = rec.positions[args.start :]
    if args.steps is not None:
        positions = positions[: args.steps]
    keep = observed_mask(positions).any(axis=0)
    positions, ped_ids = positions[:, keep], rec.ped_ids[keep]
    if positions.shape[1] == 0:
        raise ValueError(f"{path}: nobody is annotated in steps {args.start}..{args.start + len(positions) - 1}")
    map_name = MAP_OF_RECORDING.get(name)
    if map_name is not None:
        grid = load_map(args.data_root, map_name, positions, args.resolution)
        map_note = f"EWAP map '{map_name}'"
    else:
        grid = empty_grid(positions, args.resolution)
        map_note = "no obstacle map for this scene: all-free grid"
    occ = _occlusion_from_args(args, positions, grid)
    source = {"source": "eth-ucy", "scene": args.scene, "recording": name, "start_step": args.start, "map": map_note}
    return convert(positions, ped_ids, grid, occ, source)


def _cmd_simulate(args: argparse.Namespace) -> Conversion:
    import tempfile

    from stgnit_ros.data.sim_crowd import SceneConfig, simulate_scene
    from stgnit_ros.data.sim_export import write_stcrowd

    scene = SceneConfig(
        seed=args.sim_seed, layout=args.layout, duration_s=args.duration, spawn_rate=args.spawn_rate, n_sitting=args.sitting
    )
    simulated = simulate_scene(scene)
    source = {"source": "simulate", "simulation": asdict(scene), "sequence": args.sequence}

    def run(root: Path) -> Conversion:
        write_stcrowd(simulated, root, args.sequence)
        return _stcrowd_conversion(root, args.sequence, args, source)

    if args.stcrowd_dir is not None:
        return run(args.stcrowd_dir)
    with tempfile.TemporaryDirectory(prefix="stgnit_sim_") as tmp:
        return run(Path(tmp))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="stgnit-convert", description="Convert recordings into rosbag2 MCAP bags for stgnit-replay.")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("stcrowd", help="an STCrowd sequence (anno/N.json + pcd/N/*.bin)")
    p.add_argument("root", type=Path, help="STCrowd dataset root (holds anno/ and pcd/)")
    p.add_argument("--sequence", type=int, required=True, help="sequence number N")
    _grid_args(p)
    _add_occlusion_args(p, "none")
    _add_output_args(p)
    p.set_defaults(run=_cmd_stcrowd)

    p = sub.add_parser("eth-ucy", help="an ETH/UCY recording (Social-GAN text format)")
    p.add_argument("scene", help="eth, hotel, univ, zara1 or zara2")
    p.add_argument("--data-root", type=Path, required=True, help="folder holding eth_ucy/ (e.g. ../shared/data)")
    p.add_argument("--recording", help="recording of the scene (default its first; univ has two)")
    p.add_argument("--start", type=int, default=0, help="first step to convert (default 0)")
    p.add_argument("--steps", type=int, help="number of steps to convert (default all)")
    p.add_argument("--resolution", type=float, default=0.1, help="grid resolution in metres (default 0.1)")
    _add_occlusion_args(p, "none")
    _add_output_args(p)
    p.set_defaults(run=_cmd_eth_ucy)

    p = sub.add_parser("simulate", help="a simulated JuPedSim scene, written in STCrowd format and converted as 'stcrowd'")
    p.add_argument("--layout", default="columns", choices=LAYOUTS, help="obstacle layout (default columns)")
    p.add_argument("--sim-seed", type=int, default=0, help="seed of the simulation (default 0)")
    p.add_argument("--duration", type=float, default=90.0, help="recorded seconds (default 90)")
    p.add_argument("--spawn-rate", type=float, default=0.7, help="pedestrians entering per second (default 0.7)")
    p.add_argument("--sitting", type=int, default=1, help="people sitting still (default 1)")
    p.add_argument("--sequence", type=int, default=1, help="STCrowd sequence number written (default 1)")
    p.add_argument("--stcrowd-dir", type=Path, help="keep the STCrowd-format files here (default: a temporary folder)")
    _grid_args(p)
    _add_occlusion_args(p, "origin")
    _add_output_args(p)
    p.set_defaults(run=_cmd_simulate)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        conv = args.run(args)
        write_conversion(conv, args.out, args.frame_id, args.force)
    except (ValueError, OSError, KeyError, ImportError) as exc:  # one line naming the file and the problem, no traceback
        print(f"stgnit-convert: error: {' '.join(str(exc).split()) or type(exc).__name__}", file=sys.stderr)
        return 2
    if args.report is not None:
        args.report.write_text(json.dumps(conv.report, indent=2, sort_keys=True) + "\n")
    print_report(conv.report, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
