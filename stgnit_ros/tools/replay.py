"""``stgnit-replay BAG``: run a bag through the predictor node's own callbacks, in bag time.

The replay itself is ``stgnit_ros/bags/replay.py`` (deterministic, as fast as the
CPU allows); the scores against ``/tracks_gt`` and the constant-velocity
baselines are ``bags/scoring.py``; the printed summary and the figure are
``bags/report.py``. See ``docs/bags.md``.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from dataclasses import replace
from pathlib import Path

from stgnit_ros.bags.replay import replay
from stgnit_ros.bags.report import draw_png, summary
from stgnit_ros.bags.scoring import CVM3_ANGLE_DEG
from stgnit_ros.bags.topics import MAP_TOPIC, TF_STATIC_TOPIC, TF_TOPIC, TRACKS_TOPIC
from stgnit_ros.core.service import ServiceConfig
from stgnit_ros.ros.inputs import POSES_TOPIC


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="stgnit-replay", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", type=Path, help="rosbag2 bag directory (MCAP or sqlite3), .mcap file, or ROS 1 .bag")
    parser.add_argument("--out", type=Path, help="write what the node published here (.mcap file or bag directory)")
    parser.add_argument("--json", type=Path, help="write the figures here (JSON: the model's, ade1/fde1, cv, cvm3)")
    parser.add_argument("--png", type=Path, help="draw the busiest tick: histories, gaps, predictions, obstacles")
    parser.add_argument("--params-file", type=Path, help="node parameters (config/predictor.yaml format)")
    parser.add_argument("--model-path", help="checkpoint (overrides the params file)")
    parser.add_argument("--device", help="torch device (overrides the params file)")
    parser.add_argument("--backend", choices=["onnxruntime", "torch"],
                        help="network backend (overrides the params file; default onnxruntime)")
    parser.add_argument("--tracks-topic", default=TRACKS_TOPIC)
    parser.add_argument("--map-topic", default=MAP_TOPIC)
    parser.add_argument("--poses-topic", default="/" + POSES_TOPIC,
                        help="geometry_msgs/PoseArray tracker input (pose i = track i), read beside --tracks-topic")
    parser.add_argument("--tf-topic", default=TF_TOPIC, help="tf2_msgs/TFMessage topic of the dynamic transforms")
    parser.add_argument("--tf-static-topic", default=TF_STATIC_TOPIC, help="tf2_msgs/TFMessage topic of the static transforms")
    parser.add_argument("--cvm3-angle-deg", type=float, default=CVM3_ANGLE_DEG,
                        help=f"fan angle of the CVM-3 baseline (default {CVM3_ANGLE_DEG:g}, fitted on ETH/UCY)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="[%(levelname)s] %(message)s")
    try:
        config = ServiceConfig.from_params_file(args.params_file) if args.params_file else ServiceConfig()
        overrides = {"model_path": args.model_path, "device": args.device, "backend": args.backend}
        config = replace(config, **{k: v for k, v in overrides.items() if v is not None})
        result = replay(args.bag, config, args.out, tracks_topic=args.tracks_topic, map_topic=args.map_topic,
                        cvm3_angle_deg=args.cvm3_angle_deg, tf_topic=args.tf_topic, tf_static_topic=args.tf_static_topic,
                        poses_topic=args.poses_topic)
    except (ValueError, OSError, RuntimeError, KeyError) as exc:  # BagError among them: one line, no traceback
        print(f"stgnit-replay: error: {' '.join(str(exc).split()) or type(exc).__name__}", file=sys.stderr)
        return 2
    if result.truncated:
        print(f"stgnit-replay: warning: {args.bag} is truncated ({result.truncated}); replayed {result.extent}", file=sys.stderr)
    print(summary(result, args.bag.name))
    if args.json:
        args.json.write_text(json.dumps(result.figures()) + "\n")
    if args.png:
        draw_png(result, args.png)
        print(f"wrote {args.png}")
    if args.out:
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
