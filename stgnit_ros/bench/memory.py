"""``stgnit-bench rss``: the node's peak resident memory with ``n`` tracks and a map, in a process of its own.

The process imports what the node imports (``ros/node.py``: rclpy, the messages, the service)
and runs the node's callbacks on a crowd with the benchmark's map for ``ticks`` ticks; it reports
the peak RSS (``VmHWM``) of the whole process from its start, and which heavy modules were loaded
(none of torch, scikit-learn, scipy, matplotlib with the default backend).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

HEAVY = ("torch", "sklearn", "scipy", "matplotlib")


def run_rss(n: int = 200, with_map: bool = True, ticks: int = 60, backend: str = "onnxruntime", threads: int = 1,
            out: Path | None = None) -> dict:
    """Peak RSS (MiB) of this process after ``ticks`` ticks of the node's callbacks with ``n`` tracks (see the module docstring).

    Meant for a fresh process (``stgnit-bench rss``): whatever ran before in the process counts too.
    """
    import stgnit_ros.ros.node  # noqa: F401  (what the node process holds: rclpy, its messages, the lifecycle node)
    from stgnit_ros.bench.latency import run_row
    from stgnit_ros.bench.machine import peak_rss_mb
    from stgnit_ros.core.service import ServiceConfig

    row = run_row("stgnit", n, with_map, threads, ticks, ServiceConfig().resolved_model_path(), None, 0.25,
                  min_tracks=ServiceConfig().edge_radius_min_tracks, backend=backend)
    heavy = sorted({m.split(".")[0] for m in sys.modules if m.split(".")[0] in HEAVY and sys.modules[m] is not None})
    result = {"n": n, "map": with_map, "ticks": ticks, "backend": backend, "threads": threads,
              "peak_rss_mb_process": round(_process_peak_mb(), 1), "peak_rss_mb_row": round(peak_rss_mb(), 1),
              "p50_ms": round(row.p50_ms, 2), "p99_ms": round(row.p99_ms, 2), "heavy_modules": heavy}
    print(json.dumps(result))
    if out is not None:
        out.write_text(json.dumps(result, indent=1) + "\n")
    return result


def _process_peak_mb() -> float:
    """Peak RSS of the process since it started (``ru_maxrss``: not reset by ``clear_refs``)."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
